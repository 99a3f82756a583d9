import numpy as np
import pytest

from codec.cuer import faceskel
from decoder.render import drive
from decoder.render.renderer import Renderer, composite


def test_a_frame_is_rgba_transparent_around_the_cuer(renderer):
    img = renderer.render(drive.face_markers(faceskel.NEUTRAL), drive.hand_points(5, 1))
    assert img.shape == (160, 160, 4) and img.dtype == np.uint8
    assert img[0, 0, 3] == 0 and img[0, -1, 3] == 0            # the top corners are background
    view, proj, _ = renderer.camera.matrices(renderer.width, renderer.height)
    q = proj @ view @ np.array([0.0, -20.0, 90.0, 1.0])      # the middle of the face, where the camera puts it
    x, y = (q[0] / q[3] + 1) / 2 * renderer.width, (1 - q[1] / q[3]) / 2 * renderer.height
    assert img[int(y), int(x), 3] == 255                       # the face is opaque
    assert 0.25 < (img[..., 3] > 0).mean() < 0.9


def test_the_same_pose_gives_the_same_picture(renderer):
    a = renderer.render(None, drive.hand_points(2, 3))
    b = renderer.render(None, drive.hand_points(2, 3))
    assert np.array_equal(a, b)


def test_the_hand_hides_the_face_where_it_passes_in_front(renderer):
    face = drive.face_markers(faceskel.NEUTRAL)
    bare = renderer.render(face, None).astype(int)
    cued = renderer.render(face, drive.hand_points(5, 2)).astype(int)
    changed = np.abs(cued[..., :3] - bare[..., :3]).sum(-1) > 30
    # the hand covers some of what was face (opaque in both) and adds pixels where there was background
    assert (changed & (bare[..., 3] == 255)).sum() > 200
    assert ((cued[..., 3] == 255) & (bare[..., 3] == 0)).sum() > 100


def test_each_placement_puts_the_hand_somewhere_else(renderer):
    masks = []
    bare = renderer.render(None, None).astype(int)
    for p in range(1, 6):
        img = renderer.render(None, drive.hand_points(1, p)).astype(int)
        masks.append(np.abs(img - bare).sum(-1) > 30)
    cents = [np.argwhere(m).mean(0) for m in masks]
    for i in range(5):
        for j in range(i + 1, 5):
            assert np.linalg.norm(cents[i] - cents[j]) > 3.0, (i + 1, j + 1)


def test_bad_markers_are_refused(renderer):
    with pytest.raises(ValueError):
        renderer.render(np.zeros((62, 3)), None)
    bad = drive.face_markers(faceskel.NEUTRAL)
    bad[3, 0] = np.nan
    with pytest.raises(ValueError):
        renderer.render(bad, None)


def test_msaa_and_fxaa_draw_the_same_picture_up_to_the_edges(renderer):
    ms = Renderer((160, 160), aa="msaa")
    a = composite(ms.render(None, drive.hand_points(3, 4))).astype(int)
    b = composite(renderer.render(None, drive.hand_points(3, 4))).astype(int)
    assert np.median(np.abs(a - b)) <= 2
    with pytest.raises(ValueError):
        Renderer((160, 160), aa="ssaa")


def test_composite_puts_the_picture_on_a_plain_colour():
    rgba = np.zeros((2, 2, 4), np.uint8)
    rgba[0, 0] = (200, 100, 50, 255)
    rgba[0, 1] = (200, 100, 50, 128)
    out = composite(rgba, (0, 0, 0))
    assert tuple(out[0, 0]) == (200, 100, 50)
    assert tuple(out[1, 1]) == (0, 0, 0)
    assert 95 <= out[0, 1, 0] <= 105


def test_a_blink_closes_the_eyes(renderer):
    open_ = renderer.render(None, None).astype(int)
    shut = renderer.render(None, None, blink=1.0).astype(int)
    diff = np.abs(open_ - shut).sum(-1) > 40
    ys, xs = np.nonzero(diff)
    assert 10 < diff.sum() < 400                    # only the eyes change
    assert ys.max() - ys.min() < 30


@pytest.mark.slow
def test_a_renderer_made_on_another_thread_draws_the_same_picture(renderer):
    import gc
    from concurrent.futures import ThreadPoolExecutor
    want = renderer.render(None, drive.hand_points(1, 1))

    def work():
        return Renderer((160, 160)).render(None, drive.hand_points(1, 1))
    # each on a fresh thread, with the cycle collector running in between (it used to free one
    # renderer's GL objects in another thread's context: eyes, brows or the FXAA pass went missing)
    for _ in range(4):
        with ThreadPoolExecutor(1) as ex:
            got = ex.submit(work).result()
        gc.collect()
        assert np.array_equal(got, want)
    assert np.array_equal(renderer.render(None, drive.hand_points(1, 1)), want)


@pytest.mark.slow
def test_a_renderer_dropped_here_from_another_thread_leaves_this_ones_picture_alone(renderer):
    import gc
    import threading
    want = renderer.render(None, drive.hand_points(4, 2))
    made = []

    def work():
        r = Renderer((160, 160), aa="msaa")
        r.render(None, drive.hand_points(2, 3))
        made.append(r)
    t = threading.Thread(target=work)
    t.start()
    t.join()
    made.clear()                     # the other thread's renderer goes here, on this thread
    gc.collect()
    assert np.array_equal(renderer.render(None, drive.hand_points(4, 2)), want)
    # and one dropped on its own thread is freed there, by the next renderer or frame
    Renderer((160, 160)).render(None, None)
    gc.collect()
    assert np.array_equal(renderer.render(None, drive.hand_points(4, 2)), want)
