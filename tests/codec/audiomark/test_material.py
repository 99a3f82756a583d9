"""The generated material the audio mark is measured on (cuecast/material/music.py)."""

import numpy as np
import pytest

from cuecast.material import music as mu


@pytest.mark.slow
@pytest.mark.parametrize("style", mu.STYLES)
def test_music_is_stereo_at_broadcast_loudness_and_deterministic(style):
    a = mu.music(3000, 48000, style, seed=2)
    assert a.shape == (144000, 2)
    assert abs(mu._loudness(a, 48000) - mu.TARGET_LUFS) < 0.5
    assert np.max(np.abs(a)) < 1.0
    assert np.array_equal(a, mu.music(3000, 48000, style, seed=2))
    assert not np.array_equal(a, mu.music(3000, 48000, style, seed=3))


@pytest.mark.slow
def test_speech_over_music_has_speech_and_a_bed():
    x = mu.speech_over_music(4000, 48000, "pop", seed=1)
    assert x.shape == (192000, 2) and abs(mu._loudness(x, 48000) - mu.TARGET_LUFS) < 0.5
    # the bed never stops: no 100 ms block is near silence
    blocks = x[: len(x) // 4800 * 4800].reshape(-1, 4800, 2)
    assert np.all(10 * np.log10(np.mean(blocks ** 2, axis=(1, 2))) > -60)


@pytest.mark.slow
def test_white_noise_has_the_asked_snr():
    x = mu.music(2000, 48000, "pop", seed=1)
    y = mu.white_noise(x, 30.0)
    snr = 10 * np.log10(np.mean(x ** 2) / np.mean((y - x) ** 2))
    assert abs(snr - 30.0) < 0.2
