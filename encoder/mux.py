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
import subprocess
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from codec.errors import MediaError
from codec.media import ffmpeg_exe
from codec.probe import BITMAP_SUBTITLE_CODECS, MediaInfo, StreamInfo, probe
from codec.mediaread import PIX_FMTS
from codec.mediawrite import (NO_BITRATE, VIDEO_ENCODERS, AudioSettings, Feeder, VideoSettings,
                              as_blocks, atomic_output, audio_args, copy_args, disposition_flags, encoder_for,
                              ffmpeg_failure, frame_params, has_faststart, is_mp4_chapter_track, output_format,
                              place_filter, same_file, video_args, wait_feeders)

__all__ = ["MuxReport", "write_programme", "extract_subtitles", "extract_captions"]


@dataclass
class MuxReport:
    output: str
    format: str
    streams: list[dict] = field(default_factory=list)   # per output stream: source, action, codec
    audio_samples: int = 0
    video_frames: int = 0
    video_bit_rate: int | None = None              # the marked picture's target bit rate, bit/s
    video_bit_rate_raised_from: int | None = None  # the input's (or the caller's), when below the floor
    seconds: float = 0.0

    def to_json(self) -> dict:
        return dict(self.__dict__)


def _video_filter(s: StreamInfo, o: int) -> list[str]:
    """The piped picture placed at the original's start, with its field order and colour tags."""
    chain = [f for f in (*place_filter(s, o, "setpts")[1:], frame_params(s)) if f]
    return [f"-filter:{o}", ",".join(chain)] if chain else []


def video_floor(s: StreamInfo, vst: VideoSettings, min_bit_rate: int | None, src: Path
                ) -> tuple[VideoSettings, int | None, int | None]:
    """(settings, target bit rate, the rate it was raised from): the marked picture's bit rate held to
    ``min_bit_rate`` (the carrier's floor), whatever the input's own or the caller's rate. Lossless
    encoders take no rate; an input with no rate known gets the floor (mpeg2video would otherwise run
    at ffmpeg's default 200 kbit/s)."""
    enc = encoder_for(s, vst.codec, VIDEO_ENCODERS, src)
    br = vst.bit_rate or s.bit_rate
    if any(enc.startswith(p) for p in NO_BITRATE) or not min_bit_rate:
        return vst, br, None
    if br and br >= min_bit_rate:
        return vst, br, None
    return replace(vst, bit_rate=int(min_bit_rate)), int(min_bit_rate), br


@dataclass
class _Inputs:
    """ffmpeg's inputs: the programme, and a pipe for each marked stream with the feeder that fills it."""
    args: list[str]
    vst: VideoSettings
    feeders: list[Feeder] = field(default_factory=list)      # the video pipe's (the audio's comes with stdin)
    pass_fds: list[int] = field(default_factory=list)
    child_fds: list[int] = field(default_factory=list)       # ends ffmpeg reads: closed here once it runs
    stdin_blocks: object = None                              # the marked audio's blocks, for ffmpeg's stdin
    a_src: StreamInfo | None = None
    a_in: int = 0
    split: dict[int, int] = field(default_factory=dict)      # a mono track's stream index -> its column
    v_src: StreamInfo | None = None
    v_in: int = 0
    v_rate: int | None = None
    v_raised: int | None = None

    def close(self) -> None:
        """Nothing started yet: close the pipes made."""
        for f in self.feeders:
            f.f.close()
        for fd in self.child_fds:
            os.close(fd)


def _audio_input(inp: _Inputs, info: MediaInfo, audio, audio_stream: int, audio_split) -> None:
    if audio_split:
        inp.split = {info.audio_stream(t).index: j for j, t in enumerate(audio_split)}
    a_src = info.audio_stream(audio_split[0] if audio_split else audio_stream)
    ch = len(audio_split) if audio_split else a_src.channels

    def check_audio(b, ch=ch):
        if b.ndim != 2 or b.shape[1] != ch:
            raise ValueError(f"marked audio must be (n, {ch}) samples, got {b.shape}")

    inp.args += ["-f", "f32le", "-ar", str(a_src.sample_rate), "-ac", str(ch)]
    if a_src.layout and not inp.split:
        inp.args += ["-ch_layout", a_src.layout]
    inp.args += ["-i", "pipe:0"]
    inp.stdin_blocks = as_blocks(audio, "<f4", check_audio)
    inp.a_src, inp.a_in = a_src, inp.args.count("-i") - 1


def _video_input(inp: _Inputs, src: Path, info: MediaInfo, video, video_stream: int, video_pix_fmt: str,
                 video_min_bit_rate: int | None) -> None:
    v_src = info.video_stream(video_stream)
    if video_pix_fmt not in PIX_FMTS or video_pix_fmt == "gray":
        raise ValueError("video_pix_fmt must be yuv420p, rgb24 or rgba (a grey picture would lose the colour)")
    shape = PIX_FMTS[video_pix_fmt](v_src.height, v_src.width)

    def check_video(f, shape=shape):
        if f.shape != shape or f.dtype != np.uint8:
            raise ValueError(f"marked frames must be uint8 {shape}, got {f.dtype} {f.shape}")

    inp.vst, inp.v_rate, inp.v_raised = video_floor(v_src, inp.vst, video_min_bit_rate, src)
    rate = v_src.frame_rate
    if not rate:
        raise MediaError(f"{src}: its video track has no frame rate ffmpeg can tell; cannot re-encode it")
    r, w = os.pipe()
    inp.pass_fds.append(r)
    inp.child_fds.append(r)
    inp.args += ["-f", "rawvideo", "-pix_fmt", video_pix_fmt, "-s", f"{v_src.width}x{v_src.height}",
                 "-framerate", f"{rate.numerator}/{rate.denominator}", "-i", f"pipe:{r}"]
    inp.feeders.append(Feeder(os.fdopen(w, "wb", buffering=1 << 20), as_blocks(video, "u1", check_video),
                              "u1", count_rows=False))
    inp.v_src, inp.v_in = v_src, inp.args.count("-i") - 1


def _stream_maps(src: Path, info: MediaInfo, inp: _Inputs, ast: AudioSettings, fmt: str, report: MuxReport
                 ) -> tuple[list[str], list[str]]:
    """(-map arguments, filter graph) putting every stream of SRC in OUT: the marked ones from their pipes,
    re-encoded; the others copied. Each is listed in ``report.streams``."""
    maps: list[str] = []
    o = 0
    graph = []
    split, a_src, v_src, vst = inp.split, inp.a_src, inp.v_src, inp.vst
    if split:                              # the piped columns, one mono stream each, each in its place
        graph.append(f"[{inp.a_in}:a]asplit={len(split)}" + "".join(f"[s{j}]" for j in range(len(split))))
    for s in info.streams:
        if is_mp4_chapter_track(info, s):
            continue
        keep = [f"-map_metadata:s:{o}", f"0:s:{s.index}", f"-disposition:{o}", disposition_flags(s)]
        if s.index in split:
            j = split[s.index]
            place = place_filter(s, o, "asetpts")
            graph.append(f"[s{j}]pan=mono|c0=c{j}" + (f",{place[1]}" if place else "") + f"[m{j}]")
            maps += ["-map", f"[m{j}]", *audio_args(s, ast, o, src), *keep]
            action = "re-encoded (marked audio, one channel of the mark)"
        elif a_src is not None and s.index == a_src.index and not split:
            maps += ["-map", f"{inp.a_in}:a:0", *audio_args(s, ast, o, src), *place_filter(s, o, "asetpts"), *keep]
            action = "re-encoded (marked audio)"
        elif v_src is not None and s.index == v_src.index:
            maps += ["-map", f"{inp.v_in}:v:0", *video_args(s, vst, o, src), *_video_filter(s, o), *keep]
            if vst.frame_rate:
                maps += [f"-r:{o}", f"{vst.frame_rate.numerator}/{vst.frame_rate.denominator}"]
            action = "re-encoded (marked video)"
        else:
            how, action = copy_args(s, o, fmt)
            maps += ["-map", f"0:{s.index}", *how, f"-map_metadata:s:{o}", f"0:s:{s.index}"]
        report.streams.append({"output_index": o, "input_index": s.index, "kind": s.kind,
                               "codec": s.codec, "action": action})
        o += 1
    return maps, graph


def _global_args(src: Path, fmt: str, graph: list[str]) -> list[str]:
    # -copyts: the copied streams keep their timestamps exactly; the piped streams are placed
    # at their original stream's start (a setpts filter), so sync holds to the sample
    globals_ = ["-copyts", "-map_metadata", "0", "-map_chapters", "0", "-copy_unknown", "-max_muxing_queue_size", "4096"]
    if graph:
        globals_ += ["-filter_complex", ";".join(graph)]
    if fmt == "mpegts":
        # the input's timestamps already hold the transport stream's mux delay: add none again
        globals_ += ["-muxdelay", "0", "-muxpreload", "0"]
    if fmt in ("mp4", "mov"):
        globals_ += ["-movflags", "+faststart"] if has_faststart(src) else []
    return globals_


def _run_ffmpeg(out: Path, inp: _Inputs, args: list[str], fmt: str, progress, timeout) -> list[Feeder]:
    """ffmpeg run on ``args`` into OUT atomically, the pipes fed; the feeders (the audio's first) once done."""
    feeders = list(inp.feeders)
    with atomic_output(out) as part:
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y", *args, "-f", fmt, str(part)]
        if inp.stdin_blocks is None:
            cmd.remove("-nostdin")
        err = tempfile.TemporaryFile()
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE if inp.stdin_blocks is not None else subprocess.DEVNULL,
                                stderr=err, stdout=subprocess.DEVNULL, pass_fds=inp.pass_fds)
        for fd in inp.child_fds:
            os.close(fd)
        if inp.stdin_blocks is not None:
            feeders.insert(0, Feeder(proc.stdin, inp.stdin_blocks, "<f4", count_rows=True))
        try:
            for f in feeders:
                f.start()
            wait_feeders(proc, feeders, progress, timeout, out)
            for f in feeders:
                if f.error is not None:
                    raise f.error
            if proc.returncode != 0:
                err.seek(0)
                raise MediaError(f"{out}: writing the programme failed: ffmpeg: "
                                 f"{ffmpeg_failure(err.read().decode('utf-8', 'replace'), out, proc.returncode)}")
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
    return feeders


def write_programme(src: str | os.PathLike, out: str | os.PathLike, *,
                    audio=None, audio_stream: int = 0, audio_settings: AudioSettings | None = None,
                    video=None, video_stream: int = 0, video_pix_fmt: str = "yuv420p",
                    video_settings: VideoSettings | None = None, video_min_bit_rate: int | None = None,
                    info: MediaInfo | None = None, audio_split: tuple[int, ...] | None = None,
                    progress: Callable[[str, int], None] | None = None,
                    timeout: float | None = None) -> MuxReport:
    """Write OUT: SRC with audio track ``audio_stream`` and/or video track ``video_stream`` replaced.

    ``audio_split``: the mono audio tracks (counted among audio tracks) that ``audio``'s columns replace,
    one each (a master with one mono track per channel), instead of ``audio_stream``.

    ``audio``: float32 (n, channels) samples, an ``Audio``, or an iterable of such blocks, at the
    track's own sample rate and channel count. ``video``: an iterable of uint8 frames in
    ``video_pix_fmt`` (see ``codec.mediaread.PIX_FMTS``) at the track's size and frame rate.
    ``progress(kind, n)`` is called with "audio" samples or "video" frames as they go.
    ``video_min_bit_rate``: the marked picture is never encoded below it (a carrier's floor,
    ``codec.videomark.params.min_bit_rate``), whatever the input's rate.
    """
    t0 = time.monotonic()
    src, out = Path(src), Path(out)
    info = info or probe(src, scan=True)
    if same_file(src, out) or src.resolve() == out.resolve():
        raise MediaError(f"{out}: is the input itself; cuecast never modifies its input — write to another file")
    if audio is None and video is None:
        raise ValueError("write_programme needs marked audio, marked video, or both")
    fmt = output_format(out, info)
    inp = _Inputs(["-i", str(src)], video_settings or VideoSettings())
    if audio is not None:
        _audio_input(inp, info, audio, audio_stream, audio_split)
    if video is not None:
        _video_input(inp, src, info, video, video_stream, video_pix_fmt, video_min_bit_rate)
    try:
        report = MuxReport(output=str(out), format=fmt)
        if inp.v_src is not None:
            report.video_bit_rate, report.video_bit_rate_raised_from = inp.v_rate, inp.v_raised
        maps, graph = _stream_maps(src, info, inp, audio_settings or AudioSettings(), fmt, report)
        globals_ = _global_args(src, fmt, graph)
    except BaseException:
        inp.close()
        raise
    feeders = _run_ffmpeg(out, inp, [*inp.args, *maps, *globals_], fmt, progress, timeout)
    if inp.stdin_blocks is not None:
        report.audio_samples = feeders[0].count
    if video is not None:
        report.video_frames = feeders[-1].count
    report.seconds = round(time.monotonic() - t0, 3)
    return report


# --- subtitles inside a programme --------------------------------------------------------------

#: the page DVB teletext subtitles are on unless the broadcaster says otherwise (888 in most of Europe)
TELETEXT_PAGE = 888


def _run_graph(graph, what: str) -> None:
    """Run an ffmpeg graph built with ffmpeg-python; a failure is a MediaError with ffmpeg's words."""
    cmd = graph.global_args("-hide_banner", "-nostdin", "-loglevel", "error", "-y").compile(cmd=ffmpeg_exe())
    r = subprocess.run(cmd, capture_output=True)
    if r.returncode != 0:
        tail = r.stderr.decode("utf-8", "replace").strip().splitlines()[-3:]
        raise MediaError(f"{what}: {' / '.join(tail) or f'ffmpeg exit status {r.returncode}'}")


def extract_subtitles(src: str | os.PathLike, out: str | os.PathLike, stream: int = 0,
                      info: MediaInfo | None = None, teletext_page: int = TELETEXT_PAGE) -> Path:
    """Write subtitle track ``stream`` (0 = the first) of SRC as a file the subtitle reader reads: SRT
    for a text track, ASS (with the colours that tell the speakers) for DVB teletext (page
    ``teletext_page``) and CEA-608 tracks. Returns the path written (its suffix says which)."""
    import ffmpeg
    src, out = Path(src), Path(out)
    info = info or probe(src)
    s = info.subtitle_stream(stream)
    if s.text is False or s.codec in BITMAP_SUBTITLE_CODECS:
        raise MediaError(f"{src}: subtitle track {stream} is {s.codec}, pictures rather than text (DVB or Blu-ray "
                         f"bitmap subtitles); cuecast needs the words and does no OCR — give the subtitles as a "
                         f"file (--subs: STL, TTML, SRT...; the subtitling house has them), or OCR the track to "
                         f"SRT first (e.g. Subtitle Edit)")
    if s.codec == "dvb_teletext":
        out = out.with_suffix(".ass")
        inp = ffmpeg.input(str(src), fix_sub_duration=None, txt_format="ass", txt_page=str(teletext_page))
        with atomic_output(out) as part:
            _run_graph(ffmpeg.output(inp[f"s:{stream}"], str(part), f="ass").global_args("-copyts"),
                       f"{src}: teletext page {teletext_page} of subtitle track {stream}")
            _to_file_clock(part, info)
        if "Dialogue:" not in out.read_text(encoding="utf-8", errors="replace"):
            out.unlink()
            raise MediaError(f"{src}: teletext subtitle track {stream} has nothing on page {teletext_page}; give the "
                             f"page the subtitles are on with --teletext-page (888 is usual, 777 or 889 in some "
                             f"countries)")
        return out
    else:
        fmt = "ass" if s.codec == "eia_608" else "srt"
        codec_args = {"c:s": fmt}
        inp = ffmpeg.input(str(src))
        what = f"{src}: could not extract subtitle track {stream}"
    out = out.with_suffix("." + fmt)
    with atomic_output(out) as part:
        _run_graph(ffmpeg.output(inp[f"s:{stream}"], str(part), f=fmt, **codec_args), what)
    return out


def _to_file_clock(path: Path, info: MediaInfo) -> None:
    """Subtitle times written on the container's clock (``-copyts``: a teletext page keeps its PTS)
    put on the file's: 0 where its first audio or video starts, as a player counts them."""
    import pysubs2
    starts = [s.start_ms for s in info.streams if s.kind in ("audio", "video") and s.start_ms is not None]
    if not starts or not min(starts):
        return
    subs = pysubs2.load(str(path), encoding="utf-8", format_="ass")
    subs.shift(ms=-min(starts))
    subs.events = [e for e in subs.events if e.end > 0]
    subs.save(str(path), encoding="utf-8", format_="ass")


def _movie_arg(path: Path) -> str:
    """A file name for lavfi's movie source: its special characters escaped for the filter graph."""
    p = str(path)
    for ch in "\\:',;[]=":
        p = p.replace(ch, "\\" + ch)
    return p


def extract_captions(src: str | os.PathLike, out: str | os.PathLike, info: MediaInfo | None = None) -> Path | None:
    """CEA-608 closed captions carried in the picture (ATSC A/53 user data) as an ASS file, or None when
    the picture carries none. (ffmpeg's movie source with its closed-caption output, ``[out0+subcc]``.)"""
    import ffmpeg
    src, out = Path(src), Path(out).with_suffix(".ass")
    info = info or probe(src)
    pics = [v for v in info.video if "attached_pic" not in v.disposition]
    if not pics:
        return None
    inp = ffmpeg.input(f"movie={_movie_arg(src.resolve())}:si={pics[0].type_index}[out0+subcc]", f="lavfi")
    with atomic_output(out) as part:
        _run_graph(ffmpeg.output(inp["s"], str(part), f="ass", **{"c:s": "ass"}),
                   f"{src}: reading the closed captions of its picture")
        v0 = pics[0].start_ms or 0                   # the movie source starts the picture at 0
        starts = [x.start_ms for x in info.streams if x.kind in ("audio", "video") and x.start_ms is not None]
        if starts and v0 - min(starts):
            import pysubs2
            subs = pysubs2.load(str(part), encoding="utf-8", format_="ass")
            subs.shift(ms=v0 - min(starts))
            subs.save(str(part), encoding="utf-8", format_="ass")
    if "Dialogue:" not in out.read_text(encoding="utf-8", errors="replace"):
        out.unlink()
        return None
    return out
