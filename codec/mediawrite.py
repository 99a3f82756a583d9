"""Writing media back: what both muxers share (``encoder.mux`` writes the marked programme,
``decoder.mux`` composites the cuer onto it).

Which ffmpeg encoder re-creates a stream and with which options, the muxer for an output name,
atomic output (``OUT.part-XXXXXX`` renamed over OUT only on success), the threads that feed
arrays into ffmpeg's pipes, and ffmpeg's failures said in a line.
"""

from __future__ import annotations

import logging
import os
import secrets
import subprocess
import threading
import time
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import MediaError
from .media import ffmpeg_exe
from .mediaread import Audio
from .probe import MediaInfo, StreamInfo

log = logging.getLogger(__name__)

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
