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

The last part holds what both muxers (``encoder.mux`` writes the marked
programme, ``decoder.mux`` composites the cuer onto it) need to write media
back: which ffmpeg encoder re-creates a stream and with which options, the
muxer for an output name, atomic output (``OUT.part-XXXXXX`` renamed over OUT
only on success), and threads that feed arrays into ffmpeg's pipes.

Every failure a user can cause is a ``MediaError`` naming the file and what
to do about it.
"""

from __future__ import annotations

import logging
import os
import secrets
import subprocess
import threading
import time
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from .errors import MediaError
from .media import ffmpeg_exe

log = logging.getLogger(__name__)

#: stream kinds, in PyAV's (and ffmpeg's) words; ffmpeg's stream specifiers
#: use the first letter (``0:a:1`` is the second audio stream)
KINDS = ("video", "audio", "subtitle", "data", "attachment")
SPECIFIER = {"video": "v", "audio": "a", "subtitle": "s", "data": "d", "attachment": "t"}

#: subtitle codecs that carry text (the others are pictures: DVB, PGS, VobSub)
TEXT_SUBTITLE_CODECS = frozenset({"subrip", "srt", "ass", "ssa", "webvtt", "mov_text", "text",
                                  "microdvd", "subviewer", "subviewer1", "sami", "realtext",
                                  "stl", "jacosub", "mpl2", "pjs", "vplayer", "ttml", "eia_608"})

#: libavcodec's field orders (AVFieldOrder) in ffmpeg's words; 0 is unknown
FIELD_ORDERS = {1: "progressive", 2: "tt", 3: "bb", 4: "tb", 5: "bt"}

#: libavutil's colour enums (pixfmt.h) in words both ffmpeg's options and its setparams filter take
#: (but RGB: "rgb" for the option, "gbr" for the filter); "unspecified" (2) is left out
COLOR_NAMES = {
    "color_range": {1: "tv", 2: "pc"},
    "color_primaries": {1: "bt709", 4: "bt470m", 5: "bt470bg", 6: "smpte170m", 7: "smpte240m", 8: "film",
                        9: "bt2020", 10: "smpte428", 11: "smpte431", 12: "smpte432", 22: "ebu3213"},
    "color_trc": {1: "bt709", 4: "bt470m", 5: "bt470bg", 6: "smpte170m", 7: "smpte240m", 8: "linear",
                  11: "iec61966-2-4", 13: "iec61966-2-1", 14: "bt2020-10", 15: "bt2020-12", 16: "smpte2084",
                  18: "arib-std-b67"},
    "colorspace": {0: "rgb", 1: "bt709", 4: "fcc", 5: "bt470bg", 6: "smpte170m", 7: "smpte240m", 8: "ycgco",
                   9: "bt2020nc", 10: "bt2020c", 14: "ictcp"},
}


def _color_tags(cc) -> tuple[tuple[str, str], ...]:
    out = []
    for option, names in COLOR_NAMES.items():
        try:
            name = names.get(int(getattr(cc, option, 0) or 0))
        except (TypeError, ValueError):
            name = None
        if name:
            out.append((option, name))
    return tuple(out)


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
    time_base: Fraction | None = None    # the container's clock for this stream (1/90000 in MPEG-TS)
    language: str | None = None
    title: str | None = None
    disposition: tuple[str, ...] = ()
    metadata: dict[str, str] = field(default_factory=dict)
    # audio
    sample_rate: int | None = None
    channels: int | None = None
    layout: str | None = None        # "stereo", "5.1", "mono"
    sample_format: str | None = None
    channel_names: tuple[str, ...] = ()  # ffmpeg's names in order: ("FL", "FR", "FC", "LFE", "BL", "BR")
    # video
    width: int | None = None
    height: int | None = None
    pix_fmt: str | None = None
    frame_rate: Fraction | None = None   # average frame rate (25, 30000/1001)
    frames: int | None = None
    sar: Fraction | None = None          # sample (pixel) aspect ratio when not square (16/15, 64/45)
    field_order: str | None = None       # "progressive", or interlaced: "tt" "bb" "tb" "bt" (ffmpeg's words)
    color: tuple[tuple[str, str], ...] = ()  # the colour tags set, as ffmpeg options: (("colorspace", "bt709"), ...)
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
        d["sar"] = None if self.sar is None else f"{self.sar.numerator}/{self.sar.denominator}"
        d["color"] = dict(self.color)
        d["disposition"] = list(self.disposition)
        d["start_exact"] = None if self.start_exact is None else str(self.start_exact)
        d["time_base"] = None if self.time_base is None else str(self.time_base)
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
    #: with ``probe(..., truncated_ok=True)``: why the file is cut short (the error it would raise), else None
    truncated: str | None = None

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
            "bit_rate": self.bit_rate, "scanned": self.scanned, "truncated": self.truncated,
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
        if codec and kind != "data":
            # the codec's own name, not its decoder's: "mp3" (not "mp3float"), "av1" (not "libdav1d")
            codec = getattr(cc.codec, "canonical_name", None) or codec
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
                  time_base=None if tb is None else Fraction(tb),
                  language=md.get("language") or getattr(s, "language", None) or None,
                  title=md.get("title"), disposition=disp, metadata=md)
    if kind == "audio" and cc is not None:
        layout, names = None, ()
        try:
            layout = cc.layout.name
            names = tuple(ch.name for ch in cc.layout.channels)
        except Exception:
            pass
        return StreamInfo(**common, sample_rate=cc.sample_rate or None, channels=cc.channels or None,
                          layout=layout, sample_format=getattr(cc.format, "name", None) if cc.format else None,
                          channel_names=names)
    if kind == "video" and cc is not None:
        rate = s.average_rate or s.guessed_rate or s.base_rate
        sar = getattr(cc, "sample_aspect_ratio", None)
        sar = Fraction(sar) if sar and Fraction(sar) > 0 and Fraction(sar) != 1 else None
        return StreamInfo(**common, width=cc.width or None, height=cc.height or None,
                          pix_fmt=getattr(cc, "pix_fmt", None), frame_rate=Fraction(rate) if rate else None,
                          frames=s.frames or None, sar=sar,
                          field_order=FIELD_ORDERS.get(getattr(cc, "field_order", 0) or 0), color=_color_tags(cc))
    if kind == "subtitle":
        return StreamInfo(**common, text=(codec in TEXT_SUBTITLE_CODECS or codec in DECODED_TEXT_CODECS)
                          if codec else None)
    return StreamInfo(**common)


#: subtitle codecs that are pictures (OCR would be needed to read their words)
BITMAP_SUBTITLE_CODECS = frozenset({"dvb_subtitle", "hdmv_pgs_subtitle", "dvd_subtitle", "xsub"})
#: subtitle codecs ffmpeg decodes to text that are not text in the stream: teletext pages, CEA-608 pairs
DECODED_TEXT_CODECS = frozenset({"dvb_teletext", "eia_608"})


def _codecs_from_ffmpeg(path: Path, streams: list[StreamInfo]) -> list[StreamInfo]:
    """Codec names PyAV does not give (a DVB teletext stream has no codec context there), from
    ffmpeg's own description of the file ("Stream #0:2[0x101](fra): Subtitle: dvb_teletext")."""
    import re
    r = subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-i", str(path)], capture_output=True,
                       text=True, errors="replace")
    names = {int(m.group(1)): m.group(2) for m in
             re.finditer(r"Stream #0:(\d+)[^:]*: \w+: ([\w-]+)", r.stderr)}
    out = []
    for st in streams:
        if st.codec is None and st.kind == "subtitle" and st.index in names and names[st.index] != "none":
            codec = names[st.index]
            st = replace(st, codec=codec, text=codec in TEXT_SUBTITLE_CODECS or codec in DECODED_TEXT_CODECS)
        out.append(st)
    return out


def probe(path: str | os.PathLike, scan: bool = False, truncated_ok: bool = False) -> MediaInfo:
    """Describe a media file. ``scan=True`` also reads every packet (see the module's doc).

    A file cut short is a MediaError, or with ``truncated_ok`` (a reader that can use what is
    there) described with ``truncated`` saying so and the stream ends where the data stops.
    """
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
        if any(st.codec is None and st.kind == "subtitle" for st in streams):
            streams = _codecs_from_ffmpeg(p, streams)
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
            try:
                info = _scan(c, info)
            except _Truncated as t:
                if not truncated_ok:
                    raise MediaError(str(t)) from None
                info = replace(t.info, truncated=str(t))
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
        if s.kind not in ("audio", "video") or "attached_pic" in s.disposition:
            continue                    # a cover picture is one frame, whatever length its track declares
        declared = s.duration_ms if s.duration_ms else None
        if declared is None or s.start_ms is None:
            continue
        got = (s.end_ms or s.start_ms) - s.start_ms
        if got < declared - max(TRUNCATION_SLACK_MS, declared // 50):
            raise _Truncated(f"{info.path}: is truncated: its {s.kind} track {s.type_index} declares "
                             f"{_clock(declared)} but its data stops at {_clock(got)}; fetch or copy the "
                             f"file again, complete", info)
    if error is not None:
        at = max((s.end_ms or 0) for s in info.streams)
        raise _Truncated(f"{info.path}: is damaged or truncated: reading stopped at {_clock(at)} "
                         f"({error.strerror}); fetch or copy the file again, complete", info)
    return info


class _Truncated(Exception):
    """A scan that found the file cut short (with what it found)."""

    def __init__(self, message: str, info: MediaInfo):
        super().__init__(message)
        self.info = info


def _clock(ms: int) -> str:
    s, m = divmod(int(ms), 1000)
    h, s = divmod(s, 3600)
    mi, s = divmod(s, 60)
    return f"{h:d}:{mi:02d}:{s:02d}.{m:03d}"


# --- the channels that carry speech ------------------------------------------------------------

#: the mix the audio carrier of a multichannel track lives in: the mean of the stereo downmix a
#: viewer's box makes (ITU-R BS.775 / ffmpeg's default matrix: Lo = L + 0.707 C + 0.707 Ls, Ro alike;
#: LFE left out), so that a decoder reading the 5.1 file and one reading its downmix see the same
#: host and the same mark. Both sides use it: the decoder mixes the channels with it, the encoder
#: designs the mark against it.
DOWNMIX = {"FL": 0.5, "FR": 0.5, "FC": 0.7071, "BL": 0.3536, "BR": 0.3536, "SL": 0.3536, "SR": 0.3536,
           "BC": 0.5, "FLC": 0.5, "FRC": 0.5}
#: the channels the mark is added to: those that carry speech, the centre and the front pair (not the
#: surrounds: effects and music, where the mark would be heard), scaled so that the mix holds it whole
MARKED = ("FC", "FL", "FR")


@dataclass(frozen=True)
class CarrierMix:
    """How a track of more than two channels carries the mark: ``weights`` make the mix (sum 1),
    ``gains`` say how much of the mark each channel gets (0 outside MARKED)."""
    weights: np.ndarray
    gains: np.ndarray


def carrier_mix(s: StreamInfo) -> CarrierMix | None:
    """The carrier's mix of a track of more than two channels, or None for mono and stereo (their own
    mean is the mix, as it always was)."""
    n = s.channels or 0
    if n <= 2:
        return None
    names = s.channel_names if len(s.channel_names) == n else ()
    w = np.array([DOWNMIX.get(c, 0.0) for c in names], np.float64) if names else np.zeros(n)
    marked = np.array([c in MARKED for c in names]) if names else np.zeros(n, bool)
    if not (w * marked).any():           # unknown order: the first two channels, the front pair in every layout
        w, marked = np.zeros(n), np.zeros(n, bool)
        w[:2], marked[:2] = 0.5, True
    w = w / w.sum()
    gains = np.where(marked, 1.0 / w[marked].sum(), 0.0)
    return CarrierMix(w, gains)


# --- which audio track carries the cues ------------------------------------------------------

#: ISO 639-1, 639-2/T and 639-2/B codes of the languages a European broadcaster tags its tracks with
LANGUAGE_CODES = (("fr", "fra", "fre"), ("en", "eng"), ("de", "deu", "ger"), ("es", "spa"), ("it", "ita"),
                  ("nl", "nld", "dut"), ("pt", "por"), ("ca", "cat"), ("eu", "eus", "baq"), ("br", "bre"),
                  ("oc", "oci"), ("co", "cos"), ("ar", "ara"), ("qaa",), ("mul",), ("und",))
#: titles of the centre channel's own track in a master with one mono track per channel
CENTRE_TITLES = ("c", "fc", "centre", "center", "front center", "front centre", "centre channel", "center channel")
#: the usual order of a master's mono tracks when they carry no label (EBU R 123, SMPTE 320M): L R C LFE Ls Rs
UNLABELLED_CENTRE = 2


def same_language(a: str | None, b: str | None) -> bool:
    """Whether two language tags name the same language ("fr", "fra", "fre", "fr-CA")."""
    if not a or not b:
        return False
    a, b = a.lower().split("-")[0].split("_")[0], b.lower().split("-")[0].split("_")[0]
    return a == b or any(a in codes and b in codes for codes in LANGUAGE_CODES)


#: titles of a master's mono tracks, by the channel they carry
ROLE_TITLES = {"FL": ("l", "fl", "left", "front left"), "FR": ("r", "fr", "right", "front right"),
               "FC": CENTRE_TITLES}
#: the usual order of unlabelled mono tracks (EBU R 123, SMPTE 320M)
UNLABELLED_ORDER = ("FL", "FR", "FC", "LFE", "BL", "BR", "FL", "FR")


def mono_roles(audio: list[StreamInfo]) -> dict[str, int]:
    """In a master with one mono track per channel (three or more), the audio track of the front left,
    front right and centre channels (those found), by title, by label, or by the usual order."""
    monos = [k for k, s in enumerate(audio) if s.channels == 1]
    if len(monos) < 3:
        return {}
    out: dict[str, int] = {}
    for role, titles in ROLE_TITLES.items():
        hit = [k for k in monos if (audio[k].title or "").strip().lower() in titles]
        if len(hit) == 1:
            out[role] = hit[0]
    if len(out) == 3:
        return out
    labels = [audio[k].channel_names for k in monos]
    if len(set(labels)) == len(labels):
        lab = {lab_[0]: k for k, lab_ in zip(monos, labels) if len(lab_) == 1}
        if all(r in lab for r in ROLE_TITLES):
            return {r: lab[r] for r in ROLE_TITLES}
    if len(monos) >= 6 and len(monos) == len(audio):
        return {r: monos[UNLABELLED_ORDER.index(r)] for r in ROLE_TITLES}
    return out


def carrier_tracks(info: MediaInfo, n: int) -> tuple[list[int], tuple[str, ...]]:
    """The audio tracks the audio carrier of track n lives in, and their channels: track n alone, or,
    when n is the centre of a master with one mono track per channel, the front left, front right and
    centre tracks, read side by side as one track of those three channels (both sides use it)."""
    a = info.audio_stream(n)
    roles = mono_roles(info.audio) if a.channels == 1 else {}
    if len(roles) == 3 and roles.get("FC") == n:
        return [roles["FL"], roles["FR"], roles["FC"]], ("FL", "FR", "FC")
    return [n], a.channel_names


def carrier_mix_of(info: MediaInfo, tracks: list[int], names: tuple[str, ...]) -> CarrierMix | None:
    """``carrier_mix`` of the track (or the mono tracks side by side) ``carrier_tracks`` gave."""
    a = info.audio_stream(tracks[0])
    return carrier_mix(replace(a, channels=len(names), channel_names=names) if len(tracks) > 1 else a)


def track_blocks(path, tracks: list[int], info: MediaInfo, block: int = 1 << 18) -> Iterator[np.ndarray]:
    """Blocks of one audio track, or of several mono tracks side by side (one column each)."""
    its = [audio_blocks(path, block, t, info=info) for t in tracks]
    if len(its) == 1:
        yield from its[0]
        return
    for parts in zip(*its):
        k = min(len(p) for p in parts)
        yield np.hstack([p[:k] for p in parts])


def _centre_track(audio: list[StreamInfo]) -> tuple[int, str] | None:
    """In a master with one mono track per channel: the centre's track, and how it was known."""
    monos = [k for k, s in enumerate(audio) if s.channels == 1]
    if len(monos) < 3:
        return None
    titled = [k for k in monos if (audio[k].title or "").strip().lower() in CENTRE_TITLES]
    if len(titled) == 1:
        return titled[0], f"titled {audio[titled[0]].title!r}: the centre of a master with one mono track per channel"
    labels = [audio[k].channel_names for k in monos]
    fc = [k for k, lab in zip(monos, labels) if lab == ("FC",)]
    if len(fc) == 1 and len(set(labels)) == len(labels):
        return fc[0], "labelled FC: the centre of a master with one mono track per channel"
    if len(monos) >= 6 and len(monos) == len(audio):
        k = monos[UNLABELLED_CENTRE]
        return k, (f"the third of {len(monos)} unlabelled mono tracks: the centre in the usual order "
                   f"(L R C LFE Ls Rs, EBU R 123); give --audio-track if the master is laid out otherwise")
    return None


def cued_audio_track(info: MediaInfo, language: str | None = None) -> tuple[int, str]:
    """The audio track the cues are timed on and carried in (counted among audio tracks), and why:
    the track in the subtitles' language (else French: the cues are French), the centre's own track
    of a master with one mono track per channel, else the first."""
    audio = info.audio
    if len(audio) <= 1:
        return 0, "the only audio track"
    lang = language or "fr"
    said = f"the subtitles' language ({language})" if language else "French, the language cued"
    matches = [k for k, s in enumerate(audio) if same_language(s.language, lang)]
    centre = _centre_track([audio[k] for k in matches] if len(matches) >= 3 else audio)
    if centre is not None:
        k = matches[centre[0]] if len(matches) >= 3 else centre[0]
        return k, centre[1]
    if matches:
        return matches[0], f"tagged {audio[matches[0]].language!r}, {said}"
    return 0, f"no track is tagged in {said}: the first"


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


# --- writing back: shared by encoder.mux and decoder.mux ---------------------------------------

#: decoder name (as probe reports it) -> the ffmpeg encoder that writes it again
AUDIO_ENCODERS = {
    "aac": "aac", "mp2": "mp2", "mp3": "libmp3lame", "ac3": "ac3", "eac3": "eac3",
    "opus": "libopus", "vorbis": "libvorbis", "flac": "flac", "alac": "alac",
    "pcm_u8": "pcm_u8", "pcm_s16le": "pcm_s16le", "pcm_s16be": "pcm_s16be", "pcm_s24le": "pcm_s24le",
    "pcm_s32le": "pcm_s32le", "pcm_f32le": "pcm_f32le", "pcm_s24be": "pcm_s24be",
    "pcm_bluray": "pcm_bluray", "pcm_dvd": "pcm_dvd", "s302m": "s302m",
}
VIDEO_ENCODERS = {
    "h264": "libx264", "hevc": "libx265", "mpeg2video": "mpeg2video", "mpeg4": "mpeg4",
    "vp9": "libvpx-vp9", "vp8": "libvpx", "av1": "libsvtav1", "mjpeg": "mjpeg", "prores": "prores_ks",
    "dnxhd": "dnxhd", "ffv1": "ffv1",
}
#: codecs without a bitrate to keep (lossless or fixed by the sample format)
NO_BITRATE = ("pcm_", "flac", "alac", "s302m", "ffv1")

#: output file extension -> ffmpeg muxer (the part file's own name has no usable extension)
FORMATS = {
    ".mp4": "mp4", ".m4v": "mp4", ".m4a": "mp4", ".mov": "mov", ".mkv": "matroska", ".mka": "matroska",
    ".webm": "webm", ".ts": "mpegts", ".m2ts": "mpegts", ".mts": "mpegts", ".trp": "mpegts",
    ".mxf": "mxf", ".wav": "wav", ".mp3": "mp3", ".aac": "adts", ".ac3": "ac3", ".mp2": "mp2",
    ".flac": "flac", ".ogg": "ogg", ".avi": "avi",
}


@dataclass(frozen=True)
class AudioSettings:
    """How to encode the marked audio; None keeps what the input has."""

    codec: str | None = None           # an ffmpeg encoder name ("aac", "mp2", "ac3")
    bit_rate: int | None = None        # bit/s
    sample_rate: int | None = None
    layout: str | None = None          # "stereo", "mono", "5.1"
    options: tuple[str, ...] = ()      # extra ffmpeg output options for this stream, e.g. ("-aac_coder", "fast")


@dataclass(frozen=True)
class VideoSettings:
    """How to encode the marked video; None keeps what the input has."""

    codec: str | None = None           # an ffmpeg encoder name ("libx264")
    bit_rate: int | None = None        # bit/s
    frame_rate: Fraction | None = None
    pix_fmt: str | None = None
    preset: str | None = "medium"      # for x264/x265
    options: tuple[str, ...] = ()


# --- atomic output ---------------------------------------------------------------------------

def part_path(out: Path) -> Path:
    """Where OUT is written before it is complete: ``OUT.part-XXXXXX`` beside it."""
    return out.with_name(f"{out.name}.part-{secrets.token_hex(3)}")


class atomic_output:
    """``with atomic_output(out) as part: <write part>`` — renamed to out only if the block succeeds."""

    def __init__(self, out: str | os.PathLike):
        self.out = Path(out)
        self.part = part_path(self.out)

    def __enter__(self) -> Path:
        if self.out.is_dir():
            raise MediaError(f"{self.out}: is a folder; give the file to write in it (e.g. "
                             f"{self.out / 'programme.mp4'})")
        if not self.out.parent.is_dir():
            raise MediaError(f"{self.out}: its folder {self.out.parent} does not exist; create it first")
        if not os.access(self.out.parent, os.W_OK):
            raise MediaError(f"{self.out}: cannot write in {self.out.parent} (permission denied)")
        return self.part

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            if not self.part.exists():
                raise MediaError(f"{self.out}: ffmpeg wrote nothing")
            try:
                os.replace(self.part, self.out)
            except OSError as e:                 # OUT became a folder meanwhile, or another disk
                self.part.unlink(missing_ok=True)
                raise MediaError(f"{self.out}: cannot be written ({e.strerror})") from None
        else:
            try:
                self.part.unlink()
            except FileNotFoundError:
                pass
        return False


def output_format(out: Path, info: MediaInfo | None = None) -> str:
    """The ffmpeg muxer for OUT, from its extension (else the input's container)."""
    fmt = FORMATS.get(out.suffix.lower())
    if fmt:
        return fmt
    if info is not None:
        name = info.format.split(",")[0]
        return {"mov": "mp4", "matroska": "matroska"}.get(name, name)
    raise MediaError(f"{out}: cannot tell the container from the extension {out.suffix!r}; "
                     f"name it .mp4, .mkv, .ts or .mov")


def same_file(a: Path, b: Path) -> bool:
    try:
        return b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


# --- ffmpeg's list of encoders -----------------------------------------------------------------

_encoders: set[str] | None = None


def available_encoders() -> set[str]:
    global _encoders
    if _encoders is None:
        r = subprocess.run([ffmpeg_exe(), "-hide_banner", "-encoders"], capture_output=True, text=True)
        names = set()
        started = False
        for line in r.stdout.splitlines():
            if line.strip().startswith("------"):
                started = True
                continue
            parts = line.split()
            if started and len(parts) >= 2:
                names.add(parts[1])
        _encoders = names
    return _encoders


def encoder_for(s: StreamInfo, wanted: str | None, table: dict[str, str], src: Path) -> str:
    enc = wanted or table.get(s.codec or "")
    if enc is None:
        other = "-c:a aac" if s.kind == "audio" else "-c:v libx264"
        raise MediaError(f"{src}: its {s.kind} track {s.type_index} is {s.codec}, which cuecast does not know "
                         f"how to re-encode; convert that track first (e.g. ffmpeg -i IN -map 0 -c copy {other} OUT)")
    if enc not in available_encoders():
        other = "-c:a aac" if s.kind == "audio" else "-c:v libx264"
        raise MediaError(f"{src}: the {s.kind} track {s.type_index} needs the encoder {enc}, which this ffmpeg "
                         f"lacks; convert that track first (e.g. ffmpeg -i IN -map 0 -c copy {other} OUT)")
    return enc


# --- writing ---------------------------------------------------------------------------------

def as_blocks(source, dtype, validate: Callable[[np.ndarray], None]):
    if isinstance(source, Audio):
        source = source.samples
    if isinstance(source, np.ndarray):
        validate(source)
        step = 1 << 16
        for i in range(0, len(source), step):
            yield source[i:i + step]
        return
    for b in source:
        validate(b)
        yield b


class Feeder(threading.Thread):
    """Writes an iterable of arrays into a pipe; keeps the first exception for the caller."""

    def __init__(self, fd_or_file, blocks, dtype: str, count_rows: bool):
        super().__init__(daemon=True)
        self.f = fd_or_file
        self.blocks = blocks
        self.dtype = dtype
        self.count_rows = count_rows
        self.count = 0
        self.error: BaseException | None = None
        self.broken = False

    def run(self):
        try:
            for b in self.blocks:
                a = np.ascontiguousarray(b, dtype=self.dtype)
                try:
                    self.f.write(memoryview(a).cast("B"))
                except (BrokenPipeError, ValueError, OSError):
                    self.broken = True
                    return
                self.count += len(a) if self.count_rows else 1
        except BaseException as e:              # the caller's generator failed: abort the whole write
            self.error = e
        finally:
            try:
                self.f.close()
            except OSError:
                pass


def audio_args(s: StreamInfo, st: AudioSettings, o: int, src: Path) -> list[str]:
    enc = encoder_for(s, st.codec, AUDIO_ENCODERS, src)
    args = [f"-c:{o}", enc]
    br = st.bit_rate or (None if any(enc.startswith(p) for p in NO_BITRATE) else s.bit_rate)
    if br:
        args += [f"-b:{o}", str(int(br))]
    sr = st.sample_rate or s.sample_rate
    if sr:
        args += [f"-ar:{o}", str(sr)]
    layout = st.layout or s.layout
    if layout:
        args += [f"-ch_layout:{o}", layout]
    if enc == "aac" and s.codec == "aac" and s.profile and not st.codec:
        prof = {"LC": "aac_low", "Main": "aac_main", "LTP": "aac_ltp"}.get(s.profile)
        if prof:
            args += [f"-profile:{o}", prof]
    return args + list(st.options)


def _takes_time_base(enc: str, tb: Fraction) -> bool:
    """Whether encoder ``enc`` can run on the clock ``tb``: MPEG-1/2 only run on one of their frame
    rates (1/90000 of MPEG-TS fails to open), MPEG-4 part 2 on a denominator of at most 65535; those
    keep ffmpeg's own (1/fps: a start then lands on the nearest frame, within half a frame)."""
    if enc in ("mpeg1video", "mpeg2video"):
        return False
    if enc == "mpeg4":
        return tb.denominator <= 65535
    return True


def video_args(s: StreamInfo, st: VideoSettings, o: int, src: Path) -> list[str]:
    enc = encoder_for(s, st.codec, VIDEO_ENCODERS, src)
    args = [f"-c:{o}", enc]
    br = st.bit_rate or (None if any(enc.startswith(p) for p in NO_BITRATE) else s.bit_rate)
    if br:
        args += [f"-b:{o}", str(int(br)), f"-maxrate:{o}", str(int(br * 3 // 2)), f"-bufsize:{o}", str(int(br * 2))]
    if s.time_base and _takes_time_base(enc, s.time_base):
        # the encoder's clock: the container's, not 1/fps, or a start like 1.41 s would round to 1.40
        args += [f"-enc_time_base:{o}", f"{s.time_base.numerator}/{s.time_base.denominator}"]
    pix = st.pix_fmt or s.pix_fmt
    if pix:
        args += [f"-pix_fmt:{o}", pix]
    if s.sar and s.width and s.height:
        # the pixels' shape: a raw pipe has none, and 720x576 4:3 would come out 5:4
        dar = s.sar * s.width / s.height
        args += [f"-aspect:{o}", f"{dar.numerator}:{dar.denominator}"]
    for option, name in s.color:
        # the colour tags (BT.709, BT.2020, PQ, the range): a raw pipe has none, and a player would guess
        args += [f"-{option}:{o}", name]
    if interlaced(s) and enc in INTERLACED_ENCODERS:
        # interlaced stays interlaced, in its field order (1080i25 and 576i of broadcast)
        args += [f"-flags:{o}", "+ildct+ilme", f"-field_order:{o}", s.field_order]
    if enc in ("libx264", "libx265") and st.preset:
        args += [f"-preset:{o}", st.preset]
    if enc == "libx264" and s.codec == "h264" and s.profile and not st.codec:
        prof = {"High": "high", "Main": "main", "Baseline": "baseline", "Constrained Baseline": "baseline",
                "High 10": "high10", "High 4:2:2": "high422", "High 4:4:4 Predictive": "high444"}.get(s.profile)
        if prof:
            args += [f"-profile:{o}", prof]
    return args + list(st.options)


#: muxer -> the text subtitle codecs it holds, and the encoder a copied text track is converted with
#: when it holds another (an SRT track of an MKV cannot go into an MP4 as it is)
TEXT_SUBTITLES_IN = {"mp4": ({"mov_text"}, "mov_text"), "mov": ({"mov_text"}, "mov_text"),
                     "webm": ({"webvtt"}, "webvtt"),
                     "matroska": ({"subrip", "srt", "ass", "ssa", "webvtt", "text"}, "srt")}


def copy_args(s: StreamInfo, o: int, fmt: str) -> tuple[list[str], str]:
    """ffmpeg's options for passing stream s through as output stream o of muxer fmt, and what is
    done: copied packet for packet, or — a text subtitle the container cannot hold as it is —
    converted to the container's own text format (the words and times are kept)."""
    holds = TEXT_SUBTITLES_IN.get(fmt)
    if s.kind == "subtitle" and s.text and holds and s.codec not in holds[0]:
        return [f"-c:{o}", holds[1]], f"converted to {holds[1]} (a {fmt} file holds no {s.codec} subtitles)"
    return [f"-c:{o}", "copy"], "copied"


#: encoders that code interlaced pictures as such
INTERLACED_ENCODERS = ("libx264", "libx265", "mpeg2video")


def interlaced(s: StreamInfo) -> bool:
    return s.field_order in ("tt", "tb", "bb", "bt")


def frame_params(s: StreamInfo) -> str | None:
    """The filter that gives piped frames stream s's field order and colour tags (a raw pipe says
    nothing of them, and the encoder takes them from the frames), or None when there are none."""
    sets = []
    if interlaced(s):
        sets.append(f"field_mode={'tff' if s.field_order in ('tt', 'tb') else 'bff'}")
    sets += [f"{'range' if option == 'color_range' else option}={'gbr' if name == 'rgb' else name}"
             for option, name in s.color]
    return "setparams=" + ":".join(sets) if sets else None


def disposition_flags(s: StreamInfo) -> str:
    keep = [d for d in s.disposition if d in ("default", "dub", "original", "comment", "lyrics", "karaoke",
                                              "forced", "hearing_impaired", "visual_impaired", "captions",
                                              "descriptions", "dependent", "metadata")]
    return "+".join(keep) if keep else "0"


def is_mp4_chapter_track(info: MediaInfo, s: StreamInfo) -> bool:
    # MP4/MOV keep chapters as a hidden text track; ffmpeg writes it anew from the chapters
    return info.is_mp4 and s.kind == "data" and s.codec is None and bool(info.chapters)


def place_filter(s: StreamInfo, o: int, filt: str) -> list[str]:
    """Start piped stream o where the original stream s started (exactly: a rational in seconds).

    (ffmpeg ignores -itsoffset on a raw pipe under -copyts; a setpts filter does the same job,
    on the original's clock — a raw video pipe's own clock, 1/fps, would round the start.)
    """
    t = s.start_exact
    if not t:
        return []
    tb = f"{filt.replace('setpts', 'settb')}={s.time_base.numerator}/{s.time_base.denominator}," if s.time_base else ""
    return [f"-filter:{o}", f"{tb}{filt}=PTS+({t.numerator}/{t.denominator})/TB"]


def wait_feeders(proc, feeders, progress, timeout, out):
    deadline = None if timeout is None else time.monotonic() + timeout
    last = {id(f): 0 for f in feeders}
    while True:
        for f in feeders:
            f.join(timeout=0.1)
            if f.error is not None:
                raise f.error
            if progress is not None and f.count != last[id(f)]:
                progress("audio" if f.count_rows else "video", f.count - last[id(f)])
                last[id(f)] = f.count
        if all(not f.is_alive() for f in feeders):
            break
        if proc.poll() is not None and proc.returncode != 0:
            return
        if deadline is not None and time.monotonic() > deadline:
            raise MediaError(f"{out}: writing did not finish in {timeout:.0f} s")
    try:
        proc.wait(timeout=None if deadline is None else max(1.0, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        raise MediaError(f"{out}: ffmpeg did not finish in {timeout:.0f} s") from None


#: ffmpeg's lines that follow any failure and say nothing of its cause
_FFMPEG_ECHOES = ("Task finished with error code", "Terminating thread with return code",
                  "Nothing was written into output file", "Error sending frames to consumers",
                  "Could not open encoder before EOF", "Error while filtering", "Conversion failed")


def ffmpeg_failure(stderr: str, out: Path, returncode: int) -> str:
    """ffmpeg's own words on why writing OUT failed (its first lines that name a cause, not the
    echoes that follow every failure), and what to do when the container is the cause."""
    lines = [ln.strip() for ln in stderr.strip().splitlines() if ln.strip()]
    causes = [ln for ln in lines if not any(e in ln for e in _FFMPEG_ECHOES)]
    said = " / ".join((causes or lines)[:3]) or f"exit status {returncode}"
    if "not currently supported in container" in stderr or "muxer does not support" in stderr:
        said += (f"; the {out.suffix or 'output'} container cannot hold every stream of the programme — "
                 f"write to the input's own container (the same extension)")
    elif "Error applying bitstream filters" in stderr:
        said += (f"; some packets of the programme are damaged and cannot be copied into a {out.suffix or 'new'} "
                 f"file as they are — write to the input's own container (the same extension)")
    return said


def has_faststart(path: Path) -> bool:
    """An MP4/MOV whose index (moov) comes before its data (mdat)."""
    try:
        with open(path, "rb") as f:
            pos = 0
            size_total = os.fstat(f.fileno()).st_size
            while pos + 8 <= size_total:
                f.seek(pos)
                h = f.read(16)
                size = int.from_bytes(h[:4], "big")
                kind = h[4:8]
                if size == 1:
                    size = int.from_bytes(h[8:16], "big")
                if kind == b"moov":
                    return True
                if kind == b"mdat":
                    return False
                if size < 8:
                    return False
                pos += size
    except OSError:
        return False
    return False
