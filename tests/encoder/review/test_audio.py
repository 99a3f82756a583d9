"""encoder.review.audio: the programme's sound for the page (WAV for playback, waveform peaks)."""

from __future__ import annotations

import io
import wave

import numpy as np
import pytest

from codec.errors import MediaError
from encoder.review.audio import Programme

from .conftest import DURATION_MS, LINES


def test_peaks_hold_each_buckets_extremes():
    x = np.zeros(16000, np.float32)
    x[4000:4010] = 0.5
    x[4005] = -0.25
    x[11999] = -0.9
    pk = Programme(x, 16000).peaks(4)
    assert pk["n"] == 4 and pk["duration_ms"] == 1000
    assert pk["max"] == [0, 500, 0, 0] and pk["min"] == [0, -250, -900, 0]


def test_peaks_never_ask_more_buckets_than_samples():
    pk = Programme(np.ones(10, np.float32) * 0.1, 16000).peaks(1000)
    assert pk["n"] == 10 and pk["max"] == [100] * 10


def test_the_wav_plays_the_same_samples():
    x = (0.5 * np.sin(np.arange(1600) / 5)).astype(np.float32)
    with wave.open(io.BytesIO(Programme(x, 16000).wav_bytes())) as w:
        assert (w.getnchannels(), w.getsampwidth(), w.getframerate(), w.getnframes()) == (1, 2, 16000, 1600)
        y = np.frombuffer(w.readframes(1600), "<i2") / 32767.0
    assert np.max(np.abs(y - x)) < 1e-4


def test_the_programme_is_decoded_with_its_speech_where_it_was_put(audio):
    assert abs(audio.duration_ms - DURATION_MS) < 100
    pk = audio.peaks(DURATION_MS // 100)   # 100 ms buckets
    amp = np.array(pk["max"]) - np.array(pk["min"])
    quiet = np.median(amp[: LINES[0][0] // 100 - 1])
    speech = np.median(amp[LINES[0][0] // 100 + 3: LINES[0][0] // 100 + 15])
    assert speech > 4 * quiet


def test_a_programme_without_sound_is_an_error_naming_it(tmp_path):
    import subprocess
    from codec.media import ffmpeg_exe
    silent = tmp_path / "picture.mp4"
    subprocess.run([ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "lavfi", "-i", "color=s=64x36:d=1",
                    "-c:v", "libx264", "-preset", "ultrafast", str(silent)], check=True, timeout=60)
    with pytest.raises(MediaError, match="picture.mp4"):
        Programme.decode(silent)
