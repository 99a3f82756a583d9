import numpy as np

from codec.synth import targets as T


def _track():
    t = np.arange(0.0, 1001.0, 1000 / 120)
    x = np.stack([np.sin(t / 97.0), np.cos(t / 61.0)], 1)
    return t, x


def test_the_tracks_hold_each_target_over_its_hold_and_nothing_jumps():
    t, x = _track()
    c, h = [300.0, 520.0, 700.0], [40.0, 30.0, 25.0]
    tg = np.array([[2.0, -1.0], [-1.5, 0.5], [0.3, 2.0]])
    y = T.hold(x, t, c, h, tg)
    for ci, hi, g in zip(c, h, tg):
        inside = (t >= ci - hi) & (t <= ci + hi)
        assert inside.sum() >= 6 and np.allclose(y[inside], g)
    # nothing jumps at the edges of a hold: the step there is the tracks' own (read up to twice as fast)
    own = np.abs(np.diff(x, axis=0)).max()
    for ci, hi in zip(c, h):
        for edge in (ci - hi, ci + hi):
            j = int(np.searchsorted(t, edge))
            assert np.abs(y[j] - y[j - 1]).max() < 2 * own, edge
    # far from every hold the tracks are their own
    far = (t < c[0] - h[0] - T.EDGE_MS) | (t > c[-1] + h[-1] + T.EDGE_MS)
    assert np.array_equal(y[far], x[far])


def test_holds_are_cut_to_share_the_time_with_their_neighbours_but_keep_a_picture_at_25_fps():
    h = T.half_widths([0.0, 60.0, 400.0, 1000.0], 40.0)
    assert h[0] == h[1] == T.MIN_HALF_MS       # 60 ms apart: 0.3 x 60 = 18 < 20, and 20 fits in the gap
    assert h[2] == h[3] == 40.0
    tight = T.half_widths([0.0, 30.0], 40.0)
    assert np.all(tight <= 0.45 * 30.0)         # never overlapping
