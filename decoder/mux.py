"""Muxing for the decoder: read what was received, and draw the cuer onto the programme.

input:  a received programme (anything ffmpeg reads); for compositing, an
        iterable of RGBA overlay frames (uint8 (h, w, 4), straight alpha), one
        per frame of the programme's picture, at the size ``placement`` gives;
output: ``read_audio`` / ``audio_blocks`` / ``video_frames`` for the
        extractors (the same readers the encoder uses, from ``codec.probe``);
        ``composite(src, out, frames, place) -> CompositeReport``: the programme
        with the overlay drawn in a corner by ffmpeg's overlay filter (the
        frames are piped to it as rawvideo rgba). The picture is re-encoded
        like the input's (codec, bitrate, pixel format, frame rate) unless
        ``VideoSettings`` say otherwise; audio, subtitles, data, chapters and
        metadata pass through untouched (``-c copy``), and every timestamp is
        kept (``-copyts``), so sync is what it was.

``placement(width, height, corner="bottom-right", size="30%")``: the
overlay's height is ``size`` of the picture's height, its width follows the
overlay's aspect ratio; it sits inside a margin of 4 % of the picture height
(within the broadcast safe area). Sizes are even so 4:2:0 pictures keep
their chroma aligned.

Output is atomic as in the encoder: ``OUT.part-XXXXXX`` is renamed over OUT
only when ffmpeg has finished cleanly.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from codec.errors import InputError, MediaError
from codec.media import ffmpeg_exe
from codec.probe import MediaInfo, StreamInfo, probe
from codec.mediawrite import (Feeder, VideoSettings, as_blocks, atomic_output, copy_args, disposition_flags,
                              ffmpeg_failure, has_faststart, is_mp4_chapter_track, output_format, same_file,
                              video_args, wait_feeders)

__all__ = ["CORNERS", "Placement", "placement", "parse_size", "composite", "CompositeReport"]

CORNERS = ("bottom-right", "bottom-left", "top-right", "top-left")
#: the margin between the overlay and the picture's edges, as a share of the picture height
MARGIN = Fraction(4, 100)
#: how the decoder re-encodes the composited picture unless told otherwise: fast enough for real time
DEFAULT_VIDEO = VideoSettings(preset="veryfast")


@dataclass(frozen=True)
class Placement:
    x: int
    y: int
    width: int
    height: int
    corner: str

    def to_json(self) -> dict:
        return dict(self.__dict__)


def parse_size(size: str | float) -> Fraction:
    """``"30%"``, ``"0.3"`` or 0.3 -> 3/10 of the picture height (InputError if outside 5-100 %)."""
    try:
        if isinstance(size, str) and size.strip().endswith("%"):
            f = Fraction(size.strip()[:-1]) / 100
        else:
            f = Fraction(str(size).strip())
    except (ValueError, ZeroDivisionError):
        raise InputError(f"--size {size!r}: give a share of the picture height, e.g. 30% or 0.3") from None
    if not Fraction(5, 100) <= f <= 1:
        raise InputError(f"--size {size!r}: must be between 5% and 100% of the picture height")
    return f


def _even(x: Fraction | float) -> int:
    return max(2, int(round(x / 2)) * 2)


def placement(width: int, height: int, corner: str = "bottom-right", size: str | float = "30%",
              aspect: Fraction | float = 1, margin: Fraction = MARGIN) -> Placement:
    """Where the overlay goes on a width x height picture (see the module's doc)."""
    if corner not in CORNERS:
        raise InputError(f"--corner {corner!r}: one of {', '.join(CORNERS)}")
    f = parse_size(size)
    aspect = Fraction(aspect).limit_denominator(1000)
    h = _even(f * height)
    w = _even(h * aspect)
    m = _even(margin * height) if f < 1 else 0
    if w + 2 * m > width:                       # a wide overlay on a narrow picture: fit the width
        w = _even(width - 2 * m)
        h = _even(w / aspect)
    h = min(h, height - 2 * m)
    x = m if corner.endswith("left") else width - m - w
    y = m if corner.startswith("top") else height - m - h
    return Placement(x, y, w, h, corner)


@dataclass
class CompositeReport:
    output: str
    placement: dict
    frames: int = 0                 # overlay frames taken
    programme_frames: int | None = None
    streams: list[dict] = field(default_factory=list)
    seconds: float = 0.0

    def to_json(self) -> dict:
        return dict(self.__dict__)


def composite(src: str | os.PathLike, out: str | os.PathLike, frames: Iterable[np.ndarray],
              place: Placement, *, video_stream: int = 0, video_settings: VideoSettings | None = None,
              info: MediaInfo | None = None, progress: Callable[[str, int], None] | None = None,
              timeout: float | None = None, blank_top: int = 0) -> CompositeReport:
    """Write OUT: SRC with the RGBA ``frames`` drawn at ``place``, every other stream copied.

    Frame k of the overlay covers frame k of the programme. Fewer frames than the programme
    has leave the rest of the picture clean; frames beyond its end are not read.
    ``blank_top`` > 0 hides the video carrier's band: the picture's first ``blank_top`` lines
    are replaced by the first line below them, repeated (the viewer sees an edge, not dashes).
    """
    t0 = time.monotonic()
    src, out = Path(src), Path(out)
    info = info or probe(src, scan=True)
    if same_file(src, out) or src.resolve() == out.resolve():
        raise MediaError(f"{out}: is the input itself; write the cued programme to another file")
    v = info.video_stream(video_stream)
    if place.x < 0 or place.y < 0 or place.x + place.width > v.width or place.y + place.height > v.height:
        raise InputError(f"the overlay {place.width}x{place.height} at ({place.x}, {place.y}) does not fit the "
                         f"{v.width}x{v.height} picture of {src}")
    rate = v.frame_rate
    if not rate:
        raise MediaError(f"{src}: its video track has no frame rate ffmpeg can tell; cannot composite onto it")
    fmt = output_format(out, info)
    shape = (place.height, place.width, 4)

    def check(f):
        if f.shape != shape or f.dtype != np.uint8:
            raise ValueError(f"overlay frames must be uint8 {shape}, got {f.dtype} {f.shape}")

    graph = _overlay_graph(src, v, place, blank_top)
    inputs = ["-i", str(src), "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{place.width}x{place.height}",
              "-framerate", f"{rate.numerator}/{rate.denominator}", "-i", "pipe:0"]
    report = CompositeReport(output=str(out), placement=place.to_json(), programme_frames=v.frames)
    maps = ["-filter_complex", graph, *_composite_maps(src, info, v, video_settings or DEFAULT_VIDEO, fmt, report)]
    report.frames = _run_composite(out, [*inputs, *maps, *_global_args(src, fmt)], fmt,
                                   as_blocks(frames, "u1", check), progress, timeout)
    report.seconds = round(time.monotonic() - t0, 3)
    return report


def _overlay_graph(src: Path, v: StreamInfo, place: Placement, blank_top: int) -> str:
    """The filter graph: the piped overlay (on the picture's clock) over the picture, its band hidden."""
    shift = ""
    if v.start_exact:
        t = v.start_exact
        tb = v.time_base or Fraction(1, 90000)
        shift = f"settb={tb.numerator}/{tb.denominator},setpts=PTS+({t.numerator}/{t.denominator})/TB,"
    if not 0 <= blank_top < v.height:
        raise InputError(f"cannot blank {blank_top} lines of the {v.width}x{v.height} picture of {src}")
    base = f"[0:{v.index}]"
    graph = ""
    if blank_top:
        graph = (f"{base}split[pic][edge];[edge]crop=iw:2:0:{blank_top},scale=iw:{blank_top}:flags=neighbor[band];"
                 f"[pic][band]overlay=x=0:y=0:eof_action=pass:format=auto[clean];")
        base = "[clean]"
    return graph + (f"[1:v]{shift}format=rgba[ov];"
                    f"{base}[ov]overlay=x={place.x}:y={place.y}:eof_action=pass:repeatlast=0:format=auto[cued]")


def _composite_maps(src: Path, info: MediaInfo, v: StreamInfo, vst: VideoSettings, fmt: str,
                    report: CompositeReport) -> list[str]:
    """-map arguments: the cued picture re-encoded, every other stream copied (listed in the report)."""
    maps: list[str] = []
    o = 0
    for s in info.streams:
        if is_mp4_chapter_track(info, s):
            continue
        if s.index == v.index:
            maps += ["-map", "[cued]", *video_args(s, vst, o, src), f"-map_metadata:s:{o}", f"0:s:{s.index}",
                     f"-disposition:{o}", disposition_flags(s)]
            action = "re-encoded (cuer overlaid)"
        else:
            how, action = copy_args(s, o, fmt)
            maps += ["-map", f"0:{s.index}", *how, f"-map_metadata:s:{o}", f"0:s:{s.index}"]
        report.streams.append({"output_index": o, "input_index": s.index, "kind": s.kind, "codec": s.codec,
                               "action": action})
        o += 1
    return maps


def _global_args(src: Path, fmt: str) -> list[str]:
    globals_ = ["-copyts", "-map_metadata", "0", "-map_chapters", "0", "-copy_unknown",
                "-max_muxing_queue_size", "4096"]
    if fmt == "mpegts":
        globals_ += ["-muxdelay", "0", "-muxpreload", "0"]
    if fmt in ("mp4", "mov") and has_faststart(src):
        globals_ += ["-movflags", "+faststart"]
    return globals_


def _run_composite(out: Path, args: list[str], fmt: str, blocks, progress, timeout) -> int:
    """ffmpeg on ``args`` into OUT atomically, the overlay's frames fed on its stdin: the frames it took."""
    with atomic_output(out) as part:
        cmd = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", *args, "-f", fmt, str(part)]
        err = tempfile.TemporaryFile()
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=err)
        feeder = Feeder(proc.stdin, blocks, "u1", count_rows=False)
        try:
            feeder.start()
            wait_feeders(proc, [feeder], progress, timeout, out)
            if feeder.error is not None:
                raise feeder.error
            if proc.returncode != 0:
                err.seek(0)
                raise MediaError(f"{out}: compositing the cuer failed: ffmpeg: "
                                 f"{ffmpeg_failure(err.read().decode('utf-8', 'replace'), out, proc.returncode)}")
            # a broken pipe here only means the overlay outlasted the programme: ffmpeg stopped reading
        except BaseException:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            feeder.join(timeout=5)
            raise
        finally:
            err.close()
    return feeder.count
