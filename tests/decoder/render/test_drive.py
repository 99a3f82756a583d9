import numpy as np

from codec import chart
from codec.cuer import faceskel, handskel
from codec.score import KeyGesture, PhonemeTime, Score
from decoder.render import drive


def test_the_reference_fingertip_lands_on_the_placement_point():
    for s in range(1, 9):
        for p in range(1, 6):
            pts = drive.hand_points(s, p)
            t = drive.hand_target(s, p)
            fk = handskel.forward(t.angles)
            finger = "index" if chart.REFERENCE_FINGER[s] == 1 else "middle"
            tip_local = fk["markers"][handskel.tip_of(finger)]
            # the posed hand's points are the local ones moved rigidly: recover the move from the wrist frame
            trans = pts[0] - t.rot @ fk["points"][0]
            tip = t.rot @ tip_local + trans
            assert np.allclose(tip, faceskel.placement_point(p) + drive.TOUCH_MM, atol=1e-6), (s, p)


def test_jaw_opening_lowers_the_chin_whatever_the_model_sign():
    i = faceskel.MARKERS.index("chin_c")
    a0, a1 = faceskel.NEUTRAL.copy(), faceskel.NEUTRAL.copy()
    a0[0], a1[0] = 0.02, 0.3
    assert drive.face_markers(a1)[i, 2] < drive.face_markers(a0)[i, 2] - 10


def _score():
    ph = [PhonemeTime("b", 600, 680), PhonemeTime("ɔ̃", 680, 860)]
    k = KeyGesture(4, 2, "CV", ["b", "ɔ̃"], "bon", 0, 0, 410, 580, 900, 412, 580, 900)
    return Score(duration_ms=1500, phonemes=ph, keys=[k])


def test_the_driver_holds_the_key_at_its_target_and_rests_before():
    d = drive.ScoreDriver(_score())
    _, hand = d.frame(580)
    want = drive.hand_points(4, 2)
    assert np.abs(hand - want).max() < 1e-6
    _, start = d.frame(0)
    assert np.abs(start - drive.hand_points(0, 0)).max() < 1e-6
    assert d.duration_ms >= 1500


def test_the_driver_moves_smoothly_between_rest_and_the_key():
    d = drive.ScoreDriver(_score())
    tips = np.array([d.frame(t)[1][handskel.POINTS.index("middle_tip")] for t in range(300, 700, 20)])
    steps = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    moving = steps[steps > 0.5]
    # a bell-shaped speed profile (minimum jerk: peak = 1.875 x mean), no jump
    assert moving.max() < 2.5 * moving.mean()
    assert np.linalg.norm(tips[-1] - tips[0]) > 100.0


def test_the_lips_follow_the_phonemes():
    d = drive.ScoreDriver(_score())
    lo = faceskel.MARKERS.index("inner_lo_c")
    up = faceskel.MARKERS.index("inner_up_c")
    gap_b = d.frame(640)[0][up, 2] - d.frame(640)[0][lo, 2]
    gap_o = d.frame(770)[0][up, 2] - d.frame(770)[0][lo, 2]
    assert gap_b < 2.5 < gap_o


def test_blinks_are_short_and_come_every_few_seconds():
    b = np.array([drive.ScoreDriver.blink(t) for t in range(0, 20000, 10)])
    shut = b > 0.5
    starts = np.flatnonzero(shut[1:] & ~shut[:-1])
    assert 4 <= len(starts) <= 8
    assert shut.mean() < 0.05
