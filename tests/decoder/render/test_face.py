import pytest
import numpy as np

from codec.cuer import faceskel
from decoder.render import drive, face


def _nearest(points, surface):
    d = np.linalg.norm(points[:, None, :] - surface[None, :, :], axis=-1)
    return d.min(1)


def test_frames_convert_both_ways():
    p = np.array([[1.0, 2.0, 3.0]])
    assert np.allclose(face.to_render(p), [[2.0, 3.0, 1.0]])
    assert np.allclose(face.from_render(face.to_render(p)), p)


@pytest.mark.slow
def test_every_face_marker_lies_on_the_skin_template(rig):
    from decoder.render.meshes import uv_sphere
    d, _, _ = uv_sphere(240, 200, front_bias=0.45)
    dense = face.head_surface(d)                       # the template's surface, finely sampled
    dist = _nearest(face.REST[rig.face_ids], dense)
    assert np.percentile(dist, 90) < 2.0 and dist.max() < 3.5


def test_placement_points_touch_the_skin(rig):
    skin = np.concatenate([rig.head.pos, rig.neck0.pos])
    for name in ("mouth", "chin", "cheek", "throat"):
        p = face.to_render(faceskel.PLACEMENT_POINTS[name])[None]
        assert _nearest(p, skin)[0] < 12.0, name


def test_rest_markers_leave_the_skin_where_it_is(rig):
    ff = rig(drive.face_markers(faceskel.NEUTRAL * 0))
    moved = np.linalg.norm(ff.skin - rig.head.pos, axis=1)
    far = np.abs(rig.head.pos[:, 1] + 40) > 60          # away from the mouth and jaw
    assert np.median(moved[far]) < 0.5


def test_opening_the_jaw_opens_the_mouth_and_lowers_the_chin(rig):
    closed = drive.viseme_articulation("p")
    wide = drive.viseme_articulation("a")
    fc, fw = rig(drive.face_markers(closed)), rig(drive.face_markers(wide))
    assert fc.opening < 2.0 < 8.0 < fw.opening
    chin = face.IDX["chin_c"]
    lo_c = rig.head.pos[np.argmin(np.linalg.norm(rig.head.pos - face.REST[chin], axis=1))]
    i = np.argmin(np.linalg.norm(rig.head.pos - lo_c, axis=1))
    assert fw.skin[i, 1] < fc.skin[i, 1] - 5.0


def test_head_pose_is_recovered_from_rigidly_moved_markers(rig):
    from codec.cuer.geometry import pose, rotvec_to_matrix
    h = pose(rotvec_to_matrix(np.array([0.05, -0.1, 0.03])), np.array([4.0, -3.0, 6.0]))
    ff = rig(drive.face_markers(faceskel.NEUTRAL, h))
    r = face.C @ h[:3, :3] @ face.C.T
    assert np.allclose(ff.pose[:3, :3], r, atol=1e-3)
    assert np.allclose(ff.pose[:3, 3], face.to_render(h[:3, 3]), atol=0.5)


def test_the_mouth_rim_follows_the_inner_lips(rig):
    ff = rig(drive.face_markers(drive.viseme_articulation("a")))
    local = (face.to_render(drive.face_markers(drive.viseme_articulation("a"))))
    top = local[face.IDX["inner_up_c"]]
    rim = ff.skin[rig.rim_up]
    mid = rim[np.argmin(np.abs(rig.head.pos[rig.rim_up, 0]))]
    assert np.linalg.norm(mid[:2] - top[:2]) < 2.0
