import numpy as np

from codec.synth import limit as L
from codec.synth.kinematics import marker_kinematics

RATE = 120


def markers_of(p):
    """A stand-in for the models: two markers, one at the first three parameters, one 30 mm off."""
    p = np.asarray(p, float)
    a = p[..., 0:3]
    b = a + np.array([30.0, 0.0, 0.0]) + 10.0 * p[..., 3:4]
    return np.stack([a, b], -2)


def track(rng, jump_ms):
    """Holds at three targets with two moves, the second one squeezed into jump_ms, and noise."""
    n = 240
    t = np.arange(n) * 1000.0 / RATE
    p = np.zeros((n, 4))
    s1 = np.clip((t - 400) / 250, 0, 1)
    s2 = np.clip((t - 1200) / jump_ms, 0, 1)
    mj = lambda s: s ** 3 * (10 - 15 * s + 6 * s * s)
    p[:, 0] = 100.0 * mj(s1) - 100.0 * mj(s2)
    p[:, 1] = 50.0 * mj(s2)
    p[:, 3] = mj(s1)
    return p + rng.normal(0, 0.01, p.shape), t


def test_gaussian_keeps_constants_and_lines_and_is_the_same_twice():
    x = np.arange(50, dtype=float)
    p = np.stack([np.full(50, 3.0), 2.0 * x - 1.0], 1)
    g = L.gaussian(p, 2.5)
    np.testing.assert_allclose(g[:, 0], 3.0)
    np.testing.assert_allclose(g[10:-10, 1], p[10:-10, 1], atol=1e-9)
    assert g.tobytes() == L.gaussian(p, 2.5).tobytes()
    assert L.gaussian(p, 0.0).tobytes() == p.tobytes()


def test_a_track_within_the_limits_comes_back_unchanged():
    p, _ = track(np.random.default_rng(1), 250.0)
    sp, ac = marker_kinematics(markers_of(p), RATE)
    rep = L.Report()
    out = L.limit(p, RATE, markers_of, sp.max() * 1.2, ac.max() * 1.2, report=rep)
    assert out.tobytes() == p.tobytes() and rep.rounds == 0 and rep.within


def test_a_move_too_fast_for_the_limits_is_slowed_there_only_and_still_heads_for_its_target():
    p, t = track(np.random.default_rng(2), 40.0)           # 112 mm in 40 ms: over 5000 mm/s
    sp0, ac0 = marker_kinematics(markers_of(p), RATE)
    vmax, amax = 2500.0, 150000.0
    assert sp0.max() > 1.5 * vmax and ac0.max() > 2 * amax
    rep = L.Report()
    out = L.limit(p, RATE, markers_of, vmax, amax, report=rep)
    sp, ac = marker_kinematics(markers_of(out), RATE)
    assert rep.within and sp.max() <= vmax and ac.max() <= amax
    # the slow first move and the holds far from the fast one are untouched
    far = t < 900
    assert out[far].tobytes() == p[far].tobytes()
    assert 0 < rep.frames_smoothed < len(p) // 2
    # the hand still gets to the last target (it undershoots only while it has no time)
    np.testing.assert_allclose(out[-1, :2], p[-1, :2], atol=1.0)
    assert out[t > 1500, 1].min() > 45.0


def test_the_limit_gives_up_at_its_highest_level_and_says_so():
    p, _ = track(np.random.default_rng(3), 40.0)
    rep = L.Report()
    L.limit(p, RATE, markers_of, 1.0, 1.0, max_level=2, report=rep)
    assert not rep.within and rep.max_level == 2.0
