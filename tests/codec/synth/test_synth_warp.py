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
