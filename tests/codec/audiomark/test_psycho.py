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
