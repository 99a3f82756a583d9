"""`cuecast samples`: write the sample programmes (what `make samples` runs).

Each programme goes to ``OUT/generated/`` with its subtitles (``.srt``, with a
broadcaster's imperfections) and its truth file (``.truth.json``: what was
said, by which voice, when, phoneme by phoneme).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from codec.errors import InputError
from cuecast.cli import Command
from cuecast.cliutil import Progress, add_json, print_json


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give WIDTHxHEIGHT, e.g. 1280x720") from None
    if w < 64 or h < 64 or w % 2 or h % 2:
        raise argparse.ArgumentTypeError(f"{text!r}: width and height must be even and at least 64")
    return w, h


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", default="samples", metavar="DIR",
                   help="the samples folder; the programmes go to DIR/generated/ (default: samples)")
    p.add_argument("--only", action="append", metavar="NAME",
                   help="build only this programme (repeatable); see --list")
    p.add_argument("--size", type=_size, default=(1280, 720), metavar="WxH",
                   help="picture size (default 1280x720)")
    p.add_argument("--list", action="store_true", help="list the programmes and exit")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from cuecast.material.programmes import PROGRAMMES, build, frames_in
    if args.list:
        rows = [{"name": p.name, "title": p.title, "description": p.description,
                 "duration_ms": p.duration_ms, "container": p.container} for p in PROGRAMMES.values()]
        if args.json:
            print_json(rows)
        else:
            for r in rows:
                print(f"{r['name']:<12} {r['duration_ms'] / 1000:4.0f} s  {r['container']:<4} {r['description']}")
        return 0
    names = args.only or list(PROGRAMMES)
    unknown = [n for n in names if n not in PROGRAMMES]
    if unknown:
        raise InputError(f"no sample programme named {', '.join(unknown)}; one of {', '.join(PROGRAMMES)}")
    folder = Path(args.output) / "generated"
    total = sum(frames_in(n) for n in names)
    done = []
    with Progress(total, "samples") as bar:
        for n in names:
            done.append(build(n, folder, size=args.size, progress=bar.update))
    if args.json:
        print_json({"folder": str(folder), "samples": [s.to_json() for s in done]})
    else:
        for s in done:
            print(f"{s.media}  ({s.duration_ms / 1000:.0f} s, {s.utterances} utterances)  "
                  f"subtitles {s.srt}  truth {s.truth}")
    return 0


COMMANDS = [Command(name="samples", help="write the sample programmes (French speech, music, subtitles)",
                    description=__doc__, add_arguments=add_arguments, run=run, side="any")]
