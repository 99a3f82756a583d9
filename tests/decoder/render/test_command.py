"""`cuecast render` (cuecast/commands/render.py), end to end on small pictures."""

import json
import os

import pytest

from cuecast.cli import main


@pytest.mark.slow
def test_render_text_to_frames_with_json(tmp_path, capsys, renderer):
    out = str(tmp_path / "frames") + "/"
    rc = main(["render", "--score", "Bonjour", "-o", out, "--size", "64x64", "--fps", "10", "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["source"] == "text" and res["keys"] >= 3
    assert res["frames"] == len(os.listdir(out)) > 5


@pytest.mark.slow
def test_render_a_score_file(tmp_path, capsys, renderer):
    from codec.score import KeyGesture, PhonemeTime, Score
    s = Score(duration_ms=800, phonemes=[PhonemeTime("m", 300, 380), PhonemeTime("a", 380, 560)],
              keys=[KeyGesture(5, 1, "CV", ["m", "a"], "ma", 0, 0, 100, 280, 600, 100, 280, 600)])
    path = str(tmp_path / "s.json")
    s.save(path)
    rc = main(["render", "--score", path, "-o", str(tmp_path / "c.gif"), "--size", "64x64", "--fps", "5"])
    assert rc == 0 and os.path.getsize(tmp_path / "c.gif") > 0
    assert "frames at 5 fps" in capsys.readouterr().out


def test_errors_are_one_line_without_a_traceback(tmp_path, capsys):
    assert main(["render", "--score", str(tmp_path / "none.json"), "-o", str(tmp_path / "x.mp4")]) == 2
    err = capsys.readouterr().err
    assert "cannot read the score" in err and "Traceback" not in err
    assert main(["render", "--score", "Bonjour"]) == 2
    assert "-o" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["render", "--score", "Bonjour", "-o", "x.mp4", "--size", "big"])


def test_mouth_sheet(tmp_path, capsys, renderer):
    out = tmp_path / "m.png"
    assert main(["render", "--mouth-sheet", str(out), "--size", "64x64", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["width"] == 5 * 64 and out.exists()
