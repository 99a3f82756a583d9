"""`cuecast score`: the subtitle encoding can be given; cues the programme never reaches are told."""

from __future__ import annotations

import json

import numpy as np
import soundfile as sf

from cuecast.cli import main


def test_score_takes_the_encoding_and_warns_of_cues_after_the_end_of_the_audio(tmp_path, capsys):
    wav = tmp_path / "prog.wav"
    g = np.random.default_rng(5)
    sf.write(wav, (0.1 * g.standard_normal(16000 * 4)).astype(np.float32), 16000)
    subs = tmp_path / "s.srt"
    subs.write_bytes("1\n00:00:00,500 --> 00:00:02,000\nÇa a été.\n\n"
                     "2\n00:00:06,000 --> 00:00:07,000\nDéjà fini.\n".encode("latin-1"))
    out = tmp_path / "score.json"
    capsys.readouterr()
    assert main(["-q", "score", "--subs", str(subs), "--audio", str(wav), "--vad", "energy", "--encoding", "latin-1",
                 "-o", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert any("cue 2" in w and "after the end" in w for w in res["warnings"]), res["warnings"]
    assert json.loads(out.read_text(encoding="utf-8"))["cues"][0]["text"] == "Ça a été."
