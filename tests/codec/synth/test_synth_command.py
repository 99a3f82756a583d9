"""`cuecast synth` (cuecast/commands/synth.py), run in-process through the CLI's main."""

import json

import numpy as np
import pytest

from cuecast.cli import main


def test_help_names_both_forms(capsys):
    with pytest.raises(SystemExit) as e:
        main(["synth", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--score" in out and "build" in out and "--png" in out


@pytest.mark.slow
def test_text_to_c3d_at_a_video_frame_rate(tmp_path, capsys):
    from codec.cuer import c3d_io
    out = tmp_path / "b.c3d"
    assert main(["-q", "synth", "Bonjour !", "--fps", "25", "-o", str(out)]) == 0
    m, labels, rate = c3d_io.read(out)
    assert rate == 25 and len(labels) == 113 and m.shape[1:] == (113, 3)
    assert np.isfinite(m).all() and len(m) > 25
    assert "keys" in capsys.readouterr().out


@pytest.mark.slow
def test_json_reports_the_recognized_keys_and_kinematics(tmp_path, capsys, monkeypatch):
    from lab.synth import evaluate
    monkeypatch.setattr(evaluate, "RECOGNIZER_SENTENCES", (0, 1, 2))
    png = tmp_path / "c.png"
    assert main(["-q", "synth", "Bonjour !", "--json", "--png", str(png)]) == 0
    r = json.loads(capsys.readouterr().out)
    for k in ("keys_intended", "keys_recognized", "shape_accuracy", "placement_accuracy",
              "max_speed_mm_s", "max_accel_mm_s2"):
        assert k in r
    assert [4, 2] in r["keys_intended"] and [1, 3] in r["keys_intended"] and [3, 1] in r["keys_intended"]
    assert len(r["keys_recognized"]) == len(r["keys_intended"])
    assert 0 <= r["shape_accuracy"] <= 1 and r["max_speed_mm_s"] > 0
    assert png.stat().st_size > 10000
    # the shipped dictionary's yardstick, and the hand's travel and the head kept within it (the fingers'
    # own motion, the shapes held fully formed at their targets, is not smoothed: the shape wins)
    assert r["kinematic_limit"]["within"]
    assert r["max_travel_speed_mm_s"] <= r["corpus_speed_p999_mm_s"]
    assert r["max_travel_accel_mm_s2"] <= r["corpus_accel_p999_mm_s2"]
    assert r["shape_seen_accuracy"] == 1.0 and len(r["keys_seen"]) == len(r["keys_intended"]) - 2


def test_a_missing_score_is_one_clear_line(tmp_path, capsys):
    assert main(["synth", "--score", str(tmp_path / "none.json")]) == 2
    err = capsys.readouterr().err
    assert "none.json" in err and "Traceback" not in err


def test_nothing_to_synthesize_says_what_to_give(capsys):
    assert main(["synth"]) == 2
    assert "TEXT" in capsys.readouterr().err
