"""Benchmark of the recognizers and the analysis of cueing (paper §IV) on corpus 3.

Trains on sentences 0-67, analyses 68-237 and writes under
results_dir/recognition/: analysis.json (what `cuecast analyze --json`
prints), Tables I-III (Markdown), Figs 6-9 (PNG); copies the figures into
docs/ (docs/models.md shows them).

The check of the measuring chain (Table II, measured against what the
reference cuer was given) is run for four instruments on the same
recordings -- covariance per class or pooled, competition with every class or
with the neighbouring keys -- sharing each recording's hand-model
regularization: table2_instruments.md, instruments.json and
fig9b_phasing_check.png. The shipped instrument (pooled, neighbours) writes
everything else.
"""

from __future__ import annotations

import json
import pathlib
import shutil
import time

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs"
TRAIN = range(68)
TEST = range(68, 238)
#: name -> (covariance pooling, competition); the first is the shipped instrument
INSTRUMENTS = {"pooled, neighbours": (1.0, "neighbours"), "pooled, all": (1.0, "all"),
               "per-class, neighbours": (0.0, "neighbours"), "per-class, all (session 1)": (0.0, "all")}


def main(results_dir: pathlib.Path) -> None:
    from codec import rng
    from codec.cuer import corpus, models, recognize, report
    out = pathlib.Path(results_dir) / "recognition"
    t0 = time.monotonic()
    M = models.load()
    train = list(corpus.corpus3(TRAIN, rng.DEFAULT_KEY))
    recs = {p: recognize.train(train, M, pooling=p) for p in sorted({p for p, _ in INSTRUMENTS.values()})}
    del train
    ans = {name: recognize.Analysis() for name in INSTRUMENTS}
    for i, r in enumerate(corpus.corpus3(TEST, rng.DEFAULT_KEY)):
        shared = {}                       # one regularization of the recording for every instrument
        for name, (pool, comp) in INSTRUMENTS.items():
            recognize.analyze(recs[pool], [r], analysis=ans[name], models=M, competition=comp, regularized=shared)
        if i % 20 == 0:
            print(f"  {i}/{len(TEST)} test sentences, {time.monotonic() - t0:.0f} s", flush=True)
    rows = {name: recognize.summary(an) for name, an in ans.items()}
    main_name = next(iter(INSTRUMENTS))
    s = dict(rows[main_name])
    s["seconds"] = time.monotonic() - t0
    files = report.write(ans[main_name], s, out)
    files += report.write_instruments(rows, out)
    (out / "analysis.json").write_text(json.dumps(s, indent=1))
    (out / "instruments.json").write_text(json.dumps(
        {name: {k: v for k, v in r.items() if k not in ("shape_confusion", "placement_confusion", "dikey_counts")}
         for name, r in rows.items()}, indent=1))
    DOCS.mkdir(exist_ok=True)
    for f in files:
        if f.suffix == ".png":
            shutil.copyfile(f, DOCS / f"recognition_{f.name}")
    print(f"shapes {100 * s['shape_accuracy']:.2f} % (paper 98.78), placements {100 * s['placement_accuracy']:.2f} % "
          f"(paper 96.76), head share {100 * s['head_share_mean']:.1f} % (paper 7.7), {s['n_targets']} targets, "
          f"phasing: {s['phasing_cells_within_20ms']}/{s['phasing_cells']} cells within 20 ms of what was given "
          f"(largest {s['phasing_max_deviation_ms']:.1f} ms)")
    print((out / "table2_phasing.md").read_text())
    print((out / "table2_instruments.md").read_text())
