"""Frames out: RGBA pictures to a video file, an animated GIF or a folder of PNGs.

    with open_writer("cuer.mp4", (360, 360), fps=25) as w:
        w.write(rgba)                       # (H, W, 4) uint8, once per frame

input: RGBA frames of one size; output, chosen by the path:
- ``*.mp4``  H.264 (yuv420p) over the plain background: no alpha in H.264;
- ``*.mov``  QuickTime Animation (qtrle, argb): lossless, with alpha, for compositing;
- ``*.webm`` VP9 with alpha (yuva420p);
- ``*.gif``  an animated GIF over the plain background (for documentation);
- a folder (a path ending in ``/`` or an existing directory, or no suffix):
  ``frame_000000.png`` ... with alpha.
ffmpeg is imageio-ffmpeg's (``codec.media.ffmpeg_exe``); frames are piped in raw.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np

from codec.errors import InputError, MediaError
from codec.media import ffmpeg_exe

from .renderer import composite
from .scene import BACKGROUND

FORMATS = (".mp4", ".mov", ".webm", ".gif")


def kind_of(path: str) -> str:
    p = str(path)
    if p.endswith(("/", os.sep)) or os.path.isdir(p) or not Path(p).suffix:
        return "frames"
    suf = Path(p).suffix.lower()
    if suf not in FORMATS:
        raise InputError(f"{path}: cannot write {suf!r} (write {', '.join(FORMATS)} or a folder ending in /)")
    return suf[1:]


class _Writer:
    def __init__(self, path: str, size: tuple[int, int], fps: int):
        self.path, self.size, self.fps = str(path), (int(size[0]), int(size[1])), int(fps)
        self.n = 0

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        self.close(ok=exc_type is None)
        return False

    def _check(self, rgba: np.ndarray) -> np.ndarray:
        w, h = self.size
        if rgba.shape != (h, w, 4) or rgba.dtype != np.uint8:
            raise ValueError(f"frame {self.n}: expected ({h}, {w}, 4) uint8, got {rgba.shape} {rgba.dtype}")
        return rgba

    def write(self, rgba: np.ndarray) -> None:
        raise NotImplementedError

    def close(self, ok: bool = True) -> None:
        raise NotImplementedError


class FramesWriter(_Writer):
    def __init__(self, path, size, fps):
        super().__init__(path, size, fps)
        try:
            os.makedirs(self.path, exist_ok=True)
        except OSError as e:
            raise InputError(f"{path}: cannot make the frames folder ({e.strerror})") from None

    def write(self, rgba):
        from PIL import Image
        Image.fromarray(self._check(rgba), "RGBA").save(os.path.join(self.path, f"frame_{self.n:06d}.png"),
                                                        compress_level=1)
        self.n += 1

    def close(self, ok=True):
        pass


class FFmpegWriter(_Writer):
    """Frames piped to ffmpeg; the file appears under its name only when complete."""

    _ARGS = {
        "mp4": ["-c:v", "libx264", "-preset", "veryfast", "-crf", "18", "-pix_fmt", "yuv420p", "-movflags", "+faststart"],
        "mov": ["-c:v", "qtrle", "-pix_fmt", "argb"],
        "webm": ["-c:v", "libvpx-vp9", "-pix_fmt", "yuva420p", "-b:v", "0", "-crf", "30", "-row-mt", "1"],
        "gif": ["-filter_complex", "[0:v]split[a][b];[a]palettegen=stats_mode=diff[p];[b][p]paletteuse=dither=bayer:bayer_scale=4",
                "-loop", "0"],
    }

    def __init__(self, path, size, fps, kind):
        super().__init__(path, size, fps)
        self.kind = kind
        self.flat = kind in ("mp4", "gif")
        w, h = self.size
        if kind == "mp4" and (w % 2 or h % 2):
            raise InputError(f"{path}: H.264 needs an even size, not {w}x{h} (use --size {w + w % 2}x{h + h % 2})")
        self.tmp = f"{self.path}.part{Path(self.path).suffix}"
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y",
               "-f", "rawvideo", "-pix_fmt", "rgb24" if self.flat else "rgba", "-s", f"{w}x{h}",
               "-r", str(self.fps), "-i", "-", *self._ARGS[kind], self.tmp]
        try:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        except OSError as e:
            raise MediaError(f"{path}: cannot start ffmpeg ({e})") from None

    def write(self, rgba):
        rgba = self._check(rgba)
        data = composite(rgba, BACKGROUND) if self.flat else rgba
        try:
            self.proc.stdin.write(np.ascontiguousarray(data).tobytes())
        except BrokenPipeError:
            err = self.proc.stderr.read().decode("utf-8", "replace").strip()
            raise MediaError(f"{self.path}: ffmpeg stopped: {err or 'broken pipe'}") from None
        self.n += 1

    def close(self, ok=True):
        try:
            self.proc.stdin.close()
        except BrokenPipeError:
            pass
        err = self.proc.stderr.read().decode("utf-8", "replace").strip()
        rc = self.proc.wait()
        if not ok:
            _remove(self.tmp)
            return
        if rc != 0:
            _remove(self.tmp)
            raise MediaError(f"{self.path}: ffmpeg failed writing the video: {err.splitlines()[-1] if err else rc}")
        os.replace(self.tmp, self.path)


def _remove(p):
    try:
        os.remove(p)
    except OSError:
        pass


def open_writer(path: str, size: tuple[int, int], fps: int = 25) -> _Writer:
    if fps < 1 or fps > 120:
        raise InputError(f"--fps {fps}: give 1 to 120 frames per second")
    kind = kind_of(path)
    parent = Path(path).parent if kind != "frames" else None
    if parent is not None and not parent.exists():
        raise InputError(f"{path}: the folder {parent} does not exist")
    if kind == "frames":
        return FramesWriter(path, size, fps)
    return FFmpegWriter(path, size, fps, kind)
