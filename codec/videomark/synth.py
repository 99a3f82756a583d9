"""Synthetic programme pictures that are hard on the video carrier.

Generated in code for the tests and the benchmarks: scenes of a few seconds
each, cut hard from one to the next, with moving gradients, film-grain noise,
text-like sharp edges (scrolling captions, thin vertical stripes right under
the band), bright tops (sky, white walls), dark tops, and fades to and from
black. ``frames()`` yields 8-bit 4:2:0 limited-range planes; ``write_video()``
encodes them with libx264 (and a tone as audio, so stream copying is tested).
"""

from __future__ import annotations

import subprocess
from typing import Iterator

import numpy as np

from ..media import ffmpeg_exe

SCENES = ("gradient-noise", "captions", "bright-top", "dark-top", "stripes", "fade")


def _scene_base(kind: str, w: int, h: int, g: np.random.Generator) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    if kind == "gradient-noise":
        return 60 + 120 * (xx / w) + 40 * np.sin(yy / h * 6.28 * g.uniform(0.5, 2))
    if kind == "captions":
        img = np.full((h, w), g.uniform(40, 120), np.float32)
        for _ in range(60):  # glyph-like blocks with sharp edges, many near the top
            x0, y0 = g.integers(0, w - 40), int(abs(g.normal(0, h / 4))) % (h - 20)
            img[y0:y0 + g.integers(4, 20), x0:x0 + g.integers(2, 40)] = g.choice([16.0, 235.0])
        return img
    if kind == "bright-top":
        return 235 - 150 * np.clip(yy / (0.6 * h), 0, 1) + 10 * np.sin(xx / 7.0)
    if kind == "dark-top":
        return 16 + 170 * np.clip((yy - 0.1 * h) / (0.8 * h), 0, 1) + 20 * np.sin(xx / 13.0)
    if kind == "stripes":  # detailed top lines: one-pixel stripes and checkers
        img = 128 + 100 * np.sign(np.sin(xx * np.pi / g.integers(1, 4) + 0.3)) * (yy < h * 0.1)
        return img + 60 * np.sin(yy / 3.0) * (yy >= h * 0.1)
    return 40 + 150 * (yy / h)  # fade


def frames(width: int, height: int, n_frames: int, fps: float = 25.0, seed: int = 0,
           scene_seconds: float = 2.0) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Yield ``(y, u, v)`` uint8 planes (4:2:0, limited range) of moving, noisy content."""
    g = np.random.default_rng(seed)
    noise = g.normal(0, 1, (height + 64, width + 64)).astype(np.float32)
    per_scene = max(1, int(round(scene_seconds * fps)))
    cw, ch = width // 2, height // 2
    cy, cx = np.mgrid[0:ch, 0:cw].astype(np.float32)
    base = None
    for i in range(n_frames):
        k, j = divmod(i, per_scene)
        if j == 0 or base is None:
            kind = SCENES[(k + seed) % len(SCENES)]
            base = _scene_base(kind, width, height, g)
            speed = g.integers(-6, 7, size=2)
            grain = float(g.uniform(3, 12))
            u = (128 + 40 * np.sin(cx / cw * 6.28 + k)).astype(np.uint8)
            v = (128 + 40 * np.cos(cy / ch * 6.28 + k)).astype(np.uint8)
        img = np.roll(base, (int(speed[0]) * j, int(speed[1]) * j), axis=(0, 1))
        oy, ox = g.integers(0, 64, size=2)
        img = img + grain * noise[oy:oy + height, ox:ox + width]
        if kind == "fade":
            a = j / per_scene
            img = 16 + (img - 16) * (1 - abs(2 * a - 1))  # from black, to black
        yield np.clip(img, 16, 235).astype(np.uint8), u, v


def write_video(path, width: int, height: int, fps_num: int, fps_den: int, seconds: float, *,
                seed: int = 0, encoder_args: tuple[str, ...] = ("-c:v", "libx264", "-preset", "veryfast",
                                                                 "-crf", "16"), audio: bool = True) -> None:
    """Encode ``seconds`` of :func:`frames` to ``path`` (with a 440 Hz tone as AAC audio)."""
    n = int(round(seconds * fps_num / fps_den))
    cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y",
           "-f", "rawvideo", "-pix_fmt", "yuv420p", "-s", f"{width}x{height}", "-r", f"{fps_num}/{fps_den}",
           "-i", "-"]
    if audio:
        cmd += ["-f", "lavfi", "-i", f"sine=frequency=440:sample_rate=48000:duration={seconds}"]
    cmd += ["-map", "0:v"] + (["-map", "1:a", "-c:a", "aac", "-b:a", "128k"] if audio else [])
    cmd += [*encoder_args, "-pix_fmt", "yuv420p", "-color_range", "tv", str(path)]
    p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for y, u, v in frames(width, height, n, fps_num / fps_den, seed):
            for plane in (y, u, v):
                p.stdin.write(plane.tobytes())
        p.stdin.close()
    except BrokenPipeError:
        pass
    err = p.stderr.read().decode("utf-8", "replace")
    if p.wait() != 0:
        from ..errors import MediaError
        raise MediaError(f"{path}: ffmpeg could not encode the test video: {err.strip()[-300:]}")


__all__ = ["frames", "write_video", "SCENES"]
