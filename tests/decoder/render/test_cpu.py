import numpy as np

from codec.cuer import faceskel
from decoder.render import drive
from decoder.render.cpu import CpuRenderer
from decoder.render.renderer import make_renderer


def test_the_cpu_fallback_draws_the_same_cuer_in_the_same_place(renderer):
    cpu = CpuRenderer((160, 160))
    face, hand = drive.face_markers(faceskel.NEUTRAL), drive.hand_points(1, 2)
    a = cpu.render(face, hand)
    b = renderer.render(face, hand)
    assert a.shape == b.shape == (160, 160, 4)
    ma, mb = a[..., 3] > 128, b[..., 3] > 128
    iou = (ma & mb).sum() / (ma | mb).sum()
    assert iou > 0.93
    # the hand is drawn over the face in both: the pixels the hand adds agree
    bare = cpu.render(face, None)
    hand_cpu = np.abs(a.astype(int) - bare.astype(int)).sum(-1) > 30
    hand_gl = np.abs(b.astype(int) - renderer.render(face, None).astype(int)).sum(-1) > 30
    assert (hand_cpu & hand_gl).sum() > 0.7 * hand_gl.sum()


def test_the_backend_can_be_forced(monkeypatch):
    monkeypatch.setenv("CUECAST_RENDER_BACKEND", "cpu")
    assert isinstance(make_renderer((64, 64)), CpuRenderer)
