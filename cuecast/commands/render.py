"""`cuecast render`: a gestural score (or French text) -> the virtual cuer on video.

    cuecast render --score score.json -o cuer.mp4 [--size 360x360] [--fps 25]
    cuecast render --score "Bonjour !" -o frames/
    cuecast render --contact-sheet docs/shapes.png
    cuecast render --mouth-sheet docs/mouth.png

The cuer is the one ``cuecast decode`` draws for the same score: the
synthesizer's motion (``decoder.render.drive.ScoreDriver``: codec.synth through
the trained models). TEXT goes through the encoder's front end (phonemes,
keys), the duration model and the paper's phasing (Table II) to make a score
first.
"""

from __future__ import annotations

import argparse
import os
import time

from cuecast.cli import Command
from cuecast.cliutil import Progress, add_json, print_json


def _size(s: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in s.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not WIDTHxHEIGHT (e.g. 360x360)") from None
    if not (32 <= w <= 4096 and 32 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"{s}: give 32 to 4096 pixels a side")
    return w, h


def add_arguments(p: argparse.ArgumentParser) -> None:
    from decoder.render.gl import BACKENDS
    from decoder.render.renderer import AA_METHODS
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--score", metavar="score.json|TEXT",
                      help="a gestural score (cuecast score -o) or French text to cue")
    what.add_argument("--contact-sheet", metavar="PNG",
                      help="draw the 8 shapes at the 5 placements and the rest position into one picture")
    what.add_argument("--mouth-sheet", metavar="PNG",
                      help="draw the mouth for [a] [i] [u] [o] and the closed [p b m]")
    p.add_argument("-o", "--output", metavar="cuer.mp4|frames/",
                   help="the video (.mp4; .mov and .webm keep the alpha; .gif) or a folder of PNG frames")
    p.add_argument("--size", type=_size, default=(360, 360), metavar="WxH",
                   help="picture size (default 360x360; for the sheets, the size of each cell, default 240x240)")
    p.add_argument("--fps", type=int, default=25, help="frames per second (default 25)")
    p.add_argument("--aa", choices=AA_METHODS, default="fxaa",
                   help="anti-aliasing: FXAA pass (default, fast on a CPU), 4x multisampling, or none")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="draw with OpenGL (EGL), on the CPU (no OpenGL needed; flat-shaded, slower), or "
                        "auto: OpenGL when it works (default; also CUECAST_RENDER_BACKEND)")
    add_json(p)


def _score_from_text(text: str):
    """French text -> a Score: front end, duration model, Table II phasing."""
    from encoder.timing import score_text
    return score_text(text, start_ms=700, tail_ms=700)


def _load_score(arg: str):
    from codec.score import Score
    if arg.lower().endswith(".json") or os.path.isfile(arg):
        return Score.load(arg), "file"
    return _score_from_text(arg), "text"


def run(args: argparse.Namespace) -> int:
    from codec.errors import InputError
    from decoder.render import sheets
    from decoder.render.gl import GLUnavailable
    from decoder.render.renderer import make_renderer

    try:
        if args.contact_sheet or args.mouth_sheet:
            out = args.contact_sheet or args.mouth_sheet
            folder = os.path.dirname(os.path.abspath(out))
            if not os.path.isdir(folder):
                raise InputError(f"{out}: the folder {folder} does not exist")
            cell = args.size if args.size != (360, 360) else (240, 240)
            r = make_renderer(cell, aa=args.aa, backend=args.backend)
            img = sheets.contact_sheet(r) if args.contact_sheet else sheets.mouth_sheet(r)
            try:
                sheets.save_png(img, out)
            except OSError as e:
                raise InputError(f"{out}: cannot write ({e.strerror})") from None
            if args.json:
                print_json({"output": out, "width": img.shape[1], "height": img.shape[0]})
            return 0
        if not args.output:
            raise InputError("--score needs -o cuer.mp4 (or -o frames/): where to write the video")
        score, source = _load_score(args.score)
        from decoder.render.drive import ScoreDriver
        from decoder.render.video import open_writer
        drv = ScoreDriver(score, fps=args.fps)
        r = make_renderer(args.size, aa=args.aa, backend=args.backend)
        n = max(1, drv.duration_ms * args.fps // 1000)
        t0 = time.monotonic()
        with open_writer(args.output, args.size, args.fps) as w, \
                Progress(n, f"rendering {os.path.basename(args.output.rstrip('/')) or args.output}") as bar:
            for img in drv.frames(r, [(i * 1000 + args.fps // 2) // args.fps for i in range(n)]):
                w.write(img)
                bar.update(1)
        el = time.monotonic() - t0
    except GLUnavailable as e:
        raise InputError(f"no OpenGL here to draw with ({e}); install Mesa's libEGL (libegl1) or run on a "
                         f"machine with a GPU driver") from None
    summary = {"output": args.output, "backend": "cpu" if type(r).__name__ == "CpuRenderer" else "gl", "frames": n, "fps": args.fps, "size": list(args.size),
               "duration_ms": drv.duration_ms, "keys": len(score.keys), "source": source,
               "render_s": round(el, 2), "frames_per_s": round(n / el, 1) if el > 0 else None}
    if args.json:
        print_json(summary)
    else:
        print(f"{args.output}: {n} frames at {args.fps} fps ({drv.duration_ms / 1000:.1f} s, "
              f"{len(score.keys)} keys), drawn at {summary['frames_per_s']} frames/s")
    return 0


COMMANDS = [Command(
    name="render", help="draw the virtual cuer from a score or text (video, frames, contact sheet)",
    description=__doc__, add_arguments=add_arguments, run=run, side="decoder")]
