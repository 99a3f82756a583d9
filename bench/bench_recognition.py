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

What "given" is: the performer's placement onset is the instant its plan is
half-way (the interpolation parameter of the palm's move between the two
targets is 0.5). table2_given.md measures, on the recordings' ground truth
(evaluation only, never seen by the recognizer), when the palm and the
reference finger tip actually pass half-way (projected on the line between
their positions at the two targets, in the head frame), minus the given
onset: the arch of the path, the palm's rotation and the fingers' shape
change move the tip's half-way passage away from the plan's.
"""

from __future__ import annotations

import json
import pathlib
import shutil
import time

import numpy as np

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs"
TRAIN = range(68)
TEST = range(68, 238)
#: name -> (covariance pooling, competition); the first is the shipped instrument
INSTRUMENTS = {"pooled, neighbours": (1.0, "neighbours"), "pooled, all": (1.0, "all"),
               "per-class, neighbours": (0.0, "neighbours"), "per-class, all (session 1)": (0.0, "all")}


def _halfway_ms(x, i0, i1, rate):
    """When x (T, 3) passes half-way from x[i0] to x[i1] (projected on that line), in ms."""
    d = x[i1] - x[i0]
    u = (x[i0:i1 + 1] - x[i0]) @ d / max(float(d @ d), 1e-9)
    j = int(np.argmax(u >= 0.5))
    if j == 0:
        return i0 * 1000 / rate
    f = (0.5 - u[j - 1]) / (u[j] - u[j - 1])
    return (i0 + j - 1 + f) * 1000 / rate


def kinematic_halfway(r) -> list[tuple[str, float, float]]:
    """(kind, palm, tip): for each placement gesture Table II counts, when the palm and the reference
    finger tip pass half-way between the two targets, minus the onset the cuer was given (ms)."""
    from codec.cuer import recognize
    from lab.cuer import recognize as lab_recognize
    head = r.truth["head"].astype(float)
    world = r.truth["markers"].astype(float)
    local = lambda p: np.einsum("tji,tj->ti", head[:, :3, :3], p - head[:, :3, 3])
    palm = local(r.truth["palm"].astype(float)[:, :3, 3])
    tips = {1: local(world[:, recognize._H["index_tip"]]), 0: local(world[:, recognize._H["middle_tip"]])}
    tg = lab_recognize.target_frames(r)
    out = []
    for j, (i, s, p, k) in enumerate(tg):
        if k.kind not in ("CV", "C", "V") or k.first_phoneme < 0 or j == 0 or j + 1 >= len(tg):
            continue
        if p in (tg[j - 1][2], tg[j + 1][2]) or i - tg[j - 1][0] < 4:
            continue
        i0 = tg[j - 1][0]
        g = k.placement_onset_ms
        out.append((k.kind, _halfway_ms(palm, i0, i, r.rate_hz) - g,
                    _halfway_ms(tips[int(s in (1, 6))], i0, i, r.rate_hz) - g))
    return out


def given_table(rows) -> str:
    t = ["# What the given placement onset is: kinematic half-way passages minus the given onset (ms)", "",
         "Ground truth of the test recordings (evaluation only). Given onset = the instant the performer's "
         "plan is half-way (its palm-move parameter is 0.5).", "",
         "| kind | n | palm half-way − given (mean, median) | reference tip half-way − given (mean, median) |",
         "|---|---|---|---|"]
    for kind in ("CV", "C", "V"):
        v = np.array([(a, b) for k, a, b in rows if k == kind]).reshape(-1, 2)
        if len(v):
            t.append(f"| {kind} | {len(v)} | {v[:, 0].mean():+.1f}, {np.median(v[:, 0]):+.1f} | "
                     f"{v[:, 1].mean():+.1f}, {np.median(v[:, 1]):+.1f} |")
    return "\n".join(t) + "\n"


def main(results_dir: pathlib.Path) -> None:
    from codec import rng
    from codec.cuer import models
    from lab.cuer import corpus, recognize, report
    out = pathlib.Path(results_dir) / "recognition"
    t0 = time.monotonic()
    M = models.load()
    train = list(corpus.corpus3(TRAIN, rng.DEFAULT_KEY))
    recs = {p: recognize.train(train, M, pooling=p) for p in sorted({p for p, _ in INSTRUMENTS.values()})}
    del train
    ans = {name: recognize.Analysis() for name in INSTRUMENTS}
    halfway = []
    for i, r in enumerate(corpus.corpus3(TEST, rng.DEFAULT_KEY)):
        halfway += kinematic_halfway(r)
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
    (out / "table2_given.md").write_text(given_table(halfway), encoding="utf-8")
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
    print((out / "table2_given.md").read_text())
