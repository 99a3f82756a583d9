"""Natural-looking programme pictures for the picture carrier's bench and tests.

Not cuecast's own material and not the carrier's: scenes drawn from 1/f
("pink") random fields, whose power spectrum falls like that of photographs
(amplitude ~ 1/f), with hard-edged objects over them, film grain, a camera
that pans and zooms, and objects that move on their own. Five kinds:

- ``textured``: a detailed landscape-like field under a slow pan, with grain;
- ``flat``: a smooth sky gradient over most of the frame, a textured strip at the bottom;
- ``dark``: the textured field squeezed into luma 16–60 (a night scene);
- ``moving``: faster pan and zoom, two objects crossing the frame;
- ``slate``: one flat colour (a caption slate), nothing moving.

``frames(kind, w, h, n, seed)`` yields 8-bit 4:2:0 limited-range planes;
``write(path, kind, ...)`` encodes them losslessly (FFV1 in MKV) or with the
options given.
"""

from __future__ import annotations

import subprocess
from typing import Iterator, Sequence

import numpy as np

from codec.media import ffmpeg_exe

KINDS = ("textured", "flat", "dark", "moving", "slate")


def pink_field(h: int, w: int, g: np.random.Generator, beta: float = 1.0) -> np.ndarray:
    """A zero-mean, unit-variance random field with amplitude spectrum ~ 1/f^beta."""
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    amp = 1.0 / f ** beta
    amp[0, 0] = 0.0
    ph = g.uniform(0, 2 * np.pi, amp.shape)
    x = np.fft.irfft2(amp * np.exp(1j * ph), s=(h, w)).astype(np.float32)
    return (x - x.mean()) / (x.std() + 1e-9)


def _objects(img: np.ndarray, g: np.random.Generator, n: int, lo: float, hi: float) -> None:
    h, w = img.shape
    yy, xx = np.mgrid[0:h, 0:w]
    for _ in range(n):
        cy, cx = g.uniform(0, h), g.uniform(0, w)
        ry, rx = g.uniform(0.02, 0.12) * h, g.uniform(0.02, 0.12) * w
        m = ((yy - cy) / ry) ** 2 + ((xx - cx) / rx) ** 2 < 1
        img[m] = g.uniform(lo, hi) + 0.3 * (img[m] - img[m].mean())


def _scene(kind: str, w: int, h: int, g: np.random.Generator) -> np.ndarray:
    """The world the camera looks at: larger than the frame (room to pan and zoom)."""
    H, W = int(h * 1.4) + 8, int(w * 1.4) + 8
    if kind == "slate":
        return np.full((H, W), g.uniform(30, 180), np.float32)
    base = pink_field(H, W, g, 1.0)
    detail = pink_field(H, W, g, 0.6)
    img = 120 + 35 * base + 10 * detail
    if kind == "flat":
        yy = np.arange(H, dtype=np.float32)[:, None] / H
        sky = 170 - 70 * yy + 0 * base
        ground = (yy > 0.6).astype(np.float32)
        img = sky * (1 - ground) + (90 + 30 * base + 12 * detail) * ground
        return img.astype(np.float32)
    _objects(img, g, 12, 40, 220)
    if kind == "dark":
        img = 16 + (img - img.min()) / (np.ptp(img) + 1e-9) * 44
    return img.astype(np.float32)


def frames(kind: str, width: int, height: int, n_frames: int, seed: int = 0
           ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Yield ``(y, u, v)`` uint8 planes of ``n_frames`` of a scene of ``kind``."""
    if kind not in KINDS:
        raise ValueError(f"kind {kind!r}: one of {', '.join(KINDS)}")
    g = np.random.default_rng(seed)
    world = _scene(kind, width, height, g)
    H, W = world.shape
    u = np.full((height // 2, width // 2), int(g.integers(110, 146)), np.uint8)
    v = np.full((height // 2, width // 2), int(g.integers(110, 146)), np.uint8)
    grain = {"textured": 2.5, "flat": 1.2, "dark": 1.5, "moving": 2.5, "slate": 0.0}[kind]
    speed = {"textured": 1.0, "flat": 0.6, "dark": 0.8, "moving": 4.0, "slate": 0.0}[kind]
    noise = g.normal(0, 1, (height + 32, width + 32)).astype(np.float32) if grain else None
    sprites = []
    if kind == "moving":
        for _ in range(2):
            s = 120 + 60 * pink_field(height // 4, width // 8, g, 1.0)
            sprites.append((s, g.uniform(-8, 8, 2), g.uniform(0, 1, 2)))
    for i in range(n_frames):
        zoom = 1.0 + (0.08 * np.sin(i / 80.0) if kind == "moving" else 0.0)
        ch, cw = int(height * zoom), int(width * zoom)
        oy = int((H - ch) / 2 + speed * 0.3 * i * np.sin(i / 150.0)) % max(1, H - ch)
        ox = int((W - cw) / 2 + speed * i) % max(1, W - cw)
        view = world[oy:oy + ch, ox:ox + cw]
        if zoom != 1.0:                                       # nearest resampling: cheap, keeps detail
            yi = (np.arange(height) * ch // height)
            xi = (np.arange(width) * cw // width)
            view = view[yi][:, xi]
        img = view.copy()
        for s, vel, pos in sprites:
            sh, sw = s.shape
            y0 = int(pos[0] * (height - sh) + vel[0] * i) % (height - sh)
            x0 = int(pos[1] * (width - sw) + vel[1] * i) % (width - sw)
            img[y0:y0 + sh, x0:x0 + sw] = s
        if noise is not None:
            a, b = g.integers(0, 32, 2)
            img = img + grain * noise[a:a + height, b:b + width]
        yield np.clip(img, 16, 235).astype(np.uint8), u, v


def write(path, kind: str, width: int, height: int, n_frames: int, fps: int = 25, seed: int = 0,
          encoder_args: Sequence[str] = ("-c:v", "ffv1", "-level", "3")) -> None:
    """Encode ``n_frames`` of :func:`frames` to ``path`` (lossless FFV1 by default)."""
    cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y", "-f", "rawvideo",
           "-pix_fmt", "yuv420p", "-s", f"{width}x{height}", "-r", str(fps), "-i", "-", *encoder_args,
           "-pix_fmt", "yuv420p", str(path)]
    p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for y, u, v in frames(kind, width, height, n_frames, seed):
            p.stdin.write(y.tobytes())
            p.stdin.write(u.tobytes())
            p.stdin.write(v.tobytes())
        p.stdin.close()
    except BrokenPipeError:
        pass
    err = p.stderr.read().decode("utf-8", "replace")
    if p.wait() != 0:
        raise RuntimeError(f"{path}: ffmpeg could not write the material: {err.strip()[-300:]}")
