"""Batch throughput on a local Dask cluster: programme hours encoded (and verified) per hour, 1 and 2 workers.

    python -m bench batch        (about 5 minutes here; CUECAST_BENCH_BATCH_COPIES=N for a longer catalogue)

A catalogue of generated programmes (16 s and 10 s of French speech over
music at 640x360, and versions of them with their sound changed: quieter and
filtered, delayed, with an echo), repeated CUECAST_BENCH_BATCH_COPIES
times (default 2), encoded with the audio carrier by ``encoder.batch`` on a
LocalCluster of 1, then 2 worker processes (one thread each), into a fresh
folder each time. Each worker is warmed up first (the encoder's modules and
models imported), so the figure is the steady state of a long batch; the
cold start is reported apart. Every output is verified by the self-check.

Writes batch_throughput.md/.csv/.json and batch_throughput.png.
"""

from __future__ import annotations

import csv
import json
import os
import tempfile
import time
from pathlib import Path


def _warm() -> bool:
    import importlib
    for m in ("codec.audiomark", "codec.probe", "codec.mediaread", "codec.mediawrite", "encoder.pipeline", "encoder.frontend", "encoder.timing",
              "encoder.mux", "encoder.batch.verify"):
        importlib.import_module(m)
    return True


def _catalogue(d: Path, copies: int) -> Path:
    import subprocess

    from codec.media import ffmpeg_exe
    from cuecast.demo import short_programme
    from cuecast.material import programmes
    built = []
    for name, seconds, lines in (("b16", 16, 3), ("b10", 10, 2)):
        programmes.PROGRAMMES[name] = short_programme(name, seconds, lines)
        try:
            built.append(programmes.build(name, d, size=(640, 360)))
        finally:
            programmes.PROGRAMMES.pop(name, None)
    rows = []
    filters = {"": None, "-quiet": "volume=-6dB,highpass=f=150", "-late": "adelay=250:all=1",
               "-echo": "aecho=0.8:0.6:40:0.25"}
    for s in built:
        for suffix, af in filters.items():
            src = s.media
            if af:
                src = d / f"{s.name}{suffix}.mp4"
                r = subprocess.run([ffmpeg_exe(), "-v", "error", "-y", "-i", str(s.media), "-map", "0",
                                    "-c:v", "copy", "-af", af, "-c:a", "aac", "-b:a", "160k", str(src)],
                                   capture_output=True, text=True, timeout=300)
                if r.returncode:
                    raise RuntimeError(r.stderr)
            for c in range(copies):
                rows.append((src, s.srt, f"{s.name}{suffix}-{c}"))
    m = d / "manifest.csv"
    with open(m, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["programme", "subtitles", "name"])
        for src, srt, name in rows:
            w.writerow([str(src), str(srt), name])
    return m


def main(results_dir: Path) -> None:
    from distributed import Client

    from encoder.batch import local_cluster, read, run_batch
    results_dir = Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    copies = int(os.environ.get("CUECAST_BENCH_BATCH_COPIES", "2"))
    rows = []
    with tempfile.TemporaryDirectory(prefix="cuecast-bench-batch-") as td:
        td = Path(td)
        entries = read(_catalogue(td, copies))
        for workers in (1, 2):
            t = time.monotonic()
            with local_cluster(workers) as cluster, Client(cluster) as client:
                client.run(_warm)
                cold = time.monotonic() - t
                s = run_batch(entries, td / f"out-{workers}", client)
            enc = [r for r in s["results"] if r["status"] == "encoded"]
            rows.append({
                "workers": workers, "programmes": s["programmes"], "encoded": s["encoded"],
                "verified": s["verified"], "failed": s["failed"],
                "programme_s": round(s["programme_hours_encoded"] * 3600, 1), "wall_s": s["wall_s"],
                "programme_hours_per_hour": s["programme_hours_per_hour"],
                "cluster_start_and_warm_up_s": round(cold, 1),
                "mean_encode_s": round(sum(r["seconds"]["encode"] for r in enc) / max(1, len(enc)), 2),
                "mean_self_check_s": round(sum(r["seconds"]["self_check"] for r in enc) / max(1, len(enc)), 2),
                "failures": [f"{r['name']}: {r['reason']}" for r in s["results"] if r["status"] == "failed"],
            })
            print(f"  {workers} worker(s): {s['encoded']}/{s['programmes']} encoded and verified in "
                  f"{s['wall_s']:.1f} s: {s['programme_hours_per_hour']} programme hours per hour", flush=True)
    base = rows[0]["programme_hours_per_hour"] or 0
    for r in rows:
        r["speed_up"] = round(r["programme_hours_per_hour"] / base, 2) if base and r["programme_hours_per_hour"] \
            else None
    cols = ["workers", "programmes", "encoded", "verified", "failed", "programme_s", "wall_s",
            "programme_hours_per_hour", "speed_up", "mean_encode_s", "mean_self_check_s",
            "cluster_start_and_warm_up_s"]
    (results_dir / "batch_throughput.json").write_text(json.dumps(rows, indent=1) + "\n")
    with open(results_dir / "batch_throughput.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([r[c] for c in cols])
    md = ["# Batch throughput (`python -m bench batch`)", "",
          f"{rows[0]['programmes']} programmes ({rows[0]['programme_s']} s of programme), audio carrier, "
          f"LocalCluster of worker processes with one thread each on this {os.cpu_count()}-core machine "
          f"(shared with other jobs); every output verified by the self-check.", "",
          "| " + " | ".join(cols) + " |", "|" + "---:|" * len(cols)]
    md += ["| " + " | ".join(str(r[c]) for c in cols) + " |" for r in rows]
    for r in rows:
        for x in r["failures"]:
            md.append(f"\nfailed with {r['workers']} worker(s): {x}")
    (results_dir / "batch_throughput.md").write_text("\n".join(md) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 3.4))
    ax.bar([str(r["workers"]) for r in rows], [r["programme_hours_per_hour"] or 0 for r in rows], color="#3465a4")
    for i, r in enumerate(rows):
        ax.text(i, (r["programme_hours_per_hour"] or 0), f"{r['programme_hours_per_hour']}", ha="center",
                va="bottom")
    ax.set_xlabel("workers (processes, 1 thread each)")
    ax.set_ylabel("programme hours per hour")
    ax.set_title("cuecast batch: encoded and verified")
    fig.tight_layout()
    fig.savefig(results_dir / "batch_throughput.png", dpi=120)
    plt.close(fig)
