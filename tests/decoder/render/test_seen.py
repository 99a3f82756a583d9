import pytest
import numpy as np

from codec.cuer import handskel, shapes
from decoder.render import drive, seen


def test_every_key_held_by_the_performer_is_seen_as_its_shape():
    for s in range(1, 9):
        for p in range(1, 6):
            r = seen.seen_shape(drive.hand_points(s, p))
            assert r.shape == s and r.exact, (s, p, r)


def test_a_thumb_half_out_is_not_seen_out():
    """Shape 6's thumb left half-way to the palm (what the corpus cuer's dikeys gave at TV tempo): the picture
    shows an index alone, whatever the thumb-to-palm distance says."""
    a = shapes.target(6)
    half = a.copy()
    half[2:7] = 0.5 * (shapes.target(6)[2:7] + shapes.target(1)[2:7])
    t = drive.hand_target(6, 5)
    assert seen.seen_shape(drive.place(a, t.rot, t.tip, "index")).shape == 6
    r = seen.seen_shape(drive.place(half, t.rot, t.tip, "index"))
    assert r.shape == 1 and not r.out[0]


def test_a_thumb_pointing_at_the_camera_is_not_out():
    t = drive.hand_target(6, 3)
    # the hand turned about its fingers' axis until the thumb points at the viewer (codec x is forward)
    from codec.cuer.geometry import rotvec_to_matrix
    for ang in (np.pi / 2, -np.pi / 2):
        rot = rotvec_to_matrix(ang * t.rot[:, 0]) @ t.rot
        pts = drive.place(shapes.target(6), rot, t.tip, "index")
        thumb_dir = pts[handskel.POINTS.index("thumb_tip")] - pts[handskel.POINTS.index("thumb_mcp")]
        if thumb_dir[0] / np.linalg.norm(thumb_dir) > 0.6:
            assert not seen.seen_shape(pts).out[0]
            break
    else:
        raise AssertionError("no turn of the hand pointed its thumb at the camera")


@pytest.mark.slow
def test_the_synthesizers_keys_are_seen_as_their_shapes_at_tv_tempo():
    from codec.cuer import models
    from codec.synth import Synthesizer
    from cuecast.commands.synth import score_for_text
    m = models.load()
    sc = score_for_text("La chorale chante une chanson triste, et le chien gagne le long de la falaise.")
    tr = Synthesizer(m).synthesize(sc, fps=25)
    keys = [k for k in sc.keys if k.kind != "rest"]
    idx = [min(tr.n_frames - 1, (k.shape_target_ms * 25 + 500) // 1000) for k in keys]
    mk = m.generate(tr.params[idx])
    got = [seen.seen_shape_markers(x).shape for x in mk]
    assert sum(k.shape in (6, 7) for k in keys) >= 4
    assert [k.shape for k in keys] == got
