"""One codec pass through ffmpeg (the full broadcast chain is in bench/bench_audiomark.py)."""

import pytest
import numpy as np
import soundfile as sf

from codec.audiomark import AudioModem
from codec.media import run_ffmpeg
from cuecast.material.music import music


@pytest.mark.slow
def test_frames_survive_aac_at_128_kbit_s(tmp_path):
    x = music(5000, 48000, "rock", seed=11)
    m = AudioModem(48000, b"codec test key")
    rng = np.random.default_rng(2)
    frames = [rng.bytes(b) for b in m.capacity(x).slot_bytes if b]
    y = m.embed(x, frames)
    src, mid, out = tmp_path / "in.wav", tmp_path / "mid.m4a", tmp_path / "out.wav"
    sf.write(src, y, 48000, subtype="PCM_16")
    run_ffmpeg(["-i", str(src), "-c:a", "aac", "-b:a", "128k", str(mid)], "test encode", timeout=120)
    run_ffmpeg(["-i", str(mid), "-ar", "48000", str(out)], "test decode", timeout=120)
    z, sr = sf.read(out, always_2d=True)
    got = [f.payload for f in m.detect(z)]
    assert len(frames) >= 4
    assert got == frames
