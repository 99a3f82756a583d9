import numpy as np

from codec.cuer import handskel
from codec.cuer.geometry import pose, rotvec_to_matrix


def test_hand_has_23_joints_50_markers_and_11_on_the_back():
    assert len(handskel.JOINTS) == 23 and len(set(handskel.JOINTS)) == 23
    assert handskel.LIMITS.shape == (23, 2) and np.all(handskel.LIMITS[:, 0] < handskel.LIMITS[:, 1])
    assert len(handskel.MARKERS) == 50 and len(set(handskel.MARKERS)) == 50
    assert all(handskel.MARKERS[i].startswith(("boh_", "index_mc", "middle_mc", "ring_mc", "little_mc"))
               for i in handskel.BACK)
    assert len(handskel.BACK) == 11


def test_forward_keeps_bone_lengths_whatever_the_angles():
    rng = np.random.default_rng(0)
    lo, hi = handskel.LIMITS.T
    ang = rng.uniform(lo, hi, (20, 23))
    pts = handskel.forward(ang)["points"]
    P = {n: pts[:, i] for i, n in enumerate(handskel.POINTS)}
    for f in handskel.FINGERS:
        for (a, b), seg in zip((("mcp", "pip"), ("pip", "dip"), ("dip", "tip")), ("pp", "mp", "dp")):
            d = np.linalg.norm(P[f"{f}_{a}"] - P[f"{f}_{b}"], axis=-1)
            np.testing.assert_allclose(d, handskel.BONES[f"{f}_{seg}"].length, atol=1e-9)


def test_wrist_pose_moves_the_hand_rigidly():
    ang = handskel.NEUTRAL
    T = pose(rotvec_to_matrix(np.array([0.3, -0.2, 0.5])), np.array([10.0, -50.0, 200.0]))
    a = handskel.forward(ang)["markers"]
    b = handskel.forward(ang, T)["markers"]
    np.testing.assert_allclose(b, a @ T[:3, :3].T + T[:3, 3], atol=1e-9)


def test_skin_slides_so_marker_distances_on_one_phalanx_change_with_flexion():
    i, j = handskel.marker_index("index_pp_prox"), handskel.marker_index("index_pp_dist")
    ang = handskel.NEUTRAL.copy()
    ang[handskel.JOINTS.index("index_mcp_flex")] = 0.0
    ang[handskel.JOINTS.index("index_pip")] = 0.0
    d0 = np.linalg.norm(np.subtract(*handskel.forward(ang)["markers"][[i, j]]))
    ang[handskel.JOINTS.index("index_mcp_flex")] = 1.4
    ang[handskel.JOINTS.index("index_pip")] = 1.6
    d1 = np.linalg.norm(np.subtract(*handskel.forward(ang)["markers"][[i, j]]))
    assert abs(d1 - d0) > 1.5      # mm: the skin is not the bone


def test_flexion_brings_the_finger_tip_toward_the_palm():
    ang = handskel.NEUTRAL.copy()
    tip = handskel.tip_of("middle")
    open_ = handskel.forward(ang)["markers"][tip]
    for j in ("middle_mcp_flex", "middle_pip", "middle_dip"):
        ang[handskel.JOINTS.index(j)] = 1.3
    closed = handskel.forward(ang)["markers"][tip]
    assert closed[0] < open_[0] - 40 and closed[2] < open_[2]
