"""Muxing for the encoder: read a programme, write it back with its marked streams.

input:  a programme (anything ffmpeg reads), and the marked audio of one audio
        track (float32 (n, channels) samples, whole or as blocks, at the
        track's own rate and channels — what ``read_audio``/``audio_blocks``
        gave) and/or the marked pictures of the video track (uint8 frames,
        ``yuv420p`` by default, as ``video_frames`` gave them);
output: ``write_programme(src, out, ...) -> MuxReport``: a new programme in
        which only the marked streams are re-encoded — with the input's codec,
        bitrate, sample rate, channel layout and frame rate unless the caller's
        ``AudioSettings``/``VideoSettings`` say otherwise — and every other
        stream (other audio languages, subtitles, data, attachments) is copied
        packet for packet (``-map 0:i -c copy``), with the chapters, the global
        and per-stream metadata and the dispositions. Duration and audio/video
        sync are kept: a marked stream starts where the original started.

``extract_subtitles(src, out_srt)`` writes a subtitle track found inside a
programme as SRT, for the subtitle reader.

The input is never modified, and output is atomic: ffmpeg writes
``OUT.part-XXXXXX`` beside OUT, which is renamed over OUT (``os.replace``)
only once ffmpeg has finished cleanly; on any failure or interruption the part
file is deleted and nothing exists under the final name that was not there
before.

Samples and frames go to ffmpeg through pipes (audio on stdin, video on a
second pipe), each fed by its own thread, so a one-hour programme never has
to be held in memory.
"""

from __future__ import annotations

import os
import secrets
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from codec.errors import MediaError
from codec.media import ffmpeg_exe
from codec.probe import (PIX_FMTS, Audio, MediaInfo, StreamInfo, audio_blocks, probe, read_audio,
                         video_frames)

__all__ = ["Audio", "AudioSettings", "VideoSettings", "MuxReport", "write_programme", "read_audio",
           "audio_blocks", "video_frames", "extract_subtitles", "part_path", "atomic_output",
           "output_format", "AUDIO_ENCODERS", "VIDEO_ENCODERS"]

#: decoder name (as probe reports it) -> the ffmpeg encoder that writes it again
AUDIO_ENCODERS = {
    "aac": "aac", "mp2": "mp2", "mp3": "libmp3lame", "ac3": "ac3", "eac3": "eac3",
    "opus": "libopus", "vorbis": "libvorbis", "flac": "flac", "alac": "alac",
    "pcm_s16le": "pcm_s16le", "pcm_s16be": "pcm_s16be", "pcm_s24le": "pcm_s24le",
    "pcm_s32le": "pcm_s32le", "pcm_f32le": "pcm_f32le", "pcm_s24be": "pcm_s24be",
    "pcm_bluray": "pcm_bluray", "pcm_dvd": "pcm_dvd", "s302m": "s302m",
}
VIDEO_ENCODERS = {
    "h264": "libx264", "hevc": "libx265", "mpeg2video": "mpeg2video", "mpeg4": "mpeg4",
    "vp9": "libvpx-vp9", "vp8": "libvpx", "av1": "libsvtav1", "mjpeg": "mjpeg", "prores": "prores_ks",
    "dnxhd": "dnxhd", "ffv1": "ffv1",
}
#: codecs without a bitrate to keep (lossless or fixed by the sample format)
_NO_BITRATE = ("pcm_", "flac", "alac", "s302m", "ffv1")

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


@dataclass
class MuxReport:
    output: str
    format: str
    streams: list[dict] = field(default_factory=list)   # per output stream: source, action, codec
    audio_samples: int = 0
    video_frames: int = 0
    seconds: float = 0.0

    def to_json(self) -> dict:
        return dict(self.__dict__)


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
        if not self.out.parent.is_dir():
            raise MediaError(f"{self.out}: its folder {self.out.parent} does not exist; create it first")
        if not os.access(self.out.parent, os.W_OK):
            raise MediaError(f"{self.out}: cannot write in {self.out.parent} (permission denied)")
        return self.part

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            if not self.part.exists():
                raise MediaError(f"{self.out}: ffmpeg wrote nothing")
            os.replace(self.part, self.out)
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


def _same_file(a: Path, b: Path) -> bool:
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


def _encoder_for(s: StreamInfo, wanted: str | None, table: dict[str, str], src: Path) -> str:
    enc = wanted or table.get(s.codec or "")
    if enc is None:
        raise MediaError(f"{src}: its {s.kind} track {s.type_index} is {s.codec}, which cuecast does not know "
                         f"how to re-encode; choose an encoder (e.g. --audio-codec aac / --video-codec libx264)")
    if enc not in available_encoders():
        raise MediaError(f"{src}: the {s.kind} track {s.type_index} needs the encoder {enc}, which this ffmpeg "
                         f"lacks; choose another codec")
    return enc


# --- writing ---------------------------------------------------------------------------------

def _as_blocks(source, dtype, validate: Callable[[np.ndarray], None]):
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


class _Feeder(threading.Thread):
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


def _audio_args(s: StreamInfo, st: AudioSettings, o: int, src: Path) -> list[str]:
    enc = _encoder_for(s, st.codec, AUDIO_ENCODERS, src)
    args = [f"-c:{o}", enc]
    br = st.bit_rate or (None if any(enc.startswith(p) for p in _NO_BITRATE) else s.bit_rate)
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


def _video_args(s: StreamInfo, st: VideoSettings, o: int, src: Path) -> list[str]:
    enc = _encoder_for(s, st.codec, VIDEO_ENCODERS, src)
    args = [f"-c:{o}", enc]
    br = st.bit_rate or (None if any(enc.startswith(p) for p in _NO_BITRATE) else s.bit_rate)
    if br:
        args += [f"-b:{o}", str(int(br)), f"-maxrate:{o}", str(int(br * 3 // 2)), f"-bufsize:{o}", str(int(br * 2))]
    pix = st.pix_fmt or s.pix_fmt
    if pix:
        args += [f"-pix_fmt:{o}", pix]
    if enc in ("libx264", "libx265") and st.preset:
        args += [f"-preset:{o}", st.preset]
    if enc == "libx264" and s.codec == "h264" and s.profile and not st.codec:
        prof = {"High": "high", "Main": "main", "Baseline": "baseline", "Constrained Baseline": "baseline",
                "High 10": "high10", "High 4:2:2": "high422", "High 4:4:4 Predictive": "high444"}.get(s.profile)
        if prof:
            args += [f"-profile:{o}", prof]
    return args + list(st.options)


def _disposition(s: StreamInfo) -> str:
    keep = [d for d in s.disposition if d in ("default", "dub", "original", "comment", "lyrics", "karaoke",
                                              "forced", "hearing_impaired", "visual_impaired", "captions",
                                              "descriptions", "dependent", "metadata")]
    return "+".join(keep) if keep else "0"


def _is_mp4_chapter_track(info: MediaInfo, s: StreamInfo) -> bool:
    # MP4/MOV keep chapters as a hidden text track; ffmpeg writes it anew from the chapters
    return info.is_mp4 and s.kind == "data" and s.codec is None and bool(info.chapters)


def write_programme(src: str | os.PathLike, out: str | os.PathLike, *,
                    audio=None, audio_stream: int = 0, audio_settings: AudioSettings | None = None,
                    video=None, video_stream: int = 0, video_pix_fmt: str = "yuv420p",
                    video_settings: VideoSettings | None = None,
                    info: MediaInfo | None = None,
                    progress: Callable[[str, int], None] | None = None,
                    timeout: float | None = None) -> MuxReport:
    """Write OUT: SRC with audio track ``audio_stream`` and/or video track ``video_stream`` replaced.

    ``audio``: float32 (n, channels) samples, an ``Audio``, or an iterable of such blocks, at the
    track's own sample rate and channel count. ``video``: an iterable of uint8 frames in
    ``video_pix_fmt`` (see ``codec.probe.PIX_FMTS``) at the track's size and frame rate.
    ``progress(kind, n)`` is called with "audio" samples or "video" frames as they go.
    """
    t0 = time.monotonic()
    src, out = Path(src), Path(out)
    info = info or probe(src, scan=True)
    if _same_file(src, out) or src.resolve() == out.resolve():
        raise MediaError(f"{out}: is the input itself; cuecast never modifies its input — write to another file")
    if audio is None and video is None:
        raise ValueError("write_programme needs marked audio, marked video, or both")
    fmt = output_format(out, info)
    ast = audio_settings or AudioSettings()
    vst = video_settings or VideoSettings()

    inputs: list[str] = ["-i", str(src)]
    feeders: list[_Feeder] = []
    pass_fds: list[int] = []
    child_fds: list[int] = []
    stdin_blocks = None
    a_src = v_src = None
    n_input = 1
    if audio is not None:
        a_src = info.audio_stream(audio_stream)
        ch = a_src.channels

        def check_audio(b, ch=ch):
            if b.ndim != 2 or b.shape[1] != ch:
                raise ValueError(f"marked audio must be (n, {ch}) samples, got {b.shape}")

        inputs += ["-f", "f32le", "-ar", str(a_src.sample_rate), "-ac", str(ch)]
        if a_src.layout:
            inputs += ["-ch_layout", a_src.layout]
        inputs += ["-i", "pipe:0"]
        stdin_blocks = _as_blocks(audio, "<f4", check_audio)
        a_in = n_input
        n_input += 1
    if video is not None:
        v_src = info.video_stream(video_stream)
        if video_pix_fmt not in PIX_FMTS or video_pix_fmt == "gray":
            raise ValueError("video_pix_fmt must be yuv420p, rgb24 or rgba (a grey picture would lose the colour)")
        shape = PIX_FMTS[video_pix_fmt](v_src.height, v_src.width)

        def check_video(f, shape=shape):
            if f.shape != shape or f.dtype != np.uint8:
                raise ValueError(f"marked frames must be uint8 {shape}, got {f.dtype} {f.shape}")

        rate = v_src.frame_rate
        if not rate:
            raise MediaError(f"{src}: its video track has no frame rate ffmpeg can tell; cannot re-encode it")
        r, w = os.pipe()
        pass_fds.append(r)
        child_fds.append(r)
        inputs += ["-f", "rawvideo", "-pix_fmt", video_pix_fmt, "-s", f"{v_src.width}x{v_src.height}",
                   "-framerate", f"{rate.numerator}/{rate.denominator}", "-i", f"pipe:{r}"]
        feeders.append(_Feeder(os.fdopen(w, "wb", buffering=1 << 20), _as_blocks(video, "u1", check_video),
                               "u1", count_rows=False))
        v_in = n_input
        n_input += 1

    maps: list[str] = []
    report = MuxReport(output=str(out), format=fmt)
    o = 0
    for s in info.streams:
        if _is_mp4_chapter_track(info, s):
            continue
        if a_src is not None and s.index == a_src.index:
            maps += ["-map", f"{a_in}:a:0", *_audio_args(s, ast, o, src), *_place(s, o, "asetpts"),
                     f"-map_metadata:s:{o}", f"0:s:{s.index}", f"-disposition:{o}", _disposition(s)]
            action = "re-encoded (marked audio)"
        elif v_src is not None and s.index == v_src.index:
            maps += ["-map", f"{v_in}:v:0", *_video_args(s, vst, o, src), *_place(s, o, "setpts"),
                     f"-map_metadata:s:{o}", f"0:s:{s.index}", f"-disposition:{o}", _disposition(s)]
            if vst.frame_rate:
                maps += [f"-r:{o}", f"{vst.frame_rate.numerator}/{vst.frame_rate.denominator}"]
            action = "re-encoded (marked video)"
        else:
            maps += ["-map", f"0:{s.index}", f"-c:{o}", "copy", f"-map_metadata:s:{o}", f"0:s:{s.index}"]
            action = "copied"
        report.streams.append({"output_index": o, "input_index": s.index, "kind": s.kind,
                               "codec": s.codec, "action": action})
        o += 1
    # -copyts: the copied streams keep their timestamps exactly; the piped streams are placed
    # at their original stream's start (a setpts filter), so sync holds to the sample
    globals_ = ["-copyts", "-map_metadata", "0", "-map_chapters", "0", "-copy_unknown", "-max_muxing_queue_size", "4096"]
    if fmt == "mpegts":
        # the input's timestamps already hold the transport stream's mux delay: add none again
        globals_ += ["-muxdelay", "0", "-muxpreload", "0"]
    if fmt in ("mp4", "mov"):
        globals_ += ["-movflags", "+faststart"] if _has_faststart(src) else []

    part_ctx = atomic_output(out)
    with part_ctx as part:
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y",
               *inputs, *maps, *globals_, "-f", fmt, str(part)]
        if stdin_blocks is None:
            cmd.remove("-nostdin")
        err = tempfile.TemporaryFile()
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE if stdin_blocks is not None else subprocess.DEVNULL,
                                stderr=err, stdout=subprocess.DEVNULL, pass_fds=pass_fds)
        for fd in child_fds:
            os.close(fd)
        if stdin_blocks is not None:
            feeders.insert(0, _Feeder(proc.stdin, stdin_blocks, "<f4", count_rows=True))
        try:
            for f in feeders:
                f.start()
            _wait(proc, feeders, progress, timeout, out)
            for f in feeders:
                if f.error is not None:
                    raise f.error
            if proc.returncode != 0:
                err.seek(0)
                tail = err.read().decode("utf-8", "replace").strip().splitlines()[-3:]
                raise MediaError(f"{out}: writing the programme failed: ffmpeg: "
                                 f"{' / '.join(tail) or 'exit status %d' % proc.returncode}")
            for f in feeders:
                if f.broken:
                    raise MediaError(f"{out}: ffmpeg stopped reading the marked streams early")
        except BaseException:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            for f in feeders:
                f.join(timeout=5)
            raise
        finally:
            err.close()
    if stdin_blocks is not None:
        report.audio_samples = feeders[0].count
    if video is not None:
        report.video_frames = feeders[-1].count
    report.seconds = round(time.monotonic() - t0, 3)
    return report


def _place(s: StreamInfo, o: int, filt: str) -> list[str]:
    """Start piped stream o where the original stream s started (exactly: a rational in seconds).

    (ffmpeg ignores -itsoffset on a raw pipe under -copyts; a setpts filter does the same job.)
    """
    t = s.start_exact
    if not t:
        return []
    return [f"-filter:{o}", f"{filt}=PTS+({t.numerator}/{t.denominator})/TB"]


def _wait(proc, feeders, progress, timeout, out):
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


def _has_faststart(path: Path) -> bool:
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


# --- subtitles inside a programme --------------------------------------------------------------

def extract_subtitles(src: str | os.PathLike, out_srt: str | os.PathLike, stream: int = 0,
                      info: MediaInfo | None = None) -> Path:
    """Write subtitle track ``stream`` (0 = the first) of SRC as an SRT file; returns its path."""
    src, out_srt = Path(src), Path(out_srt)
    info = info or probe(src)
    s = info.subtitle_stream(stream)
    if s.text is False:
        raise MediaError(f"{src}: subtitle track {stream} is {s.codec}, pictures rather than text; cuecast "
                         f"needs the words — give the subtitles as an SRT or WebVTT file")
    with atomic_output(out_srt) as part:
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y", "-i", str(src),
               "-map", f"0:{s.index}", "-c:s", "srt", "-f", "srt", str(part)]
        r = subprocess.run(cmd, capture_output=True)
        if r.returncode != 0:
            tail = r.stderr.decode("utf-8", "replace").strip().splitlines()[-3:]
            raise MediaError(f"{src}: could not extract subtitle track {stream}: {' / '.join(tail)}")
    return out_srt
