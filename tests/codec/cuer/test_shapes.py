import numpy as np

from codec.cuer import handskel, shapes


def _d(m, a, b):
    return np.linalg.norm(m[..., handskel.marker_index(a), :] - m[..., handskel.marker_index(b), :], axis=-1)


def test_every_shape_has_a_target_within_limits():
    assert shapes.SHAPES == tuple(range(9))
    for s in shapes.SHAPES:
        t = shapes.target(s)
        assert t.shape == (23,)
        assert np.all(t >= handskel.LIMITS[:, 0]) and np.all(t <= handskel.LIMITS[:, 1])


def test_the_chart_distances_tell_the_shapes_apart_across_realisations():
    rng = np.random.default_rng(3)
    m = {s: handskel.forward(shapes.realize([s] * 30, rng))["markers"] for s in range(9)}
    # 2 vs 8: index and middle together, or spread
    assert _d(m[8], "index_tip", "middle_tip").min() > _d(m[2], "index_tip", "middle_tip").max()
    # 1 vs 6 and 2 vs 7: the thumb out, or folded on the palm
    for folded, out in ((1, 6), (2, 7)):
        assert _d(m[out], "thumb_tip", "boh_center").min() > _d(m[folded], "thumb_tip", "boh_center").max()
    # index extended in 1, folded in 3
    assert _d(m[1], "index_pp_prox", "index_tip").min() > _d(m[3], "index_pp_prox", "index_tip").max()


def test_realisations_vary():
    rng = np.random.default_rng(4)
    a = shapes.realize([5] * 50, rng)
    assert 0.02 < a.std(0).mean() < 0.15
