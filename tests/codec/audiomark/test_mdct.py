import numpy as np

from codec.audiomark import mdct


def test_imdct_of_mdct_gives_the_signal_back():
    x = np.random.default_rng(0).standard_normal(5000)
    X = mdct.mclt(x, 256)
    assert np.max(np.abs(mdct.imdct_ola(X.real, 256, len(x)) - x)) < 1e-10


def test_mdct_of_synthesised_coefficients_gives_them_back_away_from_the_edges():
    rng = np.random.default_rng(1)
    C = rng.standard_normal((20, 256))
    y = mdct.imdct_ola(C, 256, 30 * 256, start=3)
    back = mdct.mclt(y, 256, 3, 20).real
    assert np.max(np.abs(back - C)) < 1e-10


def test_a_small_shift_is_a_phase_rotation():
    x = np.random.default_rng(2).standard_normal(20000)
    N, d = 512, 4
    X = mdct.mclt(x, N, 2, 20)
    Xs = mdct.mclt(x[d:], N, 2, 20)  # the signal read d samples later
    k = np.arange(N)
    rot = X * np.exp(1j * np.pi * d * (k + 0.5) / N)
    assert np.linalg.norm(Xs - rot) / np.linalg.norm(Xs) < 0.03


def test_partial_bins_match_the_full_transform():
    x = np.random.default_rng(3).standard_normal(8000)
    full = mdct.mclt(x, 512)
    part = mdct.mclt(x, 512, kmax=100, single=True)
    assert part.shape == (full.shape[0], 100)
    assert np.allclose(part, full[:, :100], atol=1e-3 * np.abs(full).max())
