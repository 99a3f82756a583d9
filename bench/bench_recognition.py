"""Benchmark of the recognizers and the analysis of cueing (paper §IV) on corpus 3.

Trains on sentences 0-67, analyses 68-237 and writes under
results_dir/recognition/: analysis.json (what `cuecast analyze --json`
prints), Tables I-III (Markdown), Figs 6-9 (PNG); copies the figures into
docs/ (docs/models.md shows them).
"""

from __future__ import annotations

import json
import pathlib
import shutil
import time

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs"


def main(results_dir: pathlib.Path) -> None:
    from codec import rng
    from codec.cuer import models, recognize, report
    out = pathlib.Path(results_dir) / "recognition"
    t0 = time.monotonic()
    M = models.load()
    _, an = recognize.run_reference(M, rng.DEFAULT_KEY, range(68), range(68, 238))
    s = recognize.summary(an)
    s["seconds"] = time.monotonic() - t0
    files = report.write(an, s, out)
    (out / "analysis.json").write_text(json.dumps(s, indent=1))
    DOCS.mkdir(exist_ok=True)
    for f in files:
        if f.suffix == ".png":
            shutil.copyfile(f, DOCS / f"recognition_{f.name}")
    print(f"shapes {100 * s['shape_accuracy']:.2f} % (paper 98.78), placements {100 * s['placement_accuracy']:.2f} % "
          f"(paper 96.76), head share {100 * s['head_share_mean']:.1f} % (paper 7.7), {s['n_targets']} targets")
    print((out / "table2_phasing.md").read_text())
