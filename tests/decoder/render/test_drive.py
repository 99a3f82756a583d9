import pytest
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


def _score(end_ms: int = 1500):
    ph = [PhonemeTime("b", 600, 680), PhonemeTime("ɔ̃", 680, 860)]
    k = KeyGesture(4, 2, "CV", ["b", "ɔ̃"], "bon", 0, 0, 410, 580, 900, 412, 580, 900)
    return Score(duration_ms=end_ms, phonemes=ph, keys=[k])


@pytest.mark.slow
def test_render_review_and_decode_draw_one_cuer_for_one_score(renderer):
    """`cuecast render --score` and the review page (ScoreDriver) and `cuecast decode` (pipeline._overlay on the
    K layer's resynthesis) show the same pictures, blinks included (t = 2520 ms is mid-blink)."""
    from fractions import Fraction
    from codec.cuer import models
    from decoder.pipeline import _overlay, cuer_track
    sc = _score(3000)
    times = [0, 560, 600, 2520]
    drv = drive.ScoreDriver(sc, fps=25)
    shown = list(drv.frames(renderer, times))
    n = 2520 // 40 + 1
    params = cuer_track(sc, 25, n, models=models.load())
    decoded = list(_overlay(models.load(), lambda: renderer, params, 25, n, Fraction(25), 0, {}))
    for t, img in zip(times, shown):
        assert np.array_equal(img, decoded[t // 40]), t
    assert drv.blink(2520) > 0.9


def test_the_driver_forms_the_key_at_its_target_and_rests_before():
    from decoder.render.hand import MarkerSkeleton
    from codec.cuer import shapes
    d = drive.ScoreDriver(_score(), fps=25)
    sk = MarkerSkeleton()
    ang, _ = sk.angles_and_pose(d.markers([580])[0][:50])
    # the four fingers out, the thumb folded (shape 4): the flexions within 0.35 rad of the chart's shape
    assert np.abs(ang[7:] - shapes.target(4)[7:]).max() < 0.35
    tip = handskel.tip_of("middle")
    at_key, at_rest = d.markers([580])[0][tip], d.markers([0])[0][tip]
    mouth = d.markers([580])[0][50 + faceskel.MARKERS.index("lip_corner_r")]
    assert np.linalg.norm(at_key - mouth) < 40 < np.linalg.norm(at_rest - mouth)
    assert d.duration_ms >= 1500


def test_the_lips_follow_the_phonemes():
    d = drive.ScoreDriver(_score(), fps=25)
    up = 50 + faceskel.MARKERS.index("inner_up_c")
    lo = 50 + faceskel.MARKERS.index("inner_lo_c")
    m = d.markers([640, 770])
    gap_b, gap_o = m[0][up, 2] - m[0][lo, 2], m[1][up, 2] - m[1][lo, 2]
    assert gap_b < gap_o - 2.0


def test_blinks_are_short_and_come_every_few_seconds():
    b = np.array([drive.ScoreDriver.blink(t) for t in range(0, 20000, 10)])
    shut = b > 0.5
    starts = np.flatnonzero(shut[1:] & ~shut[:-1])
    assert 4 <= len(starts) <= 8
    assert shut.mean() < 0.05
