import numpy as np

from codec.synth import warp
from codec.synth.dictionary import STEP_MS


def test_resample_grid_returns_the_samples_on_the_grid_and_is_exact_for_lines():
    x = np.arange(20) * 3.0 + 1.0
    p = np.stack([x, -2 * x], 1)
    t = np.arange(20) * STEP_MS
    np.testing.assert_allclose(warp.resample_grid(p, t), p)
    ti = np.array([12.5, 100.0, 333.3])
    np.testing.assert_allclose(warp.resample_grid(p, ti)[:, 0], ti / STEP_MS * 3.0 + 1.0)


def test_monotone_map_goes_through_the_anchors_and_never_runs_backwards():
    src, dst = [100.0, 180.0, 500.0], [1000.0, 1010.0, 1200.0]
    t = np.linspace(1000, 1200, 401)
    y = warp.monotone_map(src, dst, t)
    np.testing.assert_allclose(warp.monotone_map(src, dst, np.array(dst)), src, atol=1e-9)
    assert np.all(np.diff(y) >= -1e-12)


def test_the_middle_anchor_keeps_within_the_slope_limit_of_a_uniform_stretch():
    u, s = warp.anchors((0.0, 100.0, 400.0), (1000.0, 1010.0, 1400.0), onset_weight=1.0)
    assert len(u) == 3
    k = (s[2] - s[0]) / (u[2] - u[0])
    k1 = (s[1] - s[0]) / (u[1] - u[0])
    k2 = (s[2] - s[1]) / (u[2] - u[1])
    assert k / warp.MAX_SLOPE_RATIO - 1e-9 <= k1 <= k * warp.MAX_SLOPE_RATIO + 1e-9
    assert k / warp.MAX_SLOPE_RATIO - 1e-9 <= k2 <= k * warp.MAX_SLOPE_RATIO + 1e-9
    # with weight 0 the unit is stretched uniformly
    u0, s0 = warp.anchors((0.0, 100.0, 400.0), (1000.0, 1010.0, 1400.0), onset_weight=0.0)
    assert abs(s0[1] - 1100.0) < 1e-9


def _held_unit():
    """A unit sampled every STEP_MS: 150 ms hold, a 100 ms move of 10 units, 150 ms hold, noise."""
    t = np.arange(0, 401, STEP_MS, dtype=float)
    s = np.clip((t - 150) / 100, 0, 1)
    x = 10.0 * s ** 3 * (10 - 15 * s + 6 * s * s)
    return np.stack([x, 0.5 * x], 1) + np.random.default_rng(4).normal(0, 0.01, (len(t), 2))


def test_spreading_keeps_the_ends_and_order_and_takes_the_holds_first():
    p = _held_unit()
    g, g0, g1 = warp.spread_map(p, 0.0, 400.0, np.ones(2), 1.0)
    u = np.linspace(0.0, 400.0, 801)
    v = g(u)
    assert v[0] == 0.0 and v[-1] == 400.0 and np.all(np.diff(v) >= 0)
    assert g0 == g1 == 0.0
    # half-way through the span the spread map is in the middle of the move, not in a hold
    assert 170.0 < float(g(np.array([200.0]))[0]) < 230.0
    assert 100.0 < float(g(np.array([120.0]))[0]) < 200.0        # the first hold is mostly skipped
    assert warp.spread_map(p, 0.0, 400.0, np.ones(2), 0.0)[0](u).tobytes() == u.tobytes()


def test_a_unit_squeezed_into_a_short_span_moves_slower_when_spread():
    p = _held_unit()
    span = 80.0                               # the 400 ms unit in 80 ms: five times faster
    s = np.linspace(0.0, 1.0, 801)
    peak = {}
    for beta in (0.0, 1.0):
        g, _, _ = warp.spread_map(p, 0.0, 400.0, np.ones(2), beta)
        x = warp.resample_grid(p, g(400.0 * s))[:, 0]
        peak[beta] = np.abs(np.diff(x)).max() / (span / 800)
    assert peak[1.0] < 0.6 * peak[0.0]
    assert warp.spread_weight(400, 400) == 0.0 and warp.spread_weight(400, 100) == 1.0
    assert 0.0 < warp.spread_weight(300, 200) < 1.0
