"""Tables (Markdown) and figures (PNG) of the cueing analysis and the models (paper §III-IV).

input: recognize.Analysis / its summary, or models evaluation results;
output: files in a folder: table1_confusion.md, table2_phasing.md,
table3_dikeys.md, fig6_head_share.png, fig7_placements.png,
fig8_probabilities.png, fig9_phasing.png; and, for a comparison of
instruments (covariance pooling x competition) on the same recordings,
table2_instruments.md and fig9b_phasing_check.png.
"""

from __future__ import annotations

import pathlib

import numpy as np

from . import recognize

PLACEMENT_NAMES = ["rest", "side", "mouth", "chin", "cheek", "throat"]
PAPER_TABLE_II = {"CV": {"shape": (-191, 174, -24), "position": (-189, 218, -24)},
                  "C": {"shape": (-234, 24, -110), "position": (-386, 248, -110)},
                  "V": {"shape": (-517, 62, -177), "position": (-324, 15, -177)}}


CELLS = [(k, a, e) for k in ("CV", "C", "V") for a in ("shape", "position") for e in ("onset", "offset", "target")]


def _f1(v):
    return "—" if v is None else f"{v:.1f}"


def _signed(v):
    return "—" if v is None else f"{v:+.1f}"


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _matrix_md(m, rows, cols, corner):
    head = f"| {corner} | " + " | ".join(str(c) for c in cols) + " |"
    sep = "|---" * (len(cols) + 1) + "|"
    body = [f"| **{r}** | " + " | ".join(str(int(v)) for v in row) + " |" for r, row in zip(rows, m)]
    return "\n".join([head, sep] + body)


def tables(summary: dict) -> dict[str, str]:
    s = summary
    t1 = ["# Table I: confusion matrices at the labelled targets", "",
          f"Hand shapes: {100 * s['shape_accuracy']:.2f} % recognized (paper 98.78 %), "
          f"placements: {100 * s['placement_accuracy']:.2f} % (paper 96.76 %), {s['n_targets']} targets.", "",
          "Rows: recognized, columns: expected.", "",
          _matrix_md(s["shape_confusion"], range(9), range(9), "shape"), "",
          _matrix_md(s["placement_confusion"], range(6), range(6), "placement")]
    st = s.get("settings", {})
    t2 = ["# Table II: delays (ms) from the acoustic onset, measured / given to the cuer / paper", "",
          f"Instrument: covariance pooling {st.get('pooling', '?')}, competition {st.get('competition', '?')}. "
          f"Measured minus given within {recognize.PHASING_TOLERANCE_MS} ms in {s.get('phasing_cells_within_20ms', '?')} "
          f"of {s.get('phasing_cells', '?')} cells (largest {_f1(s.get('phasing_max_deviation_ms'))} ms).", "",
          "| kind | gesture | n | onset | offset | target | measured − given: onset, offset, target |",
          "|---|---|---|---|---|---|---|"]
    for k in ("CV", "C", "V"):
        for a in ("shape", "position"):
            m, g, p = s["phasing_ms"][k][a], s["phasing_given_ms"][k][a], PAPER_TABLE_II[k][a]
            f = lambda v: "—" if v is None else f"{v:.0f}"
            dv = s.get("phasing_deviation_ms", {}).get(k, {}).get(a, {})
            t2.append(f"| {k} | {a} | {s['phasing_counts'][k][a]} | {f(m['onset'])} / {f(g['onset'])} / {p[0]} | "
                      f"{f(m['offset'])} / {f(g['offset'])} / {p[1]} | {f(m['target'])} / {f(g['target'])} / {p[2]} | "
                      + ", ".join(_signed(dv.get(e)) for e in ("onset", "offset", "target")) + " |")
    t3 = ["# Table III: dikeys (successions of targets) in the corpus", "", "Rows: previous, columns: next.", "",
          _matrix_md(s["dikey_counts"]["shape"], range(9), range(9), "shape"), "",
          _matrix_md(s["dikey_counts"]["placement"], range(6), range(6), "placement")]
    return {"table1_confusion.md": "\n".join(t1) + "\n", "table2_phasing.md": "\n".join(t2) + "\n",
            "table3_dikeys.md": "\n".join(t3) + "\n"}


def fig6(an, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.2))
    v = 100 * np.array(an.head_shares)
    ax.hist(v, bins=np.arange(-10, 41, 2.5), color="tab:blue")
    ax.axvline(v.mean(), c="k", lw=1, label=f"mean {v.mean():.1f} %")
    ax.axvline(7.7, c="r", ls="--", lw=1, label="paper 7.7 %")
    ax.set_xlabel("share of the hand-face approach covered by the head (%)")
    ax.set_ylabel("approaches")
    ax.legend(fontsize=8)
    fig.suptitle("Fig. 6: the head moves toward the hand", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def fig7(an, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 5))
    cols = plt.cm.tab10(np.arange(6))
    for p in range(6):
        pts = np.array([t for q, t in an.tips if q == p])
        if len(pts) < 3:
            continue
        xy = pts[:, [1, 2]]           # head frame: y (left) and z (up), seen from the front
        ax.scatter(xy[:, 0], xy[:, 1], s=3, color=cols[p], alpha=0.4)
        mu, cov = xy.mean(0), np.cov(xy.T)
        w, v = np.linalg.eigh(cov)
        th = np.linspace(0, 2 * np.pi, 100)
        e = mu + (v @ (2 * np.sqrt(np.maximum(w, 0))[:, None] * np.stack([np.cos(th), np.sin(th)])) ).T
        ax.plot(e[:, 0], e[:, 1], color=cols[p], lw=1.5, label=f"{p} {PLACEMENT_NAMES[p]}")
    ax.set_xlabel("head frame y (mm, cuer's left)")
    ax.set_ylabel("head frame z (mm, up)")
    ax.set_aspect("equal")
    ax.legend(fontsize=7)
    fig.suptitle("Fig. 7: reference finger tip at the targets, 2-s.d. ellipses", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def fig8(an, path):
    plt = _plt()
    ex = an.example
    if not ex:
        return
    t = np.arange(len(ex["ps"])) * 1000 / ex["rate"]
    fig, ax = plt.subplots(2, 1, figsize=(11, 5), sharex=True)
    for a, prob, n, lab, idx in ((ax[0], ex["ps"], 9, "shape", 1), (ax[1], ex["pp"], 6, "placement", 2)):
        for c in range(n):
            a.plot(t, prob[:, c], lw=1, label=str(c))
        for tg in ex["targets"]:
            tt = tg[0] * 1000 / ex["rate"]
            a.axvline(tt, c="0.5", lw=0.6, ls=":")
            a.text(tt, 1.02, str(tg[idx]), fontsize=7, ha="center")
        a.set_ylabel(f"P({lab})")
        a.set_ylim(0, 1.12)
        a.legend(fontsize=6, ncol=9, loc="lower right")
    for sym, s0, s1 in ex["phonemes"]:
        ax[1].text((s0 + s1) / 2, -0.12, sym, fontsize=7, ha="center", transform=ax[1].get_xaxis_transform())
    ax[1].set_xlabel("time (ms); dotted: labelled targets with the expected key; bottom: phonemes")
    fig.suptitle(f"Fig. 8: shape and placement probabilities over {ex['name']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def fig9(an, path):
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), sharey=True)
    for ax, k in zip(axes, ("CV", "C", "V")):
        data, labels = [], []
        for a in ("shape", "position"):
            for e in ("onset", "target", "offset"):
                data.append(an.phasing[k][a][e] or [0.0])
                labels.append(f"{a[:3]} {e}")
        ax.boxplot(data, orientation="horizontal", showfliers=False)
        ax.set_yticks(range(1, len(labels) + 1), labels, fontsize=8)
        ax.axvline(0, c="k", lw=0.8)
        ax.set_title(f"{k} (n = {len(an.phasing[k]['shape']['onset'])})", fontsize=9)
        ax.set_xlabel("ms from the acoustic onset")
    fig.suptitle("Fig. 9: phasing of the hand gestures against the sound", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write(an, summary: dict, directory) -> list[pathlib.Path]:
    d = pathlib.Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for name, text in tables(summary).items():
        (d / name).write_text(text, encoding="utf-8")
        out.append(d / name)
    for name, fn in (("fig6_head_share.png", fig6), ("fig7_placements.png", fig7),
                     ("fig8_probabilities.png", fig8), ("fig9_phasing.png", fig9)):
        fn(an, d / name)
        if (d / name).exists():          # Fig. 8 needs an example sentence
            out.append(d / name)
    return out


def instruments_table(rows: dict[str, dict]) -> str:
    """Markdown: for each instrument (name -> its summary) the accuracies and measured minus given per cell."""
    out = ["# Table II check: measured minus given (ms), per instrument, on the same recordings", "",
           f"A cell passes within ±{recognize.PHASING_TOLERANCE_MS} ms. Covariance: per-class = one "
           "Gaussian covariance per class, pooled = one shared (tied); competition: all = the key must "
           "dominate every class, neighbours = the previous key before its target and the next one after.", "",
           "| instrument | shapes % | placements % | cells within | largest | "
           + " | ".join(f"{k} {a[:3]} {e[:3]}" for k, a, e in CELLS) + " |",
           "|---" * (5 + len(CELLS)) + "|"]
    for name, s in rows.items():
        dv = s["phasing_deviation_ms"]
        out.append(f"| {name} | {100 * s['shape_accuracy']:.2f} | {100 * s['placement_accuracy']:.2f} | "
                   f"{s['phasing_cells_within_20ms']}/{s['phasing_cells']} | {_f1(s['phasing_max_deviation_ms'])} | "
                   + " | ".join(_signed(dv[k][a][e]) for k, a, e in CELLS) + " |")
    return "\n".join(out) + "\n"


def fig9b(rows: dict[str, dict], path):
    """Measured minus given per Table II cell, one bar per instrument, with the ±20 ms band."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(12, 3.8))
    n = len(rows)
    w = 0.8 / max(n, 1)
    x = np.arange(len(CELLS))
    tol = recognize.PHASING_TOLERANCE_MS
    ax.axhspan(-tol, tol, color="0.92", zorder=0)
    for j, (name, s) in enumerate(rows.items()):
        dv = s["phasing_deviation_ms"]
        v = [dv[k][a][e] if dv[k][a][e] is not None else np.nan for k, a, e in CELLS]
        ax.bar(x + (j - (n - 1) / 2) * w, v, w, label=f"{name} ({s['phasing_cells_within_20ms']}/{s['phasing_cells']})")
    ax.axhline(0, c="k", lw=0.8)
    ax.set_xticks(x, [f"{k} {a[:3]}\n{e}" for k, a, e in CELLS], fontsize=7)
    ax.set_ylabel("measured − given (ms)")
    ax.legend(fontsize=7, ncol=2)
    fig.suptitle(f"Table II check: the phasing the recognizer measures against what the cuer was given "
                 f"(grey: ±{tol} ms)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_instruments(rows: dict[str, dict], directory) -> list[pathlib.Path]:
    d = pathlib.Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    (d / "table2_instruments.md").write_text(instruments_table(rows), encoding="utf-8")
    fig9b(rows, d / "fig9b_phasing_check.png")
    return [d / "table2_instruments.md", d / "fig9b_phasing_check.png"]
