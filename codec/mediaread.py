"""Decoded audio and pictures, through an ffmpeg pipe.

input:  a path to anything ffmpeg reads, and what ``codec.probe.probe`` says of it;
output: read_audio(path)    -> Audio: float32 samples (n, channels) at the stream's own rate and channels
        audio_blocks(path)  -> the same, as a stream of (block, channels) arrays
        track_blocks(path)  -> one track's blocks, or several mono tracks' side by side
        video_frames(path)  -> uint8 pictures, one array per frame

Both the encoder and the decoder read media this way, so it lives here once. Every failure a
user can cause is a ``MediaError`` naming the file and what to do about it.
"""

from __future__ import annotations

import logging
import os
import subprocess
import threading
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .errors import MediaError
from .media import ffmpeg_exe
from .probe import MediaInfo, probe

log = logging.getLogger(__name__)

def track_blocks(path, tracks: list[int], info: MediaInfo, block: int = 1 << 18) -> Iterator[np.ndarray]:
    """Blocks of one audio track, or of several mono tracks side by side (one column each)."""
    its = [audio_blocks(path, block, t, info=info) for t in tracks]
    if len(its) == 1:
        yield from its[0]
        return
    for parts in zip(*its):
        k = min(len(p) for p in parts)
        yield np.hstack([p[:k] for p in parts])


# --- decoding through an ffmpeg pipe ---------------------------------------------------------

@dataclass(frozen=True)
class Audio:
    """Decoded audio: ``samples`` is float32 (n, channels) in [-1, 1]."""

    samples: np.ndarray
    sample_rate: int

    @property
    def channels(self) -> int:
        return int(self.samples.shape[1])

    @property
    def duration_ms(self) -> int:
        return len(self.samples) * 1000 // self.sample_rate


#: the tracks whose decoding errors were already logged (a track is often read more than once)
_WARNED: set[str] = set()


class _Reader:
    """An ffmpeg process decoding to a raw pipe; its stderr kept for the error message."""

    def __init__(self, args: list[str], what: str):
        self.what = what
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", *args, "pipe:1"]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0)
        self._err = bytearray()
        self._t = threading.Thread(target=self._drain, daemon=True)
        self._t.start()

    def _drain(self):
        for line in self.proc.stderr:
            if len(self._err) < 65536:
                self._err += line

    def read_exact(self, n: int) -> bytes:
        """Up to n bytes; fewer only at the end of the stream."""
        buf = bytearray()
        out = self.proc.stdout
        while len(buf) < n:
            chunk = out.read(n - len(buf))
            if not chunk:
                break
            buf += chunk
        return bytes(buf)

    def finish(self) -> None:
        self.proc.stdout.close()
        rc = self.proc.wait()
        self._t.join(timeout=5)
        if rc != 0:
            tail = self._err.decode("utf-8", "replace").strip().splitlines()[-3:]
            raise MediaError(f"{self.what}: ffmpeg failed: {' / '.join(tail) or 'exit status %d' % rc}")
        if self._err.strip() and self.what not in _WARNED:
            # damaged packets that ffmpeg concealed and went past: said (once per track), not silent
            _WARNED.add(self.what)
            lines = self._err.decode("utf-8", "replace").strip().splitlines()
            log.warning("%s: ffmpeg met %d error(s) and went on (damaged packets, concealed): %s",
                        self.what, len(lines), " / ".join(lines[:2]))

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        try:
            self.proc.stdout.close()
        except OSError:
            pass


def audio_blocks(path: str | os.PathLike, block: int = 48000, stream: int = 0, *,
                 sample_rate: int | None = None, channels: int | None = None,
                 start_ms: int = 0, duration_ms: int | None = None,
                 info: MediaInfo | None = None) -> Iterator[np.ndarray]:
    """Decode audio track ``stream`` (0 = the first audio track) as float32 blocks (block, channels).

    The rate and channels are the stream's own unless given (then ffmpeg resamples/downmixes);
    the last block may be shorter. The first sample is the stream's first presented sample
    (encoder priming removed as the container says).
    """
    info = info or probe(path)
    a = info.audio_stream(stream)
    sr = sample_rate or a.sample_rate
    ch = channels or a.channels
    if not sr or not ch:
        raise MediaError(f"{path}: audio track {stream} has no sample rate or channel count ffmpeg can decode")
    args = []
    if start_ms:
        args += ["-ss", f"{start_ms / 1000:.3f}"]
    args += ["-i", str(path), "-map", f"0:a:{stream}", "-vn", "-sn", "-dn"]
    if duration_ms is not None:
        args += ["-t", f"{duration_ms / 1000:.3f}"]
    args += ["-f", "f32le", "-acodec", "pcm_f32le", "-ar", str(sr), "-ac", str(ch)]
    r = _Reader(args, f"{path}: decoding audio track {stream}")
    frame = 4 * ch
    try:
        while True:
            data = r.read_exact(block * frame)
            whole = len(data) // frame * frame
            if whole:
                yield np.frombuffer(data[:whole], dtype="<f4").reshape(-1, ch)
            if len(data) < block * frame:
                break
        r.finish()
    finally:
        r.kill()


def read_audio(path: str | os.PathLike, stream: int = 0, *, sample_rate: int | None = None,
               channels: int | None = None, start_ms: int = 0, duration_ms: int | None = None,
               info: MediaInfo | None = None) -> Audio:
    """The whole of audio track ``stream`` as float32 (n, channels) samples (see audio_blocks)."""
    info = info or probe(path)
    a = info.audio_stream(stream)
    sr = sample_rate or a.sample_rate
    blocks = list(audio_blocks(path, 1 << 18, stream, sample_rate=sr, channels=channels,
                               start_ms=start_ms, duration_ms=duration_ms, info=info))
    ch = channels or a.channels
    samples = np.concatenate(blocks) if blocks else np.zeros((0, ch), np.float32)
    return Audio(samples, int(sr))


#: picture layouts video_frames can give, and the shape of one frame for (h, w)
PIX_FMTS = {
    "gray": lambda h, w: (h, w),
    "rgb24": lambda h, w: (h, w, 3),
    "rgba": lambda h, w: (h, w, 4),
    "yuv420p": lambda h, w: (h * 3 // 2, w),     # Y rows, then U and V quarter planes, as ffmpeg lays them
}


def video_frames(path: str | os.PathLike, stream: int = 0, pix_fmt: str = "rgb24", *,
                 size: tuple[int, int] | None = None, start_ms: int = 0, duration_ms: int | None = None,
                 info: MediaInfo | None = None, constant_rate: bool = False) -> Iterator[np.ndarray]:
    """Decode video track ``stream`` frame by frame as uint8 arrays (see PIX_FMTS for shapes).

    ``size=(w, h)`` scales the pictures. Frames come at the stream's own timing (variable frame
    rate stays variable: ffmpeg's ``-fps_mode passthrough``), or with ``constant_rate`` one every
    1/fps of the stream's average rate from its first frame (a gap in the picture filled with the
    frame before it, extra frames dropped): what a raw pipe re-encoded at that rate needs to stay
    in sync with the sound.
    """
    if pix_fmt not in PIX_FMTS:
        raise ValueError(f"pix_fmt must be one of {sorted(PIX_FMTS)}")
    info = info or probe(path)
    v = info.video_stream(stream)
    w, h = size or (v.width, v.height)
    if pix_fmt == "yuv420p" and (w % 2 or h % 2):
        raise MediaError(f"{path}: a {w}x{h} picture cannot be read as yuv420p (odd size)")
    args = []
    if start_ms:
        args += ["-ss", f"{start_ms / 1000:.3f}"]
    args += ["-i", str(path), "-map", f"0:{v.index}", "-an", "-sn", "-dn", "-fps_mode", "passthrough"]
    if duration_ms is not None:
        args += ["-t", f"{duration_ms / 1000:.3f}"]
    filters = []
    if constant_rate and v.frame_rate:
        filters.append(f"fps={v.frame_rate.numerator}/{v.frame_rate.denominator}")
    if size:
        filters.append(f"scale={w}:{h}")
    if filters:
        args += ["-vf", ",".join(filters)]
    args += ["-f", "rawvideo", "-pix_fmt", pix_fmt]
    shape = PIX_FMTS[pix_fmt](h, w)
    nbytes = int(np.prod(shape))
    r = _Reader(args, f"{path}: decoding video track {stream}")
    try:
        while True:
            data = r.read_exact(nbytes)
            if len(data) < nbytes:
                break
            yield np.frombuffer(data, dtype=np.uint8).reshape(shape)
        r.finish()
    finally:
        r.kill()
