"""`cuecast decode`: its one-line summary reads as a sentence."""

from __future__ import annotations

import pytest
import subprocess

from codec.media import ffmpeg_exe
from cuecast.cli import main


@pytest.mark.slow
def test_the_summary_says_the_cuer_was_resynthesized_from_the_key_layer(tmp_path, capsys):
    src = tmp_path / "prog.m4a"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    "anoisesrc=color=pink:amplitude=0.2:duration=6:sample_rate=48000", "-ac", "2", "-c:a", "aac",
                    "-b:a", "128k", str(src)], check=True)
    subs = tmp_path / "s.srt"
    subs.write_text("1\n00:00:02,000 --> 00:00:04,500\nBonjour à tous, il fait beau.\n", encoding="utf-8")
    marked = tmp_path / "marked.m4a"
    assert main(["-q", "encode", str(src), "--subs", str(subs), "-o", str(marked), "--vad", "energy"]) == 0
    capsys.readouterr()
    assert main(["-q", "decode", str(marked), "--score", str(tmp_path / "got.json")]) == 0
    out = capsys.readouterr().out
    assert "cuer resynthesized from the K layer;" in out and "cuer from the resynthesized" not in out
