"""What is inside a media file, and its decoded audio and pictures.

input:  a path to anything ffmpeg reads (MP4, MKV, MPEG-TS, MOV, WAV, ...);
output: ``probe(path) -> MediaInfo`` — the container, its streams (codec,
        bitrate, sample rate, channel layout, frame rate, size, pixel format,
        language, disposition), chapters and metadata; the channels that carry
        speech (the carrier's mix) and the track that carries the cues.

Both the encoder (which marks a programme) and the decoder (which extracts
the marks from what it receives) probe media this way, so it lives here once;
decoding is ``codec.mediaread``, writing back ``codec.mediawrite``.

Probing uses PyAV (there is no ffprobe beside the ffmpeg of imageio-ffmpeg).
``probe(path, scan=True)`` also reads every packet (no decoding; about a
second per hour of programme): it measures each stream's bitrate where the
headers do not give it, and finds files cut short — an MP4 whose index
promises more than its data holds.

Every failure a user can cause is a ``MediaError`` naming the file and what
to do about it.
"""

from __future__ import annotations

import logging
import os
import subprocess
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path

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
