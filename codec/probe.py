"""What is inside a media file, and its decoded audio and pictures.

input:  a path to anything ffmpeg reads (MP4, MKV, MPEG-TS, MOV, WAV, ...);
output: ``probe(path) -> MediaInfo`` — the container, its streams (codec,
        bitrate, sample rate, channel layout, frame rate, size, pixel format,
        language, disposition), chapters and metadata; and three readers that
        decode through an ffmpeg pipe:

        read_audio(path)    -> Audio: float32 samples (n, channels) at the
                               stream's own rate and channels
        audio_blocks(path)  -> the same, as a stream of (block, channels) arrays
        video_frames(path)  -> uint8 pictures, one array per frame

Both the encoder (which marks a programme) and the decoder (which extracts
the marks from what it receives) read media this way, so it lives here once.

Probing uses PyAV (there is no ffprobe beside the ffmpeg of imageio-ffmpeg).
``probe(path, scan=True)`` also reads every packet (no decoding; about a
second per hour of programme): it measures each stream's bitrate where the
headers do not give it, and finds files cut short — an MP4 whose index
promises more than its data holds.

Every failure a user can cause is a ``MediaError`` naming the file and what
to do about it.
"""

from __future__ import annotations

import os
import subprocess
import threading
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Iterator

import numpy as np

from .errors import MediaError
from .media import ffmpeg_exe

#: stream kinds, in PyAV's (and ffmpeg's) words; ffmpeg's stream specifiers
#: use the first letter (``0:a:1`` is the second audio stream)
KINDS = ("video", "audio", "subtitle", "data", "attachment")
SPECIFIER = {"video": "v", "audio": "a", "subtitle": "s", "data": "d", "attachment": "t"}

#: subtitle codecs that carry text (the others are pictures: DVB, PGS, VobSub)
TEXT_SUBTITLE_CODECS = frozenset({"subrip", "srt", "ass", "ssa", "webvtt", "mov_text", "text",
                                  "microdvd", "subviewer", "subviewer1", "sami", "realtext",
                                  "stl", "jacosub", "mpl2", "pjs", "vplayer", "ttml", "eia_608"})

#: a stream whose packets end this much before the length its index declares
#: is cut short (beyond the priming and rounding every encoder leaves)
TRUNCATION_SLACK_MS = 1000


@dataclass(frozen=True)
class StreamInfo:
    """One stream of a container. Times are integer milliseconds."""

    index: int                       # absolute index in the container (``0:3``)
    kind: str                        # "video" | "audio" | "subtitle" | "data" | "attachment"
    type_index: int                  # index among streams of its kind (``0:a:1``)
    codec: str | None                # ffmpeg codec name ("aac", "h264", "subrip"), None if unknown
    profile: str | None = None
    bit_rate: int | None = None      # bit/s: the header's, else measured by a scan
    bit_rate_measured: bool = False  # True when bit_rate comes from summing packets
    start_ms: int | None = None
    duration_ms: int | None = None
    start_exact: Fraction | None = None  # start time in seconds, exactly as the container has it
    language: str | None = None
    title: str | None = None
    disposition: tuple[str, ...] = ()
    metadata: dict[str, str] = field(default_factory=dict)
    # audio
    sample_rate: int | None = None
    channels: int | None = None
    layout: str | None = None        # "stereo", "5.1", "mono"
    sample_format: str | None = None
    # video
    width: int | None = None
    height: int | None = None
    pix_fmt: str | None = None
    frame_rate: Fraction | None = None   # average frame rate (25, 30000/1001)
    frames: int | None = None
    # subtitle
    text: bool | None = None         # a text subtitle (True) or pictures (False)
    # filled by a scan
    packets: int | None = None
    end_ms: int | None = None        # end of the last packet read

    @property
    def specifier(self) -> str:
        """ffmpeg's stream specifier for this stream in input 0 (``0:a:1``)."""
        return f"0:{SPECIFIER.get(self.kind, self.kind[0])}:{self.type_index}"

    def to_json(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["frame_rate"] = None if self.frame_rate is None else f"{self.frame_rate.numerator}/{self.frame_rate.denominator}"
        d["disposition"] = list(self.disposition)
        d["start_exact"] = None if self.start_exact is None else str(self.start_exact)
        return {k: v for k, v in d.items() if v not in (None, {}, [])}


@dataclass(frozen=True)
class Chapter:
    start_ms: int
    end_ms: int
    title: str | None


@dataclass(frozen=True)
class MediaInfo:
    path: str
    format: str                      # demuxer name(s): "mov,mp4,m4a,3gp,3g2,mj2", "mpegts"
    format_long: str
    size_bytes: int
    duration_ms: int | None
    start_ms: int | None
    bit_rate: int | None
    streams: tuple[StreamInfo, ...]
    chapters: tuple[Chapter, ...] = ()
    metadata: dict[str, str] = field(default_factory=dict)
    scanned: bool = False

    def of_kind(self, kind: str) -> list[StreamInfo]:
        return [s for s in self.streams if s.kind == kind]

    @property
    def video(self) -> list[StreamInfo]:
        return self.of_kind("video")

    @property
    def audio(self) -> list[StreamInfo]:
        return self.of_kind("audio")

    @property
    def subtitles(self) -> list[StreamInfo]:
        return self.of_kind("subtitle")

    @property
    def is_mp4(self) -> bool:
        return "mp4" in self.format.split(",") or "mov" in self.format.split(",")

    def audio_stream(self, n: int = 0) -> StreamInfo:
        """The n-th audio stream, or a MediaError saying the programme has none."""
        a = self.audio
        if not a:
            raise MediaError(f"{self.path}: has no audio track; cuecast times and carries the cues in the "
                             f"programme's sound — give the programme with its audio")
        if not 0 <= n < len(a):
            raise MediaError(f"{self.path}: has {len(a)} audio track(s), there is no audio track {n} "
                             f"(count from 0)")
        return a[n]

    def video_stream(self, n: int = 0) -> StreamInfo:
        v = [s for s in self.video if "attached_pic" not in s.disposition]
        if not v:
            raise MediaError(f"{self.path}: has no video track; this step needs the programme's picture")
        if not 0 <= n < len(v):
            raise MediaError(f"{self.path}: has {len(v)} video track(s), there is no video track {n} "
                             f"(count from 0)")
        return v[n]

    def subtitle_stream(self, n: int = 0) -> StreamInfo:
        s = self.subtitles
        if not s:
            raise MediaError(f"{self.path}: has no subtitle track; give the subtitles as a file (SRT or WebVTT)")
        if not 0 <= n < len(s):
            raise MediaError(f"{self.path}: has {len(s)} subtitle track(s), there is no subtitle track {n} "
                             f"(count from 0)")
        return s[n]

    def to_json(self) -> dict:
        return {
            "path": self.path, "format": self.format, "format_long": self.format_long,
            "size_bytes": self.size_bytes, "duration_ms": self.duration_ms, "start_ms": self.start_ms,
            "bit_rate": self.bit_rate, "scanned": self.scanned,
            "streams": [s.to_json() for s in self.streams],
            "chapters": [{"start_ms": c.start_ms, "end_ms": c.end_ms, "title": c.title} for c in self.chapters],
            "metadata": dict(self.metadata),
        }


# --- probing ---------------------------------------------------------------------------------

def _ms(value, time_base) -> int | None:
    if value is None or time_base is None:
        return None
    return int(round(Fraction(value) * Fraction(time_base) * 1000))


def _looks_like_text(head: bytes) -> bool:
    if not head or b"\0" in head:
        return False
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as e:
        if e.start < len(head) - 4:          # not just a character cut at the end of the sample
            return False
    return True


def _check_readable(path: Path) -> None:
    if not path.exists():
        raise MediaError(f"{path}: no such file; check the path")
    if path.is_dir():
        raise MediaError(f"{path}: is a directory, not a media file")
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except PermissionError:
        raise MediaError(f"{path}: cannot be read (permission denied); check the file's permissions") from None
    except OSError as e:
        raise MediaError(f"{path}: cannot be read ({e.strerror})") from None
    if not head:
        raise MediaError(f"{path}: is empty (0 bytes); the copy or download probably failed — fetch it again")
    if _looks_like_text(head):
        first = head.split(b"\n", 1)[0][:60].decode("utf-8", "replace")
        raise MediaError(f"{path}: is a text file, not media (it begins {first!r}); "
                         f"give the programme itself (MP4, MKV, MPEG-TS, MOV)")


def _open(path: Path):
    import av
    _check_readable(path)
    try:
        return av.open(str(path), metadata_errors="replace")
    except av.error.InvalidDataError as e:
        hint = ""
        try:
            with open(path, "rb") as f:
                if f.read(12)[4:8] in (b"ftyp", b"mdat", b"moov", b"free", b"wide"):
                    hint = " It looks like an MP4/MOV cut short (its index, the moov atom, is missing)."
        except OSError:
            pass
        raise MediaError(f"{path}: is not a media file ffmpeg can read, or it is truncated ({e.strerror})."
                         f"{hint} Fetch or copy the file again, complete.") from None
    except av.error.FFmpegError as e:
        raise MediaError(f"{path}: cannot be opened as media ({e.strerror}); check that it is a complete "
                         f"programme in a format ffmpeg reads") from None


def _stream_info(s, type_index: int) -> StreamInfo:
    tb = s.time_base
    kind = s.type if s.type in KINDS else "data"
    cc = s.codec_context
    codec = None
    profile = None
    bit_rate = None
    try:
        codec = cc.name if cc is not None else None
    except Exception:
        codec = None
    if cc is not None:
        profile = getattr(cc, "profile", None) or None
        bit_rate = cc.bit_rate or None
    if bit_rate is None:
        bit_rate = getattr(s, "bit_rate", None) or None
    md = {str(k): str(v) for k, v in (s.metadata or {}).items()}
    disp = ()
    try:
        disp = tuple(d.name for d in type(s.disposition) if d.value and (s.disposition & d))
    except Exception:
        disp = ()
    common = dict(index=s.index, kind=kind, type_index=type_index, codec=codec, profile=profile,
                  bit_rate=bit_rate, start_ms=_ms(s.start_time, tb), duration_ms=_ms(s.duration, tb),
                  start_exact=None if s.start_time is None or tb is None else Fraction(s.start_time) * Fraction(tb),
                  language=md.get("language") or getattr(s, "language", None) or None,
                  title=md.get("title"), disposition=disp, metadata=md)
    if kind == "audio" and cc is not None:
        layout = None
        try:
            layout = cc.layout.name
        except Exception:
            pass
        return StreamInfo(**common, sample_rate=cc.sample_rate or None, channels=cc.channels or None,
                          layout=layout, sample_format=getattr(cc.format, "name", None) if cc.format else None)
    if kind == "video" and cc is not None:
        rate = s.average_rate or s.guessed_rate or s.base_rate
        return StreamInfo(**common, width=cc.width or None, height=cc.height or None,
                          pix_fmt=getattr(cc, "pix_fmt", None), frame_rate=Fraction(rate) if rate else None,
                          frames=s.frames or None)
    if kind == "subtitle":
        return StreamInfo(**common, text=codec in TEXT_SUBTITLE_CODECS if codec else None)
    return StreamInfo(**common)


def probe(path: str | os.PathLike, scan: bool = False) -> MediaInfo:
    """Describe a media file. ``scan=True`` also reads every packet (see the module's doc)."""
    import av
    p = Path(path)
    c = _open(p)
    try:
        counts: dict[str, int] = {}
        streams = []
        for s in c.streams:
            kind = s.type if s.type in KINDS else "data"
            streams.append(_stream_info(s, counts.get(kind, 0)))
            counts[kind] = counts.get(kind, 0) + 1
        chapters = []
        try:
            for ch in c.chapters():
                tb = ch.get("time_base")
                chapters.append(Chapter(_ms(ch["start"], tb), _ms(ch["end"], tb),
                                        (ch.get("metadata") or {}).get("title")))
        except Exception:
            chapters = []
        info = MediaInfo(
            path=str(p), format=c.format.name, format_long=c.format.long_name or c.format.name,
            size_bytes=p.stat().st_size,
            duration_ms=None if c.duration is None else int(round(c.duration / 1000)),
            start_ms=None if c.start_time is None else int(round(c.start_time / 1000)),
            bit_rate=c.bit_rate or None, streams=tuple(streams), chapters=tuple(chapters),
            metadata={str(k): str(v) for k, v in (c.metadata or {}).items()})
        if not streams:
            raise MediaError(f"{p}: holds no audio or video streams ffmpeg recognizes; "
                             f"give the programme in MP4, MKV, MPEG-TS or MOV")
        if scan:
            info = _scan(c, info)
        return info
    finally:
        c.close()


def _scan(c, info: MediaInfo) -> MediaInfo:
    """Read every packet: measured bitrates, packet counts, and a check for files cut short."""
    import av
    from dataclasses import replace
    n = {s.index: 0 for s in info.streams}
    nbytes = {s.index: 0 for s in info.streams}
    first: dict[int, int] = {}
    last_end: dict[int, int] = {}
    tbs = {s.index: s.time_base for s in c.streams}
    error = None
    try:
        for pkt in c.demux():
            i = pkt.stream_index
            if pkt.size == 0 and pkt.pts is None:
                continue
            n[i] += 1
            nbytes[i] += pkt.size
            t = pkt.pts if pkt.pts is not None else pkt.dts
            if t is not None:
                end = t + (pkt.duration or 0)
                first[i] = min(first.get(i, t), t)
                last_end[i] = max(last_end.get(i, end), end)
    except av.error.FFmpegError as e:
        error = e
    new = []
    for s in info.streams:
        tb = tbs[s.index]
        end_ms = _ms(last_end.get(s.index), tb)
        start_ms = _ms(first.get(s.index), tb)
        br, measured = s.bit_rate, False
        if not br and end_ms is not None and start_ms is not None and end_ms > start_ms and s.kind in ("audio", "video"):
            br, measured = int(round(nbytes[s.index] * 8000 / (end_ms - start_ms))), True
        new.append(replace(s, packets=n[s.index], end_ms=end_ms, bit_rate=br, bit_rate_measured=measured))
    info = replace(info, streams=tuple(new), scanned=True)
    # a file cut short: the demuxer stopped on an error, or the packets stop well before the
    # length the index declares (an MP4 with its index first and its data cut)
    for s in info.streams:
        if s.kind not in ("audio", "video"):
            continue
        declared = s.duration_ms if s.duration_ms else None
        if declared is None or s.start_ms is None:
            continue
        got = (s.end_ms or s.start_ms) - s.start_ms
        if got < declared - max(TRUNCATION_SLACK_MS, declared // 50):
            raise MediaError(f"{info.path}: is truncated: its {s.kind} track {s.type_index} declares "
                             f"{_clock(declared)} but its data stops at {_clock(got)}; fetch or copy the "
                             f"file again, complete")
    if error is not None:
        at = max((s.end_ms or 0) for s in info.streams)
        raise MediaError(f"{info.path}: is damaged or truncated: reading stopped at {_clock(at)} "
                         f"({error.strerror}); fetch or copy the file again, complete")
    return info


def _clock(ms: int) -> str:
    s, m = divmod(int(ms), 1000)
    h, s = divmod(s, 3600)
    mi, s = divmod(s, 60)
    return f"{h:d}:{mi:02d}:{s:02d}.{m:03d}"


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
                 info: MediaInfo | None = None) -> Iterator[np.ndarray]:
    """Decode video track ``stream`` frame by frame as uint8 arrays (see PIX_FMTS for shapes).

    ``size=(w, h)`` scales the pictures. Frames come at the stream's own timing (variable frame
    rate stays variable: ffmpeg's ``-fps_mode passthrough``).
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
    if size:
        args += ["-vf", f"scale={w}:{h}"]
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
