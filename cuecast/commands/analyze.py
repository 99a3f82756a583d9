"""`cuecast analyze`: recognize hand shapes and placements, and analyse cueing (paper §IV).

Without CORPUS: the recognizers are trained on the first 68 sentences of the
reference cuer's corpus 3 and the 170 others are analysed. With CORPUS (a
.c3d file or a folder of them, each with its labels in <name>.truth.npz):
the first 2/7 of the files (at least one) train, the rest are analysed (a
single file is used for both, and says so).

The instrument: class Gaussians with one covariance pooled over the classes,
and a gesture's extension measured against the neighbouring keys (defaults);
--covariance per-class --competition all is session 1's instrument, whose
placement onsets come out ~30 ms late (docs/models.md).
"""

from __future__ import annotations

import pathlib

from codec.errors import InputError
from cuecast.cli import Command
from cuecast.cliutil import Progress, add_json, print_json


def _args(p):
    p.add_argument("corpus", nargs="?", metavar="CORPUS", help="a .c3d file or a folder of them, with labels beside")
    p.add_argument("--report", metavar="DIR", help="write Tables I-III (Markdown) and Figs 6-9 (PNG) into DIR")
    p.add_argument("--name-map", metavar="TSV", help="marker-name map for the C3D files")
    p.add_argument("--models", metavar="NPZ", help="models that regularize the markers (default: the shipped ones)")
    p.add_argument("--stride", type=int, default=2, help="fit the hand model every N-th frame (default 2: 60 Hz)")
    p.add_argument("--count", type=int, default=170, help="test sentences of the reference corpus (default 170)")
    p.add_argument("--key", metavar="FILE", help="random key of the reference corpora (default: the public test key)")
    p.add_argument("--covariance", choices=("pooled", "per-class"), default="pooled",
                   help="class Gaussians: one covariance pooled over the classes (default) or one per class")
    from codec.cuer.recognize import COMPETITION, COMPETITIONS
    p.add_argument("--competition", choices=COMPETITIONS, default=COMPETITION,
                   help="a gesture extends while its key dominates the neighbouring keys (default) or every class")
    add_json(p)


def _run(args) -> int:
    from codec import rng
    from codec.cuer import models
    from lab.cuer import corpus, recognize, report
    m = models.load(args.models)
    key = rng.load_key(args.key)
    if args.stride < 1:
        raise InputError("--stride must be at least 1")
    note = ""
    pooling = 1.0 if args.covariance == "pooled" else 0.0
    if args.corpus:
        from cuecast.commands.models import _recordings
        path = pathlib.Path(args.corpus)
        if path.is_file():
            from codec.cuer import c3d_io
            r = c3d_io.read_recording(path, args.name_map)
            from codec.cuer.markers import MARKERS
            r.markers = c3d_io.select(r.markers, r.labels, MARKERS)
            recs = [r]
        else:
            recs = _recordings(path, args.name_map)
        recs = [r for r in recs if r.keys]
        if not recs:
            raise InputError(f"{path}: no recording has its labels (<name>.truth.npz with keys) beside it")
        n_train = max(1, round(len(recs) * 68 / 238))
        train_r, test_r = (recs, recs) if len(recs) == 1 else (recs[:n_train], recs[n_train:])
        if len(recs) == 1:
            note = "one recording: trained and analysed on the same data"
        with Progress(len(test_r), "analysing") as pr:
            rec = recognize.train(train_r, m, pooling)
            an = recognize.analyze(rec, test_r, models=m, stride=args.stride, progress=pr.update,
                                   competition=args.competition)
    else:
        test = range(68, min(68 + args.count, len(corpus.sentences())))
        with Progress(len(test), "analysing corpus 3") as pr:
            rec, an = recognize.run_reference(m, key, range(68), test, args.stride, pr.update, pooling,
                                              args.competition)
    s = recognize.summary(an)
    if note:
        s["note"] = note
    if args.report:
        s["report"] = [str(p) for p in report.write(an, s, args.report)]
    if args.json:
        print_json(s)
    else:
        print(f"shapes {100 * s['shape_accuracy']:.2f} %, placements {100 * s['placement_accuracy']:.2f} % "
              f"on {s['n_targets']} targets; head share {100 * (s['head_share_mean'] or 0):.1f} %; phasing "
              f"within {recognize.PHASING_TOLERANCE_MS} ms of what was given in {s['phasing_cells_within_20ms']} "
              f"of {s['phasing_cells']} cells")
    return 0


COMMANDS = [Command(name="analyze", help="recognize shapes and placements; the paper's analysis of cueing",
                    add_arguments=_args, run=_run, side="any", description=__doc__)]
