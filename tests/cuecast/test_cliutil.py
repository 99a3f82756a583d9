"""cuecast.cliutil and the -q of cuecast.cli.main: read once, obeyed by every command."""

import pytest

from cuecast import cliutil
from cuecast.cli import main


@pytest.fixture
def a_terminal(monkeypatch):
    monkeypatch.setattr(cliutil, "on_terminal", lambda: True)
    yield
    cliutil.set_quiet(False)


def test_progress_draws_on_a_terminal_and_not_under_q(a_terminal, capsys):
    with cliutil.Progress(2, "working") as p:
        p.update(2)
    assert "working" in capsys.readouterr().err
    cliutil.set_quiet(True)
    with cliutil.Progress(2, "working") as p:
        p.update(2)
    assert capsys.readouterr().err == ""


def test_q_before_any_command_silences_its_progress(a_terminal, capsys, tmp_path):
    subs = tmp_path / "a.srt"
    subs.write_text("1\n00:00:01,000 --> 00:00:02,500\nBonjour à tous.\n", encoding="utf-8")
    assert main(["cues", "--subs", str(subs)]) == 0
    assert "\r" in capsys.readouterr().err
    assert main(["-q", "cues", "--subs", str(subs)]) == 0
    assert "\r" not in capsys.readouterr().err


def test_stage_bar_starts_a_bar_per_stage(a_terminal, capsys):
    bar = cliutil.StageBar()
    bar("timing", 1, 2)
    bar("timing", 2, 2)
    bar("marking", 1, 1)
    bar.close()
    err = capsys.readouterr().err
    assert "timing" in err and "marking" in err
