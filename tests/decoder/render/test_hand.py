import pytest
import numpy as np

from codec.cuer import handskel
from decoder.render import drive, hand
from decoder.render.face import to_render


def test_capsules_cover_the_fingers_and_the_palm_frame_is_right_handed():
    pts = drive.hand_points(5, 2)
    hf = hand.hand_frame(pts)
    assert hf.capsules.shape[1] == 12
    assert 10 < hf.n_hand < len(hf.capsules)
    assert np.linalg.det(hf.palm[:3, :3]) > 0


def test_the_fingertip_capsule_ends_at_the_fingertip():
    pts = drive.hand_points(1, 2)
    hf = hand.hand_frame(pts)
    tip = to_render(pts[handskel.POINTS.index("index_tip")])
    # the rounded end of a distal capsule: end point + its radius along the finger
    ends = hf.capsules[:, 3:6] + (hf.capsules[:, 3:6] - hf.capsules[:, 0:3]) / \
        np.linalg.norm(hf.capsules[:, 3:6] - hf.capsules[:, 0:3], axis=1, keepdims=True) * hf.capsules[:, 7:8]
    assert np.linalg.norm(ends - tip, axis=1).min() < 3.0


def test_the_elbow_hangs_below_the_hand_and_keeps_the_arm_lengths():
    for s, p in ((1, 2), (5, 1), (3, 5), (0, 0)):
        pts = to_render(drive.hand_points(s, p))
        wrist = pts[handskel.POINTS.index("wrist")]
        e = hand._elbow(wrist, pts[handskel.POINTS.index("forearm")])
        assert e[1] < wrist[1], (s, p)
        assert abs(np.linalg.norm(e - hand.SHOULDER) - hand.UPPER_ARM_MM) < 80


@pytest.mark.slow
def test_the_joint_centres_are_recovered_from_the_50_markers():
    from codec.cuer import shapes
    rng = np.random.default_rng(11)
    ms = hand.MarkerSkeleton()
    errs = []
    for s in range(1, 9):
        for p in (1, 2, 4):
            t = drive.hand_target(s, p, angles=shapes.realize([s], rng)[0])
            fk = handskel.forward(t.angles)
            pts = drive.place(t.angles, t.rot, t.tip, drive.REF_TIP[s])
            trans = pts[0] - t.rot @ fk["points"][0]
            markers = fk["markers"] @ t.rot.T + trans
            errs.append(np.linalg.norm(ms(markers) - pts, axis=1))
    e = np.array(errs)
    assert e.mean() < 2.5 and e.max() < 9.0


def test_a_frame_from_the_models_markers(renderer):
    from codec.cuer import models
    try:
        m = models.load()
    except Exception as e:  # the shipped models are another part's
        import pytest
        pytest.skip(f"no trained models: {e}")
    img = renderer.render_markers(m.generate(np.zeros(29)))
    assert img.shape == (160, 160, 4) and (img[..., 3] > 0).mean() > 0.25


def _knuckle_height(shape: int, finger: str = "middle") -> float:
    """How far the finger's knuckle reaches out of its joint centre, toward the back of the hand (mm)."""
    pts = to_render(drive.hand_points(shape, 2))
    hf = hand.hand_frame(drive.hand_points(shape, 2))
    g = lambda n: pts[handskel.POINTS.index(n)]
    x = g("middle_mcp") - g("wrist")
    y = g("index_mcp") - g("little_mcp")
    back = np.cross(x / np.linalg.norm(x), y - (y @ x) / (x @ x) * x)
    back /= np.linalg.norm(back)
    balls = hf.capsules[np.linalg.norm(hf.capsules[:, 3:6] - hf.capsules[:, 0:3], axis=1) < 0.1]
    mcp = g(f"{finger}_mcp")
    k = balls[np.argmin(np.linalg.norm(balls[:, 0:3] - mcp, axis=1))]
    assert np.linalg.norm(k[0:3] - mcp) < 12.0             # a knuckle ball sits at every knuckle
    return float((k[0:3] - mcp) @ back + k[6])


def test_the_knuckles_stand_out_of_the_back_of_a_fist_not_of_a_straight_finger():
    open_, fist = _knuckle_height(5), _knuckle_height(1)     # shape 1: the middle finger bent into the fist
    r = hand._R["middle"][0]
    assert fist > r + 1.5                                    # out of the finger's own surface
    assert open_ < r                                         # inside it
    assert fist > open_ + 3.0


def _thumb_drawn(shape):
    """The drawn thumb's ip and tip (the distal capsule's ends), and the models' thumb joints, in the
    palm's frame (x wrist -> knuckles, y toward the thumb, z out of the back of the hand)."""
    pts = to_render(drive.hand_points(shape, 3))
    g = lambda n: pts[handskel.POINTS.index(n)]
    w = g("wrist")
    x = g("middle_mcp") - w
    x /= np.linalg.norm(x)
    y = g("index_mcp") - g("little_mcp")
    y -= (y @ x) * x
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    loc = lambda q: np.array([(q - w) @ x, (q - w) @ y, (q - w) @ z])
    hf = hand.hand_frame(drive.hand_points(shape, 3))
    distal = hf.capsules[hf.n_hand - 2]           # the thumb's distal capsule (before the thenar)
    return loc(distal[0:3]), loc(distal[3:6]), loc(g("thumb_ip")), loc(g("thumb_tip"))


def test_a_folded_thumb_is_drawn_against_the_folded_fingers_an_extended_one_where_it_is():
    for s in (1, 2, 8):          # the models fold the thumb 60-80 mm out of the palm's side
        ip, end, ip_m, tip_m = _thumb_drawn(s)
        assert tip_m[2] < -70.0
        assert end[2] > tip_m[2] + 10.0           # nearer the palm than the models' tip
        assert 40.0 < end[0] < 75.0 and -20.0 < end[1] < 10.0   # over the folded middle and ring fingers
    ip, end, ip_m, tip_m = _thumb_drawn(4)        # the four fingers out: the thumb lies on the palm
    assert end[2] > -45.0
    for s in (5, 6, 7, 3, 0):    # extended; held by the folded index (3); the fist at rest
        ip, end, ip_m, tip_m = _thumb_drawn(s)
        assert np.linalg.norm(ip - ip_m) < 1e-3
        assert np.linalg.norm(end - tip_m) < 12.0   # shortened by the tip's rounded end only
