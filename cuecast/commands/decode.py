"""`cuecast decode`: draw the virtual cuer onto a marked programme.

    cuecast decode PROGRAMME -o OUT.mp4 [--corner bottom-right] [--size 30%] [--score score.json]
                   [--c3d cuer.c3d] [--key FILE] [--json]

The set-top box's side: the cue stream is pulled out of whatever carriers the
programme holds (the sound; the top lines of the picture), checked and
repaired (CRC, Reed-Solomon across packets), the cuer rebuilt from the
parameter layer or, without it, resynthesized from the key layer, drawn and
composited into a corner of the picture. Sound and every other stream are
copied. --score writes the decoded gestural score, --c3d the cuer's 113
markers per frame.
"""

from __future__ import annotations

import argparse

from cuecast.cli import Command
from cuecast.cliutil import StageBar, add_json, check_output, print_json


def add_arguments(p: argparse.ArgumentParser) -> None:
    from decoder.mux import CORNERS
    from decoder.render.gl import BACKENDS
    p.add_argument("programme", metavar="PROGRAMME", help="a programme marked by `cuecast encode`")
    p.add_argument("-o", "--output", metavar="OUT.mp4",
                   help="the cued programme to write (omit with --score/--c3d/--json to only decode the stream)")
    p.add_argument("--corner", default=CORNERS[0], choices=CORNERS,
                   help=f"where the cuer goes (default {CORNERS[0]})")
    p.add_argument("--size", default="30%", help="the cuer's height as a share of the picture (default 30%%)")
    p.add_argument("--score", metavar="score.json", help="also write the decoded gestural score")
    p.add_argument("--c3d", metavar="cuer.c3d", help="also write the cuer's markers (C3D, one frame per sample)")
    p.add_argument("--key", metavar="FILE", help="the broadcaster's key file (default: the public test key)")
    p.add_argument("--require-mac", action="store_true",
                   help="keep only the packet groups whose MAC verifies with --key (a programme marked with "
                        "a MAC: `cuecast stream pack --key`); the others are refused, and counted apart from losses")
    p.add_argument("--carriers", default="audio,video", metavar="LIST",
                   help="carriers to read (default audio,video: whatever is there)")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="draw with OpenGL (EGL) or on the CPU (default auto)")
    p.add_argument("--keep-band", action="store_true",
                   help="leave the video carrier's band (the dashes in the top lines) in the picture; by "
                        "default it is hidden under the line below it")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from codec import rng
    from codec.errors import InputError
    from decoder.mux import parse_size
    from decoder.pipeline import DecodeOptions, decode

    if not (args.output or args.score or args.c3d or args.json):
        raise InputError("give -o OUT.mp4 (the cued programme), or --score/--c3d/--json to only decode")
    parse_size(args.size)                       # a bad --size fails before any work
    from codec.videomark.params import CARRIER_NAMES
    carriers = tuple(dict.fromkeys(CARRIER_NAMES.get(c.strip(), c.strip()) for c in args.carriers.split(",") if c.strip()))
    if not carriers or any(c not in CARRIER_NAMES.values() for c in carriers):
        raise InputError(f"--carriers {args.carriers}: audio, band (or video) or audio,band")
    for path, what in ((args.output, "cued programme"), (args.score, "score"), (args.c3d, "C3D")):
        check_output(path, what)
    opts = DecodeOptions(key=rng.load_key(args.key), corner=args.corner, size=args.size, carriers=carriers,
                         backend=args.backend, keep_band=args.keep_band, require_mac=args.require_mac)
    bar = StageBar()
    try:
        report, score = decode(args.programme, args.output, opts, args.score, args.c3d, progress=bar)
    finally:
        bar.close()
    if args.json:
        print_json(report.to_json())
        return 0
    k = report.K.to_json()
    src = report.cuer_from                    # "P layer" or "resynthesized from the K layer"
    print(f"{args.output or args.programme}: layers {'+'.join(report.layers_seen)}, cuer "
          f"{'from the ' + src if src == 'P layer' else src}; {report.speech_keys} keys; "
          f"key layer: {k['good']} packets good, "
          f"{k['repaired']} repaired, {k['lost']} lost"
          + (f", {k['mac_rejected']} refused for want of a valid MAC" if k["mac_rejected"] else "")
          + (f", {k['out_of_bounds'] + k['undecodable']} refused by the decoder's bounds "
             f"({', '.join(f'{n} {v}' for n, v in k['rejections'].items() if n != 'MAC')})"
             if k["out_of_bounds"] + k["undecodable"] else "")
          + (f"; {len(report.gaps_ms)} stretch(es) of 2 s or more with no cues" if report.gaps_ms else "")
          + f"; {report.seconds['total']:.1f} s")
    return 0


COMMANDS = [Command(name="decode", help="draw the virtual cuer onto a marked programme",
                    description=__doc__, add_arguments=add_arguments, run=run, side="decoder")]
