import numpy as np

from codec.cuer import recognize
from codec.cuer.geometry import minimum_jerk
from lab.cuer.recognize import _extension


def test_gaussians_give_posteriors_that_pick_the_right_class():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0, 1, (200, 2)), rng.normal(4, 1, (200, 2))])
    y = np.r_[np.zeros(200, int), np.ones(200, int)]
    g = recognize.Gaussians.train(x, y, [0, 1])
    p = g.posterior(np.array([[0.0, 0.0], [4.0, 4.0], [2.0, 2.0]]))
    assert p[0, 0] > 0.99 and p[1, 1] > 0.99 and abs(p[2, 0] - 0.5) < 0.1
    np.testing.assert_allclose(p.sum(1), 1)


def _broad_and_narrow(rng, n=300):
    """A broad class (8 mm, like side or rest) and a narrow one (3 mm, like mouth), 60 mm apart in 3D."""
    a, b = np.array([78.0, -88.0, -52.0]), np.array([103.0, -31.0, -42.0])
    x = np.concatenate([a + rng.normal(0, 8, (n, 3)), b + rng.normal(0, 3, (n, 3))])
    return a, b, x, np.r_[np.zeros(n, int), np.ones(n, int)]


def test_pooled_covariances_put_the_boundary_half_way_between_a_broad_and_a_narrow_class():
    a, b, x, y = _broad_and_narrow(np.random.default_rng(1))
    s = np.linspace(0, 1, 1001)[:, None]
    path = a + s * (b - a)
    cross = {}
    for pooling in (0.0, 1.0):
        p = recognize.Gaussians.train(x, y, [0, 1], pooling=pooling).posterior(path)
        cross[pooling] = s[np.argmax(p[:, 1] > p[:, 0]), 0]
    assert abs(cross[1.0] - 0.5) < 0.05                # the tied boundary: half-way
    assert cross[0.0] > 0.6                            # per class: the broad class swallows the move


def test_gaps_are_filled_along_the_trajectory():
    m = np.zeros((10, 1, 3))
    m[:, 0, 0] = np.arange(10.0)
    m[3:6] = np.nan
    np.testing.assert_allclose(recognize.fill_gaps(m)[:, 0, 0], np.arange(10.0))


def test_the_onset_measured_on_a_noisy_move_is_its_half_way_instant():
    # a minimum-jerk move (120 Hz) from a broad class to a narrow one, its half-way instant at frame 60,
    # slower in its first half than in its second, with marker noise; the class models see only targets
    rng = np.random.default_rng(2)
    a, b, x, y = _broad_and_narrow(rng)
    t = np.arange(121, dtype=float)
    s = np.where(t < 60, 0.5 * (t - 20) / 40, 0.5 + 0.5 * (t - 60) / 25)
    path = a + minimum_jerk(np.clip(s, 0, 1))[:, None] * (b - a) + rng.normal(0, 0.5, (121, 3))
    onsets = {}
    for pooling in (0.0, 1.0):
        p = recognize.Gaussians.train(x, y, [0, 1], pooling=pooling).posterior(path)
        ext = _extension(p, 1, 110, 0, 121, 0, 0)   # where the gesture starts to dominate
        onsets[pooling] = ext[0] - 0.5
    assert abs(onsets[1.0] - 60) <= 2                  # within 17 ms
    assert onsets[0.0] - 60 >= 3                       # the per-class boundary is late
