"""Benchmark of the virtual cuer's models (paper §II-III): errors, Figs 3 and 5, contact sheet.

Writes under results_dir/models/: models_eval.json (what `cuecast models
evaluate --json` prints), per_sentence.csv, models.md (table), fig3_variance.png,
fig5_sentence_error.png, contact_sheet.png, coverage.md; and copies the three
figures into docs/ (docs/models.md shows them).
"""

from __future__ import annotations

import json
import pathlib
import shutil
import tempfile
import time

import numpy as np

from bench.tables import write_csv

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs"


def sentence_coverage() -> dict:
    """Coverage of corpus 3: phonemes, diphones, and shape/placement successions (the paper's Table III)."""
    from codec import chart
    from lab.cuer import corpus
    from codec.keys import Word, keys_for_group
    S = corpus.sentences()
    ph = set()
    di = set()
    shp = np.zeros((9, 9), int)
    plc = np.zeros((6, 6), int)
    for s in S:
        keys = [(0, 0)]
        for g in s.groups:
            ph.update(g)
            di.update(zip(g, g[1:]))
            keys += [(k.shape, k.placement) for k in keys_for_group([Word("", tuple(g))])] + [(0, 0)]
        for (a, b), (c, d) in zip(keys, keys[1:]):
            shp[a, c] += 1
            plc[b, d] += 1
    inv = set(chart.inventory())
    return {"sentences": len(S), "phonemes_covered": len(ph & inv), "phonemes_in_chart": len(inv),
            "missing_phonemes": sorted(inv - ph), "diphones": len(di),
            "shape_dikeys": shp.tolist(), "placement_dikeys": plc.tolist(),
            "missing_shape_successions": [[a, b] for a in range(1, 9) for b in range(1, 9) if shp[a, b] == 0],
            "missing_placement_successions": [[a, b] for a in range(1, 6) for b in range(1, 6) if plc[a, b] == 0]}


def transcription_check(limit: int = 238) -> dict:
    """The shipped phonemes against the encoder's text front end run again now (drift check)."""
    import re
    from lab.cuer import corpus
    try:
        from encoder.phonetize import Phonetizer
    except Exception as e:   # the front end is the encoder's; report, do not fail the benchmark
        return {"checked": 0, "error": str(e)}
    ph = Phonetizer()
    S = corpus.sentences()[:limit]
    groups = [[p.split() for p in re.split(r"[,;:]", s.text.rstrip(".!?")) if p.strip()] for s in S]
    flat = [g for gs in groups for g in gs]
    prons = iter(ph.phonetize_groups(flat))
    same = 0
    diffs = []
    for s, gs in zip(S, groups):
        now = tuple(tuple(p for w in next(prons) for p in w.phonemes) for _ in gs)
        if now == s.groups:
            same += 1
        elif len(diffs) < 10:
            diffs.append(s.text)
    return {"checked": len(S), "identical": same, "examples_differing": diffs}


def contact_sheet(path) -> None:
    """The reference cuer's markers for every hand shape (rows) at every placement (columns), seen from the front."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from codec.cuer import faceskel, handskel
    from lab.cuer import performer
    face = faceskel.forward(faceskel.NEUTRAL)
    fig, axes = plt.subplots(9, 6, figsize=(12, 17))
    names = ["rest", "side", "mouth", "chin", "cheek", "throat"]
    for s in range(9):
        for p in range(6):
            ax = axes[s, p]
            ang, palm = performer.key_pose(s, p)
            o = handskel.forward(ang, palm)
            hm, pts = o["markers"], o["points"]
            ax.scatter(face[:, 1], face[:, 2], s=4, c="tab:blue")
            for a, b in handskel.SEGMENTS:
                pa, pb = pts[handskel.POINTS.index(a)], pts[handskel.POINTS.index(b)]
                ax.plot([pa[1], pb[1]], [pa[2], pb[2]], "-", c="0.6", lw=0.8)
            ax.scatter(hm[:, 1], hm[:, 2], s=4, c="tab:red")
            ax.scatter(hm[:11, 1], hm[:11, 2], s=6, c="darkred")
            ax.set_xlim(-320, 120)
            ax.set_ylim(-420, 120) if p == 0 else ax.set_ylim(-300, 200)
            ax.set_aspect("equal")
            ax.set_xticks([]), ax.set_yticks([])
            if s == 0:
                ax.set_title(f"{p} {names[p]}", fontsize=9)
            if p == 0:
                ax.set_ylabel(f"shape {s}", fontsize=9)
    fig.suptitle("Reference cuer: 50 hand markers (red; back of hand dark) and 63 face markers (blue),\n"
                 "every hand shape at every placement, seen from the camera", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)


def fig3(res, path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for a, key, title, _n in ((ax[0], "hand_variance_explained", "hand shape (naH = 12)", 12),
                             (ax[1], "face_variance_explained", "face articulation (naF = 7)", 7)):
        v = np.array(res[key]) * 100
        a.plot(np.arange(1, len(v) + 1), v, "o-")
        a.set_xlabel("parameters kept")
        a.set_ylabel("variance of the markers explained (%)")
        a.set_title(title)
        a.set_ylim(min(30, v.min() - 5), 100)
        a.grid(alpha=0.3)
    fig.suptitle("Fig. 3: variance explained by the shape parameters (training frames, hand/head frame)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def fig5(res, path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    per = res["per_sentence"]
    x = np.arange(68, 68 + len(per))
    fig, ax = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    for a, part in ((ax[0], "hand"), (ax[1], "face")):
        m = np.array([r[f"{part}_mae_mm"] for r in per])
        sd = np.array([r[f"{part}_sd_mm"] for r in per])
        a.errorbar(x, m, yerr=sd, fmt=".", ms=3, lw=0.6)
        a.axhline(res[f"{part}_mae_mm"], c="k", lw=0.8, label=f"mean {res[f'{part}_mae_mm']:.2f} mm")
        a.axhline({"hand": 1.2, "face": 1.0}[part], c="r", ls="--", lw=0.8, label="paper")
        a.set_ylabel(f"{part} error (mm)")
        a.legend(loc="upper right", fontsize=8)
        a.grid(alpha=0.3)
    ax[1].set_xlabel("test sentence of corpus 3")
    fig.suptitle("Fig. 5: mean and s.d. of the marker error per test sentence (models trained on sentences 0-67)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(results_dir: pathlib.Path) -> None:
    from codec.cuer import models
    from lab.cuer import corpus, models as lab_models, onnx_export
    out = pathlib.Path(results_dir) / "models"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    try:
        M = models.load()
    except Exception:
        M = lab_models.train_reference()
    res = lab_models.evaluate(M, corpus.corpus3(range(68, 238)), stride=10)
    sample = corpus.corpus3_sentence(68).markers[::15]
    with tempfile.TemporaryDirectory() as td:
        onnx_export.export(M, pathlib.Path(td) / "m.onnx")
        res["onnx_max_diff_mm"] = onnx_export.max_difference_mm(M, pathlib.Path(td) / "m.onnx", M.fit(sample))
    res["seconds"] = time.monotonic() - t0
    (out / "models_eval.json").write_text(json.dumps(res, indent=1))
    write_csv(out / "per_sentence.csv", res["per_sentence"])
    cov = sentence_coverage()
    cov["transcriptions"] = transcription_check()
    (out / "coverage.json").write_text(json.dumps(cov, indent=1, ensure_ascii=False))
    lines = ["# Virtual cuer models (reference cuer, 170 test sentences)", "",
             "| figure | cuecast | paper |", "|---|---|---|",
             f"| hand mean abs. marker error (visible) | {res['hand_mae_mm']:.2f} mm | 1.2 mm |",
             f"| face mean abs. marker error (visible) | {res['face_mae_mm']:.2f} mm | 1.0 mm |",
             f"| hand, 20 % of markers hidden (at the hidden) | {res['hand_missing_mae_mm']:.2f} mm | — |",
             f"| face, 20 % of markers hidden (at the hidden) | {res['face_missing_mae_mm']:.2f} mm | — |",
             f"| raw capture error (noise) hand / face | {res['hand_raw_error_mm']:.2f} / {res['face_raw_error_mm']:.2f} mm | — |",
             f"| hand variance explained, 12 params | {100 * res['hand_variance_explained'][-1]:.1f} % | Fig. 3 |",
             f"| face variance explained, 7 params | {100 * res['face_variance_explained'][-1]:.1f} % | Fig. 3 |",
             f"| ONNX vs numpy, max | {res['onnx_max_diff_mm']:.1e} mm | — |",
             f"| frames evaluated (every {res['frame_stride']}th) | {res['n_frames']} | — |", "",
             f"Corpus 3: {cov['sentences']} sentences, {cov['phonemes_covered']}/{cov['phonemes_in_chart']} phonemes, "
             f"{cov['diphones']} distinct diphones, missing shape successions {cov['missing_shape_successions']}, "
             f"missing placement successions {cov['missing_placement_successions']}."]
    (out / "models.md").write_text("\n".join(lines) + "\n")
    fig3(res, out / "fig3_variance.png")
    fig5(res, out / "fig5_sentence_error.png")
    contact_sheet(out / "contact_sheet.png")
    DOCS.mkdir(exist_ok=True)
    for name, doc in (("fig3_variance.png", "models_fig3_variance.png"),
                      ("fig5_sentence_error.png", "models_fig5_sentence_error.png"),
                      ("contact_sheet.png", "cuer_contact_sheet.png")):
        shutil.copyfile(out / name, DOCS / doc)
    print("\n".join(lines))
