import os

import numpy as np
import pytest

from codec.errors import InputError
from decoder.render import video


def _frames(n, w=64, h=48):
    out = []
    for i in range(n):
        f = np.zeros((h, w, 4), np.uint8)
        f[:, : (i + 1) * 8] = (200, 120, 90, 255)
        out.append(f)
    return out


@pytest.mark.parametrize("name", ["out.mp4", "out.webm", "out.mov", "out.gif"])
def test_a_video_file_has_every_frame_at_its_size(tmp_path, name):
    import av
    path = str(tmp_path / name)
    with video.open_writer(path, (64, 48), fps=10) as w:
        for f in _frames(5):
            w.write(f)
    assert os.path.exists(path) and not os.path.exists(path + ".part" + os.path.splitext(name)[1])
    with av.open(path) as c:
        frames = list(c.decode(video=0))
    assert len(frames) == 5
    assert (frames[0].width, frames[0].height) == (64, 48)


def test_a_frames_folder_keeps_the_alpha(tmp_path):
    from PIL import Image
    out = tmp_path / "frames"
    with video.open_writer(str(out) + "/", (64, 48), fps=25) as w:
        for f in _frames(3):
            w.write(f)
    names = sorted(os.listdir(out))
    assert names == ["frame_000000.png", "frame_000001.png", "frame_000002.png"]
    img = np.asarray(Image.open(out / names[0]))
    assert img.shape == (48, 64, 4) and img[0, 0, 3] == 255 and img[0, -1, 3] == 0


def test_unknown_formats_odd_sizes_and_missing_folders_are_user_errors(tmp_path):
    with pytest.raises(InputError, match="avi"):
        video.open_writer(str(tmp_path / "x.avi"), (64, 48))
    with pytest.raises(InputError, match="even"):
        video.open_writer(str(tmp_path / "x.mp4"), (63, 48))
    with pytest.raises(InputError, match="does not exist"):
        video.open_writer(str(tmp_path / "nope" / "x.mp4"), (64, 48))


def test_a_failed_render_leaves_no_file(tmp_path):
    path = str(tmp_path / "x.mp4")
    with pytest.raises(RuntimeError):
        with video.open_writer(path, (64, 48)) as w:
            w.write(_frames(1)[0])
            raise RuntimeError("stop")
    assert os.listdir(tmp_path) == []
