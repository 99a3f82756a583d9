"""Whole files: decode frames through ffmpeg, mark or read them, re-encode.

- :func:`probe` reads what the re-encoder must copy (codec, bit rate, GOP,
  pixel format, frame rate, colour tags) with PyAV (there is no ffprobe);
- :func:`embed_file` pipes raw yuv420p frames out of one ffmpeg, marks the
  luma of each, pipes them into another ffmpeg that re-encodes the video once
  with the input's settings and copies every audio and subtitle stream;
- :func:`scan_file` reads only the top band of each frame (ffmpeg crops it)
  and yields ``(frame index, DetectedPacket | None)``; :func:`detect_file`
  keeps the packets.

Frame timing is the input's: the raw pipe runs at the input's constant frame
rate (``-fps_mode passthrough`` never duplicates or drops a frame).
"""

from __future__ import annotations

import os
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Callable, Iterable, Iterator, Sequence

import numpy as np

from .. import rng
from ..errors import MediaError, WatermarkError
from ..media import ffmpeg_exe
from . import params as P
from .modem import DetectedPacket, VideoModem

#: encoders for the codecs the re-encoder knows how to mirror
ENCODERS = {"h264": "libx264", "hevc": "libx265", "mpeg2video": "mpeg2video", "mpeg4": "mpeg4"}


@dataclass(frozen=True)
class VideoInfo:
    path: str
    width: int
    height: int
    fps_num: int
    fps_den: int
    codec: str
    pix_fmt: str
    bit_rate: int | None        # bit/s, measured from the packets when the container does not say
    gop: int | None             # longest distance between key frames seen (frames)
    profile: str | None
    n_frames: int | None
    start_ms: int               # the video stream's start time
    color: dict = field(default_factory=dict)   # -color_primaries etc. when the input tags them

    @property
    def fps(self) -> Fraction:
        return Fraction(self.fps_num, self.fps_den)


def probe(path: str | os.PathLike, max_packets: int = 600) -> VideoInfo:
    """What the video stream of ``path`` is (PyAV, demuxing at most ``max_packets`` packets)."""
    import av
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise MediaError(f"{path}: no such file; give the path of a video file")
    try:
        c = av.open(path)
    except Exception as e:  # PyAV raises its own FFmpegError family
        raise MediaError(f"{path}: cannot open it as media ({e}); give an MP4, MKV, TS or MOV file") from None
    with c:
        if not c.streams.video:
            raise MediaError(f"{path}: has no video stream; the video carrier needs a picture")
        vs = c.streams.video[0]
        cc = vs.codec_context
        rate = vs.average_rate or vs.guessed_rate or vs.base_rate
        if not rate:
            raise MediaError(f"{path}: the video stream has no frame rate; remux it with a constant rate")
        rate = Fraction(rate).limit_denominator(1001)
        keys, sizes, last_pts = [], 0, None
        first_pts = None
        n = 0
        for pkt in c.demux(vs):
            if pkt.size == 0:
                continue
            if pkt.is_keyframe:
                keys.append(n)
            sizes += pkt.size
            if pkt.pts is not None:
                first_pts = pkt.pts if first_pts is None else min(first_pts, pkt.pts)
                last_pts = pkt.pts if last_pts is None else max(last_pts, pkt.pts)
            n += 1
            if n >= max_packets:
                break
        bit_rate = vs.bit_rate or cc.bit_rate or None
        if not bit_rate and n > 1 and first_pts is not None and vs.time_base:
            dur = float((last_pts - first_pts) * vs.time_base) + float(1 / rate)
            bit_rate = int(sizes * 8 / dur) if dur > 0 else None
        # the configured key-frame interval is the longest one seen (scene cuts add shorter ones)
        gop = int(np.diff(keys).max()) if len(keys) >= 2 else None
        color = {}
        for opt, val in (("color_primaries", getattr(cc, "color_primaries", None)),
                         ("color_trc", getattr(cc, "color_trc", None)),
                         ("colorspace", getattr(cc, "colorspace", None))):
            name = getattr(val, "name", None)
            if name and name.lower() not in ("unspecified", "reserved"):
                color[opt] = name.lower()
        start = vs.start_time * vs.time_base if vs.start_time is not None and vs.time_base else 0
        fmt = vs.format.name if vs.format is not None else (cc.pix_fmt or "")
        return VideoInfo(path, int(vs.width), int(vs.height), rate.numerator, rate.denominator,
                         cc.name, fmt or "", int(bit_rate) if bit_rate else None, gop,
                         (vs.profile or None), vs.frames or None, int(round(float(start) * 1000)), color)


# -- raw frame pipes ---------------------------------------------------------------

class _FFmpeg:
    """One ffmpeg process with its stderr in a temporary file (never a full pipe)."""

    def __init__(self, args: Sequence[str], what: str, stdin=None, stdout=None):
        self.what = what
        self._err = tempfile.TemporaryFile()
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y", *args]
        if stdin is not None:
            cmd.remove("-nostdin")
        self.proc = subprocess.Popen(cmd, stdin=stdin, stdout=stdout, stderr=self._err)

    def finish(self, kill: bool = False) -> None:
        if kill and self.proc.poll() is None:
            self.proc.kill()
        rc = self.proc.wait()
        self._err.seek(0)
        tail = self._err.read().decode("utf-8", "replace").strip().splitlines()[-3:]
        self._err.close()
        if rc != 0 and not kill:
            raise MediaError(f"{self.what}: ffmpeg failed: {' / '.join(tail) or 'exit status %d' % rc}")


def _read_exact(f, n: int) -> bytes | None:
    buf = f.read(n)
    if not buf:
        return None
    while len(buf) < n:
        more = f.read(n - len(buf))
        if not more:
            return None
        buf += more
    return buf


def read_frames(path: str | os.PathLike, info: VideoInfo | None = None, top_lines: int | None = None
                ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Yield ``(y, u, v)`` uint8 planes of every frame (only the top ``top_lines``
    lines, rounded up to even, when given)."""
    info = info or probe(path)
    w, h = info.width, info.height
    vf = []
    if top_lines is not None:
        h = min(h, top_lines + (top_lines & 1))
        vf = ["-vf", f"crop={w}:{h}:0:0"]
    dec = _FFmpeg(["-i", os.fspath(path), "-map", "0:v:0", *vf, "-fps_mode", "passthrough",
                   "-f", "rawvideo", "-pix_fmt", "yuv420p", "-"], f"{path}: decoding", stdout=subprocess.PIPE)
    ny, nc = w * h, (w // 2) * (h // 2)
    ok = False
    try:
        while True:
            buf = _read_exact(dec.proc.stdout, ny + 2 * nc)
            if buf is None:
                break
            a = np.frombuffer(buf, np.uint8)
            yield (a[:ny].reshape(h, w), a[ny:ny + nc].reshape(h // 2, w // 2),
                   a[ny + nc:].reshape(h // 2, w // 2))
        ok = True
    finally:
        dec.proc.stdout.close()
        dec.finish(kill=not ok)


# -- payload sources ---------------------------------------------------------------

PayloadSource = bytes | Callable[[int], "bytes | None"] | Iterable[bytes]


def _payload_fn(source: PayloadSource, loop: bool) -> Callable[[int], bytes | None]:
    """Packet index -> payload bytes (None: leave that frame unmarked)."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
        cap = P.PAYLOAD_BYTES
        chunks = [data[i:i + cap] for i in range(0, len(data), cap)] or [b""]
        if loop:
            return lambda k: chunks[k % len(chunks)]
        return lambda k: chunks[k] if k < len(chunks) else None
    if callable(source):
        return source
    it = iter(source)
    cache: dict[int, bytes | None] = {}
    state = {"next": 0}

    def fn(k: int) -> bytes | None:
        while state["next"] <= k:
            cache[state["next"]] = next(it, None)
            cache.pop(state["next"] - 8, None)
            state["next"] += 1
        return cache.get(k)
    return fn


def default_repeat(fps_num: int, fps_den: int) -> int:
    """Frames per packet: 2 above 30 fps (50/60 fps carry the 25/30 fps rate, and
    survive conversion to 25/30 fps), else 1."""
    return 2 if fps_num > P.REPEAT_ABOVE_FPS * fps_den else 1


@dataclass(frozen=True)
class EmbedReport:
    frames: int
    packets: int
    payload_bytes: int
    repeat: int
    bitrate_bps: int           # payload capacity of the output, bit/s
    modem_seconds: float       # time spent marking frames (no ffmpeg)
    wall_seconds: float        # everything, ffmpeg's decoding and encoding included
    duration_ms: int
    encoder_args: list[str]

    def to_json(self) -> dict:
        d = dict(self.__dict__)
        d["modem_speed_x_realtime"] = round(self.duration_ms / 1000 / self.modem_seconds, 1) if self.modem_seconds else None
        d["wall_speed_x_realtime"] = round(self.duration_ms / 1000 / self.wall_seconds, 2) if self.wall_seconds else None
        return d


def encoder_args_for(info: VideoInfo, preset: str = "medium") -> list[str]:
    """ffmpeg output options that re-encode like the input (codec, bit rate, GOP, profile, colour);
    the bit rate is held to :func:`params.min_bit_rate` at least."""
    enc = ENCODERS.get(info.codec, "libx264")
    args = ["-c:v:0", enc]
    if enc in ("libx264", "libx265"):
        args += ["-preset", preset]
    if info.bit_rate:
        # never below the carrier's floor: a flat input's few kbit/s would starve the mark
        br = max(int(info.bit_rate), P.min_bit_rate(info.width, info.height, info.fps_num, info.fps_den))
        args += ["-b:v:0", str(br), "-maxrate:v:0", str(br * 3 // 2), "-bufsize:v:0", str(br * 2)]
    else:
        args += ["-crf", "18"] if enc in ("libx264", "libx265") else ["-q:v", "2"]
    if info.gop:
        args += ["-g", str(info.gop)]
    if enc == "libx264" and info.profile and info.profile.lower() in ("baseline", "main", "high"):
        args += ["-profile:v:0", info.profile.lower()]
    for k, v in info.color.items():
        args += [f"-{k}", v]
    return args + ["-pix_fmt", "yuv420p", "-color_range", "tv"]


def embed_file(src: str | os.PathLike, dst: str | os.PathLike, payload_source: PayloadSource, *,
               key: bytes = rng.DEFAULT_KEY, loop: bool = True, repeat: int | None = None,
               encoder_args: Sequence[str] | None = None, preset: str = "medium",
               progress: Callable[[int], None] | None = None) -> EmbedReport:
    """Mark every frame of ``src`` and write ``dst`` (video re-encoded once, the rest copied).

    ``payload_source``: bytes (cut into 32-byte packets, repeated when ``loop``),
    a function packet index -> bytes or None, or an iterable of packets (at most
    32 bytes each; None or its end leaves frames unmarked). ``repeat`` frames carry
    each packet (default :func:`default_repeat`). ``encoder_args`` replace the
    mirrored video encoder options."""
    t0 = time.perf_counter()
    src, dst = os.fspath(src), os.fspath(dst)
    if os.path.abspath(src) == os.path.abspath(dst):
        raise WatermarkError(f"{dst}: the output would overwrite the input; give another output path")
    info = probe(src)
    # other pixel formats (4:2:2, 10-bit) are converted to 8-bit 4:2:0, on which the carrier is specified
    modem = VideoModem(info.width, info.height, info.fps_num, info.fps_den, key)
    rep = repeat or default_repeat(info.fps_num, info.fps_den)
    fn = _payload_fn(payload_source, loop)
    vargs = list(encoder_args) if encoder_args is not None else encoder_args_for(info, preset)
    # timestamps as in the input (-copyts); the raw pipe starts at 0, so the video is moved to
    # the input's video start on a 90 kHz time base (a raw pipe at 25 fps ticks in 40 ms; and
    # -itsoffset does not apply to a raw pipe under -copyts)
    start = ["-filter:v:0", f"settb=1/90000,setpts=PTS+{info.start_ms * 90}",
             "-enc_time_base:v:0", "1/90000"] if info.start_ms else []
    enc = _FFmpeg(["-copyts", "-f", "rawvideo", "-pix_fmt", "yuv420p", "-s", f"{info.width}x{info.height}",
                   "-r", f"{info.fps_num}/{info.fps_den}", "-i", "-", "-i", src,
                   "-map", "0:v:0", "-map", "1:a?", "-map", "1:s?", "-map_metadata", "1",
                   "-c", "copy", *start, *vargs, "-fps_mode", "passthrough", dst],
                  f"{dst}: encoding", stdin=subprocess.PIPE)
    frames = packets = nbytes = 0
    modem_s = 0.0
    last_k = -1
    ok = False
    try:
        for y, u, v in read_frames(src, info):
            k = frames // rep
            t = time.perf_counter()
            data = fn(k)
            if data is not None:
                y = modem.embed_frame(y, data, counter=k)   # a copy: the pipe's buffer is read-only
                if k != last_k:
                    packets += 1
                    nbytes += len(data)
                    last_k = k
            modem_s += time.perf_counter() - t
            enc.proc.stdin.write(y.tobytes())
            enc.proc.stdin.write(u.tobytes())
            enc.proc.stdin.write(v.tobytes())
            frames += 1
            if progress:
                progress(1)
        ok = True
    except BrokenPipeError:
        pass
    finally:
        try:
            enc.proc.stdin.close()
        except BrokenPipeError:
            pass
        enc.finish(kill=False)
    if not ok:
        raise MediaError(f"{dst}: the encoder stopped early")
    if frames == 0:
        raise MediaError(f"{src}: no video frame could be decoded")
    return EmbedReport(frames, packets, nbytes, rep, modem.bitrate_bps // rep, modem_s,
                       time.perf_counter() - t0, modem.frame_time_ms(frames), vargs)


def scan_file(path: str | os.PathLike, key: bytes = rng.DEFAULT_KEY, info: VideoInfo | None = None,
              stats: dict | None = None) -> Iterator[tuple[int, DetectedPacket | None]]:
    """Yield ``(frame index, packet or None)`` for every frame of ``path``.

    When ``stats`` is given it receives ``modem_seconds`` (detection time, no ffmpeg)."""
    info = info or probe(path)
    modem = VideoModem(info.width, info.height, info.fps_num, info.fps_den, key)
    spent = 0.0
    for i, (y, _u, _v) in enumerate(read_frames(path, info, top_lines=modem.band_lines + 2)):
        t = time.perf_counter()
        p = modem.detect_frame(y, frame=i)
        spent += time.perf_counter() - t
        if stats is not None:
            stats["modem_seconds"] = spent
            stats["frames"] = i + 1
        yield i, p


def detect_file(path: str | os.PathLike, key: bytes = rng.DEFAULT_KEY) -> list[DetectedPacket]:
    """Every packet found in ``path``, in frame order (repeated packets included)."""
    return [p for _i, p in scan_file(path, key) if p is not None]


def reassemble(packets: Iterable[DetectedPacket]) -> bytes:
    """The payloads in counter order, each counter once (repeats and duplicates dropped)."""
    seen: dict[int, bytes] = {}
    order: list[int] = []
    base, last = 0, None
    for p in packets:
        c = p.counter
        if last is not None and c < last and last - c > 0x8000:   # the 16-bit counter wrapped
            base += 0x10000
        last = c
        k = base + c
        if k not in seen:
            seen[k] = p.payload
            order.append(k)
    return b"".join(seen[k] for k in sorted(order))
