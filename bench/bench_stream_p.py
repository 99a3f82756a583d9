"""P layer benchmark: rate-distortion of the parameter layer on synthesized and human-like motion,
with recognizer accuracy down to where recognition breaks, and coding speed.

Tracks (none of them used to train the P tables, ``lab.stream.pmeasure``):
- synthesized: the encoder's own scoring (``encoder.timing``) of generated French subtitles
  (test split of ``lab.stream.corpus``), synthesized by ``codec.synth`` at 120 Hz;
- human-like: the reference cuer's corpus-3 recordings 200 and up (markers with noise,
  occlusions and mislabelled frames) fitted by the models (``models.fit``), 120 Hz.

Distortion: mean marker error (mm, 113 markers, every frame) against the unquantized track;
rate: P payload plus the 7-byte packet header, payloads limited as the scheduler limits them.
Recognition: the codec.cuer recognizer's shape and placement at each key's target on the
markers of the decoded track.

Writes under results_dir: stream_p.md, stream_p.csv, stream_p.png.

    python -m bench stream_p                (CUECAST_BENCH_QUICK=1: a short run)
"""

from __future__ import annotations

import os
import pathlib
import tempfile
import time
import types

import numpy as np

from bench.tables import cell, md_table, write_csv
from codec.stream import player
from lab.stream import corpus
from cuecast.material.programmes import srt_time

QUICK = bool(os.environ.get("CUECAST_BENCH_QUICK"))
SYN_SECONDS = 15 if QUICK else 60
HUMAN_SENTENCES = (200, 201) if QUICK else tuple(range(200, 210))
QUALITIES = (32, 44, 54, 63) if QUICK else (24, 28, 32, 36, 40, 42, 44, 46, 48, 52, 56, 60, 63)
ROUNDING_QUALITIES = (44,) if QUICK else (36, 40, 44, 50)
#: past the coarsest step: a heavier rate-distortion search at quality 63
COARSE_LAMBDAS = (2.0,) if QUICK else (1.0, 2.0, 4.0, 10.0)
TARGET_BPS, TARGET_MM = 2000, 1.0
BREAK_POINTS = 10.0   #: recognition "breaks" this many accuracy points below the unquantized track's


def log(*a):
    print("  [stream_p]", *a, flush=True)


def subtitles(seconds: int, seed: int, path: pathlib.Path) -> None:
    """An SRT of generated French subtitles (test split): 1.5-6 s cues at 4.5-7 syllables/s, gaps."""
    rng = np.random.default_rng(seed)
    t, lines = 800, []
    for s in corpus.sentences(int(seconds / 2.2) + 10, seed, "test"):
        if t > seconds * 1000:
            break
        d = int(max(3, len(s) // 3) / rng.uniform(4.5, 7.0) * 1000)
        lines += [str(len(lines) // 4 + 1), f"{srt_time(t)} --> {srt_time(t + d)}", s, ""]
        t += d + int(rng.integers(0, 1200))
    path.write_text("\n".join(lines), encoding="utf-8")


def synthesized(models):
    """(params, keys) of the synthesizer on SYN_SECONDS of generated subtitles."""
    from codec.synth import Synthesizer
    score = None
    try:
        from encoder import timing
        with tempfile.TemporaryDirectory() as td:
            srt = pathlib.Path(td) / "p.srt"
            subtitles(SYN_SECONDS + 10, 61, srt)
            score = timing.score_subtitles(str(srt))[0]
        how = "encoder.timing on generated subtitles"
    except Exception as e:  # the encoder is another package; fall back on codec's own timing
        log(f"encoder.timing unavailable ({type(e).__name__}: {e}); lab.stream.corpus timing")
    if score is None:
        score = corpus.french_score(SYN_SECONDS + 10, seed=61, split="test")
        how = "lab.stream.corpus noisy timing"
    lim = SYN_SECONDS * 1000
    score = type(score)(timing=score.timing, duration_ms=lim, phonemes=[p for p in score.phonemes if p.end_ms < lim],
                        keys=[k for k in score.keys if max(k.shape_offset_ms, k.placement_offset_ms) < lim])
    tr = Synthesizer(models).synthesize(score, fps=120)
    return tr.params, [(0, list(tr.keys))], how


def human(models):
    """(params, [(first frame, keys)]) of fitted corpus-3 recordings."""
    from lab.cuer import corpus as ccorpus
    parts, keys, a = [], [], 0
    for i in HUMAN_SENTENCES:
        r = ccorpus.corpus3_sentence(i)
        parts.append(models.fit(r.markers))
        keys.append((a, list(r.keys)))
        a += len(parts[-1])
    return np.vstack(parts), keys


def accuracy(models, rec, params, keysets) -> tuple[float, float]:
    """Shape and placement recognized at the key targets (%), over the recordings of a track."""
    from lab.synth import evaluate as sev
    mk = player.markers(models, params)
    bounds = [a for a, _ in keysets[1:]] + [len(params)]
    ok_s = ok_p = n = 0
    for (a, ks), b in zip(keysets, bounds):
        intended, found, _, _ = sev.recognize_keys(types.SimpleNamespace(fps=120, keys=ks), mk[a:b], rec)
        ok_s += sum(x[0] == y[0] for x, y in zip(intended, found))
        ok_p += sum(x[1] == y[1] for x, y in zip(intended, found))
        n += len(intended)
    return 100.0 * ok_s / max(1, n), 100.0 * ok_p / max(1, n)


def point(models, rec, name, x, keysets, cfg, dist_frames) -> dict:
    from codec.stream import packet
    from codec.stream.scheduler import MAX_P_PAYLOAD
    t0 = time.process_time()
    enc = player.encode_track(x, cfg, MAX_P_PAYLOAD)
    t1 = time.process_time()
    dec = player.decode_track(enc, len(x))
    t2 = time.process_time()
    e = dist_frames(x, dec)
    sa, pa = accuracy(models, rec, dec, keysets) if rec is not None else ("", "")
    secs = len(x) / cfg.fps
    return {"track": name, "quality": cfg.quality, "step_mm": player.step_mm(cfg.quality),
            "search_lambda": cfg.rdo_lambda,
            "p_bits_per_s": player.rate_bps([p for _, p in enc], len(x), cfg.fps, packet.OVERHEAD),
            "mean_marker_error_mm": float(e.mean()), "p95_frame_error_mm": float(np.percentile(e, 95)),
            "shape_acc": sa, "placement_acc": pa, "windows": len(enc),
            "max_payload_bytes": max(len(p) for _, p in enc),
            "encode_x_realtime": secs / max(1e-9, t1 - t0), "decode_x_realtime": secs / max(1e-9, t2 - t1)}


def _cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 10 else f"{v:.0f}"
    return cell(v)


def breaking_point(rows: list[dict], base: dict) -> str:
    """The highest-rate point whose shape or placement accuracy is BREAK_POINTS below the
    unquantized track's (rows in decreasing rate), and the last point before it."""
    if base.get("shape_acc", "") == "":
        return "no recognizer"
    prev = None
    for r in sorted(rows, key=lambda r: -r["p_bits_per_s"]):
        if (r["shape_acc"] < base["shape_acc"] - BREAK_POINTS
                or r["placement_acc"] < base["placement_acc"] - BREAK_POINTS):
            keep = (f"; it holds down to {prev['p_bits_per_s']:.0f} bit/s ({prev['mean_marker_error_mm']:.2f} mm, "
                    f"shapes {prev['shape_acc']:.0f} %, placements {prev['placement_acc']:.0f} %)") if prev else ""
            return (f"breaks at {r['p_bits_per_s']:.0f} bit/s ({r['mean_marker_error_mm']:.2f} mm: shapes "
                    f"{r['shape_acc']:.0f} %, placements {r['placement_acc']:.0f} %)" + keep)
        prev = r
    return f"does not break down to {prev['p_bits_per_s']:.0f} bit/s ({prev['mean_marker_error_mm']:.2f} mm)"


def main(results_dir: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from codec.cuer import models as cmodels
    from lab.synth import evaluate as sev

    results_dir = pathlib.Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    m = cmodels.load()

    def dist_frames(ref, dec):
        return np.linalg.norm(player.markers(m, ref) - player.markers(m, dec), axis=2).mean(axis=1)

    t0 = time.monotonic()
    sx, skeys, how = synthesized(m)
    hx, hkeys = human(m)
    log(f"material: {len(sx)} synthesized and {len(hx)} fitted frames in {time.monotonic() - t0:.0f} s")
    try:
        rec = sev.recognizer()
    except Exception as e:
        log(f"no recognizer ({type(e).__name__}: {e})")
        rec = None
    tracks = (("synthesized", sx, skeys, 0), ("fitted motion capture", hx, hkeys, 1))
    rows, bases = [], {}
    for name, x, ks, src in tracks:
        sa, pa = accuracy(m, rec, x, ks) if rec is not None else ("", "")
        bases[name] = {"track": name, "quality": "unquantized", "p_bits_per_s": 0.0, "mean_marker_error_mm": 0.0,
                       "shape_acc": sa, "placement_acc": pa}
        cfgs = [player.PConfig(quality=q, source=src) for q in QUALITIES]
        cfgs += [player.PConfig(quality=63, source=src, rdo_lambda=lam) for lam in COARSE_LAMBDAS]
        cfgs += [player.PConfig(quality=q, source=src, rdo_lambda=0.0, deadzone=0.5) for q in ROUNDING_QUALITIES]
        for cfg in cfgs:
            r = point(m, rec, name, x, ks, cfg, dist_frames)
            rows.append(r)
            log(f"{name} q {cfg.quality} lambda {cfg.rdo_lambda}: {r['p_bits_per_s']:.0f} bit/s, "
                f"{r['mean_marker_error_mm']:.3f} mm, shapes {r['shape_acc']}, placements {r['placement_acc']}")
    write_csv(results_dir / "stream_p.csv", rows)

    # --- plot
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    colors = {"synthesized": "C0", "fitted motion capture": "C3"}
    for name, *_ in tracks:
        srch = sorted((r for r in rows if r["track"] == name and r["search_lambda"] > 0), key=lambda r: r["p_bits_per_s"])
        rnd = sorted((r for r in rows if r["track"] == name and r["search_lambda"] == 0), key=lambda r: r["p_bits_per_s"])
        c = colors[name]
        ax.plot([r["p_bits_per_s"] for r in srch], [r["mean_marker_error_mm"] for r in srch], "o-", ms=3, color=c,
                label=f"{name}")
        ax.plot([r["p_bits_per_s"] for r in rnd], [r["mean_marker_error_mm"] for r in rnd], "x:", ms=4, color=c,
                label=f"{name}, plain rounding")
        d = [r for r in srch if r["quality"] == player.DEFAULT_QUALITY and r["search_lambda"] == player.DEFAULT_LAMBDA]
        if d:
            ax.plot([d[0]["p_bits_per_s"]], [d[0]["mean_marker_error_mm"]], "*", ms=12, color=c)
        if rec is not None:
            ax2.plot([r["p_bits_per_s"] for r in srch], [r["shape_acc"] for r in srch], "o-", ms=3, color=c,
                     label=f"{name}: shapes")
            ax2.plot([r["p_bits_per_s"] for r in srch], [r["placement_acc"] for r in srch], "s--", ms=3, color=c,
                     alpha=0.6, label=f"{name}: placements")
            ax2.axhline(bases[name]["shape_acc"], color=c, lw=0.6)
            ax2.axhline(bases[name]["placement_acc"], color=c, lw=0.6, ls="--")
    for a_ in (ax, ax2):
        a_.axvline(TARGET_BPS, color="k", lw=0.8, ls="--")
        a_.set_xscale("log")
        a_.set_xlabel("P layer bit/s (payload + packet header)")
    ax.axhline(TARGET_MM, color="k", lw=0.8, ls="--")
    ax.set_yscale("log")
    ax.set_ylabel("mean marker error against the unquantized track (mm)")
    ax.set_title("P layer rate-distortion (star: default)")
    ax.legend(fontsize=7)
    ax2.set_ylabel("recognized at the key targets (%)")
    ax2.set_title("recognition on the decoded track (lines: unquantized)")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(results_dir / "stream_p.png", dpi=120)
    plt.close(fig)

    # --- tables
    cols = ["track", "quality", "step_mm", "search_lambda", "p_bits_per_s", "mean_marker_error_mm",
            "p95_frame_error_mm", "shape_acc", "placement_acc", "windows", "max_payload_bytes"]
    md = ["# P layer rate-distortion", "",
          f"`python -m bench stream_p` ({'quick run' if QUICK else 'full run'}). Tracks: synthesized "
          f"({len(sx) / 120:.0f} s, {how}, codec.synth at 120 Hz) and human-like motion (corpus-3 sentences "
          f"{HUMAN_SENTENCES[0]}-{HUMAN_SENTENCES[-1]} of the reference cuer, {len(hx) / 120:.0f} s, fitted by the "
          "models). Rate: P payload + 7-byte packet header (FEC parity and MAC not included). Distortion: mean "
          "marker error (113 markers, every frame) against the unquantized track; p95: 95th percentile of the "
          "frames' mean error. Recognition: the codec.cuer recognizer at each key's target on the decoded "
          "markers. Coder: P payload format 2 (marker-whitened rotation, DCT per 96-frame window, "
          "rate-distortion search, context-coded coefficients).", ""]
    md += ["## Default operating point", ""]
    defaults = [r for r in rows if r["quality"] == player.DEFAULT_QUALITY and r["search_lambda"] == player.DEFAULT_LAMBDA]
    md.append(md_table(defaults, cols + ["encode_x_realtime", "decode_x_realtime"], fmt=_cell))
    ok = all(r["p_bits_per_s"] <= TARGET_BPS and r["mean_marker_error_mm"] <= TARGET_MM for r in defaults)
    md += ["", f"Target (at most {TARGET_BPS} bit/s at at most {TARGET_MM} mm on both tracks): "
           f"{'met' if ok else 'NOT met'} (quality {player.DEFAULT_QUALITY}, step "
           f"{player.step_mm(player.DEFAULT_QUALITY):.2f} mm, search lambda {player.DEFAULT_LAMBDA}).", ""]
    md += ["## Recognition", ""]
    for name, *_ in tracks:
        b = bases[name]
        md.append(f"- {name}: unquantized shapes {b['shape_acc'] if b['shape_acc'] == '' else round(b['shape_acc'], 1)} %, "
                  f"placements {b['placement_acc'] if b['placement_acc'] == '' else round(b['placement_acc'], 1)} %; "
                  f"recognition ({BREAK_POINTS:.0f} points below) "
                  + breaking_point([r for r in rows if r["track"] == name and r["search_lambda"] > 0], b) + ".")
    md += ["", "## Every point", ""]
    md.append(md_table(list(bases.values()) + rows, cols, fmt=_cell))
    md += ["", "Every point: `stream_p.csv`; plot: `stream_p.png`.", ""]
    (results_dir / "stream_p.md").write_text("\n".join(md) + "\n", encoding="utf-8")
    log(f"wrote {results_dir / 'stream_p.md'}")


if __name__ == "__main__":
    main(pathlib.Path(__file__).resolve().parent / "results")
