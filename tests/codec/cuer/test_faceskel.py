import numpy as np

from codec.cuer import faceskel
from codec.cuer.geometry import pose, rotvec_to_matrix


def test_face_has_63_markers_and_7_articulations():
    assert len(faceskel.MARKERS) == 63 and len(set(faceskel.MARKERS)) == 63
    assert len(faceskel.ARTICULATIONS) == 7
    assert set(faceskel.PLACEMENT_POINTS) == {"side", "mouth", "chin", "cheek", "throat", "rest"}


def test_rigid_markers_do_not_move_with_articulation():
    rng = np.random.default_rng(1)
    art = rng.uniform(faceskel.LIMITS[:, 0], faceskel.LIMITS[:, 1], (10, 7))
    m = faceskel.forward(art)
    np.testing.assert_allclose(m[:, list(faceskel.RIGID)], np.broadcast_to(faceskel.REST[list(faceskel.RIGID)], (10, len(faceskel.RIGID), 3)))


def test_jaw_opening_lowers_the_chin_and_closure_shuts_the_lips():
    a = faceskel.NEUTRAL.copy()
    c = faceskel.MARKERS.index("chin_c")
    up, lo = faceskel.MARKERS.index("inner_up_c"), faceskel.MARKERS.index("inner_lo_c")
    a[0] = 0.0
    closed = faceskel.forward(a)
    a[0] = 0.3
    opened = faceskel.forward(a)
    assert opened[c, 2] < closed[c, 2] - 15
    a[5] = 1.0
    shut = faceskel.forward(a)
    assert abs(shut[up, 2] - shut[lo, 2]) < 1.5 < abs(opened[up, 2] - opened[lo, 2])


def test_throat_follows_the_head_only_in_part():
    T = pose(rotvec_to_matrix(np.array([0.0, 0.25, 0.0])), np.array([0.0, 0.0, 0.0]))
    rest = faceskel.forward(faceskel.NEUTRAL)
    moved = faceskel.forward(faceskel.NEUTRAL, T)
    rigid = list(faceskel.RIGID)
    np.testing.assert_allclose(moved[rigid], rest[rigid] @ T[:3, :3].T, atol=1e-9)
    i = faceskel.MARKERS.index("sternal_notch")
    full = rest[i] @ T[:3, :3].T
    assert np.linalg.norm(moved[i] - rest[i]) < 0.3 * np.linalg.norm(full - rest[i])
