import pytest
import numpy as np

from codec.audiomark.psycho import ShapingModel, bark, nmr, segmental_snr


def _tone_plus_noise(n, sr, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / sr
    return 0.1 * np.sin(2 * np.pi * 1000 * t) + 0.01 * rng.standard_normal(n)


def test_bark_scale_is_monotonic_and_about_8_5_bark_at_1_khz():
    z = bark(np.array([100.0, 1000.0, 4000.0]))
    assert np.all(np.diff(z) > 0) and abs(z[1] - 8.5) < 0.3


def test_no_mark_is_fully_masked():
    x = _tone_plus_noise(48000, 48000)
    r = nmr(x, np.zeros_like(x), 48000)
    assert r.masked_share == 1.0 and r.masked_share_short == 1.0


def test_white_noise_10_db_below_the_host_is_heard_and_80_db_below_is_not():
    x = _tone_plus_noise(48000, 48000)
    rng = np.random.default_rng(5)
    p = np.mean(x ** 2)
    loud = rng.standard_normal(len(x)) * np.sqrt(p / 10)
    quiet = rng.standard_normal(len(x)) * np.sqrt(p * 1e-8)
    for model in ("model2", "johnston"):
        assert nmr(x, loud, 48000, model).masked_share < 0.5
        assert nmr(x, quiet, 48000, model).masked_share > 0.99


def test_shaping_scale_follows_gain():
    x = _tone_plus_noise(20000, 48000)
    from codec.audiomark import mdct
    P = np.abs(mdct.mclt(x, 512, kmax=160)) ** 2
    m = ShapingModel(512, 48000, n_bins=160)
    assert np.allclose(m.scale(P * 100.0), 100.0 * m.scale(P), rtol=1e-6)


def test_segmental_snr_of_a_known_error():
    x = _tone_plus_noise(48000, 48000)
    y = x * (1 + 10 ** (-20 / 20))  # error 20 dB below everywhere
    mean, median = segmental_snr(x, y, 48000)
    assert abs(mean - 20) < 0.1 and abs(median - 20) < 0.1


def test_model_2_takes_a_steady_tone_for_tonal_and_white_noise_for_noise():
    from codec.audiomark.psycho import masking_threshold
    sr = 48000
    t = np.arange(2 * sr) / sr
    tone = 0.1 * np.sin(2 * np.pi * 1000 * t)
    noise = 0.05 * np.random.default_rng(0).standard_normal(len(t))
    ratio = {}
    for name, x in (("tone", tone), ("noise", noise)):
        T, Eh, live = masking_threshold(x, sr, 1024)
        ratio[name] = 10 * np.log10(np.median(T[8:, 8] / Eh[8:, 8]))      # band 8: 920-1080 Hz
    # TMN = 18 dB under a tone, NMT = 6 dB under noise (plus the spreading's renormalisation)
    assert ratio["tone"] < -17 and -8 < ratio["noise"] < -5


@pytest.mark.slow
def test_a_mark_that_fills_the_budget_is_masked_and_ten_db_more_is_not():
    from codec.audiomark import mdct
    from codec.audiomark.psycho import MarkBudget
    from cuecast.material.music import music
    sr = 48000
    x = music(4000, sr, "pop", seed=2).mean(axis=1)
    cap = MarkBudget(512, sr, 92).caps(x, 1, len(x) // 512 - 2)
    cap[:, :4] = 0.0
    dC = np.sqrt(cap) * np.sign(np.random.default_rng(1).standard_normal(cap.shape))
    at_caps = nmr(x, mdct.imdct_ola(dC, 512, len(x), start=1), sr)
    louder = nmr(x, mdct.imdct_ola(dC * np.sqrt(10.0), 512, len(x), start=1), sr)
    assert at_caps.masked_share > 0.97 and louder.masked_share < 0.8
