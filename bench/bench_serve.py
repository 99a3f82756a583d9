"""Soak of `cuecast serve`: a marked programme played in a loop for an hour (CUECAST_BENCH_SERVE_SECONDS,
default 3600), memory, latency, frames drawn/dropped and key windows sampled from /metrics over time.

    python -m bench serve          # CUECAST_BENCH_SERVE_SECONDS=300 for a short run
    python -m bench serve --starved       # short of CPU instead (bench/serve_starved.py)
    python -m bench serve --cpu           # the passthrough path's CPU, part by part (bench/serve_cpu.py)
    python -m bench.bench_serve compare   # the kept hours and the last run, resident memory on one plot

The daemon reads the programme as a file input with --loop (ffmpeg -re -stream_loop -1, remuxed to MPEG-TS):
every loop is a new time base for the daemon (a sender restart). Output: MPEG-TS over UDP to a loopback
port nobody reads (the encoding is done all the same), the RGBA overlay to /dev/null.

Writes serve_work/samples.jsonl as it goes (one sample a line: a run cut short keeps its curve), then
serve_soak.csv (one row per sample), serve_soak.json (summary), serve_soak.md, serve_soak.png.
Each sample also records the machine's load average and the daemon's CPU time (the machine is shared:
dropped frames are read against the load). The latency percentiles are interpolated in the daemon's
histogram buckets (25 ms wide around the 300 ms delay); the maximum is exact.
"""

from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from bench.tables import write_csv


def _port(kind=socket.SOCK_STREAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _programme(d: Path) -> tuple[Path, int]:
    from cuecast.cli import main as cli
    from cuecast.demo import short_programme
    from cuecast.material import programmes
    from codec.media import ffmpeg_exe
    programmes.PROGRAMMES["soak"] = short_programme("soak", 16, 3)
    try:
        s = programmes.build("soak", d, size=(640, 360))
    finally:
        programmes.PROGRAMMES.pop("soak", None)
    marked = d / "marked.mp4"
    assert cli(["-q", "encode", str(s.media), "--subs", str(s.srt), "-o", str(marked), "--carriers", "audio,video",
                "--video-preset", "veryfast", "--score", str(d / "sent.json")]) == 0
    ts = d / "marked.ts"                  # a head-end's picture: a key frame every second
    subprocess.run([ffmpeg_exe(), "-v", "error", "-y", "-i", str(marked), "-c:v", "libx264", "-preset", "veryfast",
                    "-crf", "18", "-g", "25", "-c:a", "copy", "-f", "mpegts", str(ts)], check=True)
    from codec.score import Score
    return ts, len(Score.load(d / "sent.json").keys)


def _metrics(port: int) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5) as r:
        text = r.read().decode()
    out: dict = {}
    for line in text.splitlines():
        if line.startswith("#") or " " not in line:
            continue
        name, v = line.rsplit(" ", 1)
        try:
            out[name] = float(v)
        except ValueError:
            pass
    return out


def _sum(m: dict, prefix: str) -> float:
    return sum(v for k, v in m.items() if k.startswith(prefix))


def _buckets(m: dict, name: str) -> list[tuple[float, float]]:
    """(upper bound, cumulative count) of a histogram, +Inf last."""
    out = []
    for k, v in m.items():
        if k.startswith(name + "_bucket{le="):
            le = k.split('le="', 1)[1].split('"', 1)[0]
            out.append((float("inf") if le == "+Inf" else float(le), v))
    return sorted(out)


def _quantile(buckets: list[tuple[float, float]], q: float, top: float) -> float | None:
    """The q-quantile, linear within the bucket it falls in (``top``: the largest value seen)."""
    if not buckets or buckets[-1][1] <= 0:
        return None
    want = q * buckets[-1][1]
    lo, below = 0.0, 0.0
    for le, c in buckets:
        if c >= want:
            hi = min(le, top) if le != float("inf") else top
            return lo + (hi - lo) * ((want - below) / (c - below) if c > below else 1.0)
        lo, below = le, c
    return top


def _cpu_s(pid: int) -> float:
    try:
        f = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _threads(pid: int) -> int | None:
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("Threads:"):
                return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return None


def _key_match(work: Path) -> dict:
    """Per loop (epoch) of the programme: keys in the event stream against the encoder's (same key, ±10 ms)."""
    import collections
    from codec.score import Score
    want = [(k.shape, k.placement, k.kind, k.placement_target_ms) for k in Score.load(work / "sent.json").keys]
    by: dict = collections.defaultdict(set)
    began: dict = {}                                 # epoch -> wall time it began
    first: dict = {}                                 # epoch -> wall time of its first K window
    for line in open(work / "events.jsonl", encoding="utf-8"):
        e = json.loads(line)
        if e.get("event") == "epoch":
            began[e["epoch"]] = e["t"]
        if e.get("event") == "window" and e["epoch"] not in first:
            first[e["epoch"]] = e["t"]
        if e.get("event") == "window":
            for k in e["keys"]:
                by[e["epoch"]].add((k["shape"], k["placement"], k["kind"], k["placement_target_ms"]))
    full = [ep for ep in sorted(by)][1:-1]           # the first and last loops are partial
    found = [sum(any(g[:3] == w[:3] and abs(g[3] - w[3]) <= 10 for g in by[ep]) for w in want) for ep in full]
    wrong = [sum(not any(g[:3] == w[:3] and abs(g[3] - w[3]) <= 10 for w in want) for g in by[ep]) for ep in full]
    import numpy as np
    delay = [first[ep] - began[ep] for ep in full if ep in first and ep in began]
    return {"loops_checked": len(full), "keys_found_min": min(found) if found else None,
            "keys_sent": len(want), "keys_wrong_total": sum(wrong),
            # every loop starts the programme afresh (a new time base): how soon its first K window is out
            "first_window_after_loop_start_s_median": round(float(np.median(delay)), 2) if delay else None,
            "first_window_after_loop_start_s_max": round(max(delay), 2) if delay else None}


def main(results_dir: Path) -> None:
    if "--starved" in sys.argv[1:] or "starved" in sys.argv[1:]:
        from bench import serve_starved
        return serve_starved.main(results_dir)
    if "--cpu" in sys.argv[1:] or "cpu" in sys.argv[1:]:
        from bench import serve_cpu
        return serve_cpu.main(results_dir)
    seconds = float(os.environ.get("CUECAST_BENCH_SERVE_SECONDS", "3600"))
    every = float(os.environ.get("CUECAST_BENCH_SERVE_EVERY", "10"))
    work = results_dir / "serve_work"
    work.mkdir(parents=True, exist_ok=True)
    ts, n_keys = _programme(work)
    http, out = _port(), _port(socket.SOCK_DGRAM)
    (work / "events.jsonl").unlink(missing_ok=True)
    log = open(work / "serve.log", "w")
    # every sample as it is taken (a run cut short still has its curve): one JSON object a line
    live = open(work / "samples.jsonl", "w", encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "cuecast", "serve", "--input", str(ts), "--loop", "--output",
                             f"udp://127.0.0.1:{out}", "--overlay", "/dev/null", "--events",
                             str(work / "events.jsonl"), "--http", f"127.0.0.1:{http}"], stderr=log)
    rows = []
    try:
        t0 = time.monotonic()
        prev = None
        while time.monotonic() - t0 < seconds + 20:
            time.sleep(every)
            if proc.poll() is not None:
                raise RuntimeError(f"the daemon exited ({proc.returncode}); see {work / 'serve.log'}")
            try:
                m = _metrics(http)
            except OSError:
                continue
            n_out = m.get("cuecast_frames_out_total", 0)
            row = {"t_s": round(time.monotonic() - t0, 1),
                   "rss_mb": round(m.get("cuecast_resident_bytes", 0) / 2 ** 20, 1),
                   "malloc_in_use_mb": round(m.get("cuecast_malloc_in_use_bytes", 0) / 2 ** 20, 1) or None,
                   "latency_ms": round(m.get("cuecast_latency_seconds", 0) * 1000),
                   "frames_out": int(n_out), "frames_late_dropped": int(m.get("cuecast_frames_late_total", 0)),
                   "overlay_rendered": int(m.get("cuecast_overlay_frames_rendered_total", 0)),
                   "overlay_dropped": int(m.get("cuecast_overlay_frames_dropped_total", 0)),
                   "k_windows": int(m.get("cuecast_key_windows_total", 0)),
                   "k_good": int(m.get('cuecast_packets_total{layer="K",outcome="good"}', 0)),
                   "k_repaired": int(m.get('cuecast_packets_total{layer="K",outcome="repaired"}', 0)),
                   "k_lost": int(m.get('cuecast_packets_total{layer="K",outcome="lost"}', 0)),
                   "restarts": int(_sum(m, "cuecast_restarts_total")),
                   "p_windows": int(m.get('cuecast_p_windows_total{outcome="decoded"}', 0)),
                   "cuer_from_p": int(m.get('cuecast_cuer_drawn_total{source="P"}', 0)),
                   "cuer_from_k": int(m.get('cuecast_cuer_drawn_total{source="K"}', 0)),
                   "latency_max_ms": round(1000 * m.get("cuecast_frame_latency_max_seconds", 0)),
                   "load1": round(os.getloadavg()[0], 2),
                   "cpu_s": round(_cpu_s(proc.pid), 1), "threads": _threads(proc.pid)}
            if prev is not None and row["frames_out"] > prev["frames_out"]:
                c = m.get("cuecast_frame_latency_seconds_count", 0) - prev["_lat_count"]
                s = m.get("cuecast_frame_latency_seconds_sum", 0) - prev["_lat_sum"]
                row["mean_latency_ms"] = round(1000 * s / c) if c else None
            for o in ("good", "repaired", "lost"):
                row[f"_p_{o}"] = m.get(f'cuecast_packets_total{{layer="P",outcome="{o}"}}', 0)
            row["_lat_count"] = m.get("cuecast_frame_latency_seconds_count", 0)
            row["_lat_sum"] = m.get("cuecast_frame_latency_seconds_sum", 0)
            row["_le1"] = m.get('cuecast_frame_latency_seconds_bucket{le="1.0"}', 0)
            row["_lat_buckets"] = _buckets(m, "cuecast_frame_latency_seconds")
            row["_clock"] = _buckets(m, "cuecast_audio_clock_error_seconds")
            rows.append(row)
            live.write(json.dumps({k: v for k, v in row.items() if not k.startswith("_")}) + "\n")
            live.flush()
            prev = row
            if time.monotonic() - t0 >= seconds:
                break
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
        live.close()
    if not rows:
        raise RuntimeError("no sample taken")
    cols = [k for k in rows[-1] if not k.startswith("_")] + ["mean_latency_ms"]
    cols = list(dict.fromkeys(cols))
    write_csv(results_dir / "serve_soak.csv", rows, cols)
    last = rows[-1]
    # after the warm-up (models, renderer, first loops): the first sample past 120 s or 10 % of the run
    warm = next((r for r in rows if r["t_s"] >= max(120.0, 0.1 * last["t_s"])), rows[len(rows) // 2])
    total = last["frames_out"] + last["frames_late_dropped"]
    import numpy as np
    after = [r for r in rows if r["t_s"] >= warm["t_s"]]

    def slope_of(key):                        # MB/h after the warm-up, least squares
        pts = [(r["t_s"], r[key]) for r in after if r.get(key)]
        return float(np.polyfit(*zip(*pts), 1)[0]) * 3600 if len(pts) >= 3 else None
    slope, used_slope = slope_of("rss_mb"), slope_of("malloc_in_use_mb")
    top = last["latency_max_ms"] / 1000
    q = {p: _quantile(last["_lat_buckets"], p, top) for p in (0.5, 0.95, 0.99)}
    clock = dict(last["_clock"])
    n_clock = clock.get(float("inf"), 0)
    summary = {
        "commit": _commit(), "seconds": last["t_s"], "samples": len(rows), "keys_per_loop": n_keys,
        "load1_mean": round(float(np.mean([r["load1"] for r in rows])), 2),
        "load1_max": round(max(r["load1"] for r in rows), 2),
        "daemon_cpu_share_of_one_core": round(last["cpu_s"] / max(1.0, last["t_s"]), 3),
        "rss_mb_first": rows[0]["rss_mb"], "rss_mb_after_warmup": warm["rss_mb"], "rss_mb_last": last["rss_mb"],
        "rss_mb_max": max(r["rss_mb"] for r in rows),
        "rss_growth_mb_per_hour_after_warmup": round((last["rss_mb"] - warm["rss_mb"]) * 3600 /
                                                     max(1.0, last["t_s"] - warm["t_s"]), 1),
        "rss_slope_mb_per_hour_after_warmup": round(slope, 2) if slope is not None else None,
        "malloc_in_use_mb_after_warmup": warm.get("malloc_in_use_mb"),
        "malloc_in_use_mb_last": last.get("malloc_in_use_mb"),
        "malloc_in_use_slope_mb_per_hour_after_warmup": round(used_slope, 2) if used_slope is not None else None,
        "warmup_s": warm["t_s"],
        "daemon_threads_first": rows[0].get("threads"), "daemon_threads_last": last.get("threads"),
        "daemon_threads_max": max((r.get("threads") or 0) for r in rows),
        "frames_out": last["frames_out"], "frames_dropped_late": last["frames_late_dropped"],
        "share_within_1s": round(last["_le1"] / last["frames_out"], 4) if last["frames_out"] else None,
        "mean_latency_ms": round(1000 * last["_lat_sum"] / last["_lat_count"]) if last["_lat_count"] else None,
        **{f"latency_p{int(p * 100)}_ms": round(1000 * v) if v is not None else None for p, v in q.items()},
        "latency_max_ms": last["latency_max_ms"],
        "overlay_rendered": last["overlay_rendered"], "overlay_dropped": last["overlay_dropped"],
        "overlay_drawn_share": round(last["overlay_rendered"] / max(1, last["overlay_rendered"] + last["overlay_dropped"]), 3),
        "k_windows": last["k_windows"], "k_good": last["k_good"], "k_repaired": last["k_repaired"],
        "k_lost": last["k_lost"], "restarts": last["restarts"], "pictures_in": total,
        "p_good": int(last.get("_p_good", 0)), "p_repaired": int(last.get("_p_repaired", 0)),
        "p_lost": int(last.get("_p_lost", 0)), "p_windows": last["p_windows"],
        "cuer_drawn_from_p": last["cuer_from_p"], "cuer_drawn_from_k": last["cuer_from_k"],
        # the audio-alone clock against the video clock, at every K window decoded with both
        "audio_clock_checks": int(n_clock),
        "audio_clock_within_20ms": round(clock.get(0.02, 0) / n_clock, 3) if n_clock else None,
        "audio_clock_within_480ms": round(clock.get(0.48, 0) / n_clock, 3) if n_clock else None,
        "audio_clock_within_1s": round(clock.get(1.0, 0) / n_clock, 3) if n_clock else None,
        "audio_clock_within_2s": round(clock.get(2.0, 0) / n_clock, 3) if n_clock else None,
    }
    summary.update(_key_match(work))
    (results_dir / "serve_soak.json").write_text(json.dumps(summary, indent=1))
    md = ["# cuecast serve soak", "", f"`python -m bench serve` (CUECAST_BENCH_SERVE_SECONDS={int(seconds)}): "
          "a 16 s marked programme (640x360, audio+video carriers, GOP 1 s) looped as a file input, "
          f"on a shared 2-core machine (load average {summary['load1_mean']} mean, {summary['load1_max']} max).", "",
          "| measure | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in summary.items()]
    (results_dir / "serve_soak.md").write_text("\n".join(md) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = [r["t_s"] / 60 for r in rows]
    fig, ax = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    ax[0].plot(t, [r["rss_mb"] for r in rows], label="resident")
    if any(r.get("malloc_in_use_mb") for r in rows):
        ax[0].plot(t, [r.get("malloc_in_use_mb") for r in rows], label="C allocator in use (every 30 s)")
    ax[0].set_ylabel("MB")
    ax[0].legend(fontsize=8)
    ax[1].plot(t, [r.get("mean_latency_ms") for r in rows], label="mean over the sample")
    ax[1].plot(t, [r["latency_ms"] for r in rows], ".", ms=3, label="last frame")
    ax[1].axhline(1000, color="r", lw=0.8)
    ax[1].set_ylabel("added latency ms")
    ax[1].legend(fontsize=8)
    ax[2].plot(t, [r["overlay_dropped"] for r in rows], label="overlay frames dropped")
    ax[2].plot(t, [r["overlay_rendered"] for r in rows], label="overlay frames drawn")
    ax[2].plot(t, [r["frames_late_dropped"] for r in rows], label="pictures dropped (late)")
    ax[2].set_ylabel("frames (cumulative)")
    ax[2].legend(fontsize=8)
    ax[3].plot(t, [r["load1"] for r in rows], label="machine load average (1 min, 2 cores)")
    cpu = [r["cpu_s"] for r in rows]
    ax[3].plot(t[1:], [(b - a) / max(1e-9, (y - x)) for a, b, x, y in
                       zip(cpu, cpu[1:], [r["t_s"] for r in rows], [r["t_s"] for r in rows[1:]])],
               label="daemon CPU (cores)")
    ax[3].set_ylabel("load")
    ax[3].set_xlabel("minutes")
    ax[3].legend(fontsize=8)
    fig.suptitle("cuecast serve: soak on a looped marked programme")
    fig.tight_layout()
    fig.savefig(results_dir / "serve_soak.png", dpi=100)
    plt.close(fig)
    compare(results_dir)
    print(json.dumps(summary))


#: the soaks kept (``serve_soak_1h_<commit>.csv``): what each commit changed for memory
KEPT = {"7bb75dc": "a thread per epoch, no arena cap, no trim",
        "f0821ed": "one audio thread, 2 arenas, trim every 30 s; the overlay muxer's index",
        "2d0c584": "the overlay muxer without its index"}


def _commit() -> str | None:
    """The checkout's commit (short), for the results to say what they measured."""
    r = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).resolve().parent,
                       capture_output=True, text=True)
    return r.stdout.strip() or None


def compare(results_dir: Path) -> Path | None:
    """Resident memory of every kept hour and of the current run, on one plot (serve_soak_compare.png).

        python -m bench.bench_serve compare
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    runs = sorted(results_dir.glob("serve_soak_1h_*.csv")) + [results_dir / "serve_soak.csv"]
    runs = [p for p in runs if p.is_file()]
    if not runs:
        return None
    fig, ax = plt.subplots(figsize=(8, 4))
    for p in runs:
        with open(p, newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get("rss_mb")]
        if p.stem == "serve_soak":               # the last run: its commit from its summary, when it says
            j = p.with_suffix(".json")
            commit = json.loads(j.read_text()).get("commit") if j.is_file() else None
            label = f"last run{f' ({commit})' if commit else ''}: {KEPT.get(commit, 'serve_soak.csv')}"
        else:
            commit = p.stem.removeprefix("serve_soak_1h_")
            label = f"{commit}: {KEPT.get(commit, '')}"
        ax.plot([float(r["t_s"]) / 60 for r in rows], [float(r["rss_mb"]) for r in rows], lw=1, label=label)
    ax.set_xlabel("minutes")
    ax.set_ylabel("resident MiB")
    ax.legend(fontsize=7)
    ax.set_title("cuecast serve soak: resident memory, commit by commit")
    fig.tight_layout()
    out = results_dir / "serve_soak_compare.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


if __name__ == "__main__":
    if sys.argv[1:] == ["compare"]:
        print(compare(Path(__file__).resolve().parent / "results"))
    elif sys.argv[1:] in (["starved"], ["cpu"]):
        main(Path(__file__).resolve().parent / "results")
    else:
        print(__doc__)
