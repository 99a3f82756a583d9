"""The stream decoder fuzzed with whole streams: 20,000 cases, 0 internal errors, bounded memory and CPU.

    python -m bench fuzz                      # 20,000 cases (CUECAST_BENCH_FUZZ_CASES to change it)
    python -m bench.bench_fuzz --cases 2000   # a shorter run

Half the cases are real streams with hostile valid-CRC packets (hypothesis, ``bench.stream_fuzz.hostile_case``),
half byte mutations of them (``mutated_case``: every seed stream under every mutation in turn). Each
case goes through what ``cuecast stream unpack -o --track-out``, ``cuecast decode`` and the daemon do
with a stream (``bench.stream_fuzz.run``). Measured: internal errors (any exception but a
CuecastError, or a track longer than the programme plus the margin), CPU time per case
(``time.process_time``, the three paths together), the largest allocation of every twentieth case
(tracemalloc: Python and numpy) and the process's peak resident memory over the whole run.

Writes ``bench/results/fuzz.md`` (tables), ``fuzz.json`` (summary), ``fuzz.csv`` (per kind) and the
bytes of any case that failed under ``bench/results/fuzz_failures/`` (a .cs file: ``cuecast stream
unpack`` reads it).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import sys
import time
from collections import Counter, defaultdict

import numpy as np

from bench import stream_fuzz as F
from bench.tables import md_table, write_csv

CASES = 20_000
TRACE_EVERY = 20
BATCH = 250
#: the targets the issue sets
MAX_CPU_S = 1.0
MAX_PEAK_BYTES = 200e6


def _rss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _record(stats: dict, o: F.Outcome, data: bytes, fail_dir: pathlib.Path, n: int) -> None:
    s = stats[o.kind]
    s["cases"] += 1
    s["cpu"].append(o.cpu_s)
    if o.peak_bytes is not None:
        s["peaks"].append(o.peak_bytes)
    s["refused"] += o.refused is not None
    stats["_rejections"].update(o.rejections)
    if o.error:
        s["errors"] += 1
        fail_dir.mkdir(parents=True, exist_ok=True)
        (fail_dir / f"case{n:05d}.cs").write_bytes(data)
        stats["_failures"].append({"case": n, "seed": o.seed, "kind": o.kind, "error": o.error[:300]})


def _case(sd, kind: str, b: bytes, traced: bool) -> F.Outcome:
    """A case's outcome: its CPU time untraced; a traced case is run again under tracemalloc (which
    slows Python several times over) for its largest allocation."""
    o = F.run(sd, kind, b)
    if traced:
        o.peak_bytes = F.run(sd, kind, b, trace=True).peak_bytes
    return o


def _hostile(n: int, stats: dict, fail_dir: pathlib.Path, progress) -> None:
    """n hostile cases, by hypothesis in batches of BATCH examples, batch k seeded k (the same cases
    every run; the engine's memory of what it tried is dropped between batches)."""
    from hypothesis import HealthCheck, given, seed, settings
    from hypothesis import strategies as st
    count = [0]
    for k in range(-(-n // BATCH)):
        todo = min(BATCH, n - count[0])

        @seed(k)
        @settings(max_examples=todo, deadline=None, database=None, suppress_health_check=list(HealthCheck))
        @given(st.data())
        def one(data):
            sd, kind, b = F.hostile_case(data.draw, st)
            _record(stats, _case(sd, kind, b, count[0] % TRACE_EVERY == 0), b, fail_dir, 1_000_000 + count[0])
            count[0] += 1
            progress()
        one()


def run(cases: int, results: pathlib.Path) -> dict:
    fail_dir = results / "fuzz_failures"
    stats: dict = defaultdict(lambda: {"cases": 0, "errors": 0, "refused": 0, "cpu": [], "peaks": []})
    stats["_rejections"] = Counter()
    stats["_failures"] = []
    F.seeds()
    sd = F.seeds()[0]
    F.run(sd, "warm-up", b"".join(sd.packets))
    rss0 = _rss_bytes()
    t0, done = time.monotonic(), [0]

    def progress():
        done[0] += 1
        if done[0] % 1000 == 0:
            print(f"fuzz: {done[0]}/{cases} cases, {time.monotonic() - t0:.0f} s", flush=True)
    n_mut = cases // 2
    for n in range(n_mut):
        sd, kind, b = F.mutated_case(n)
        _record(stats, _case(sd, kind, b, n % TRACE_EVERY == 0), b, fail_dir, n)
        progress()
    _hostile(cases - n_mut, stats, fail_dir, progress)
    rej, fails = stats.pop("_rejections"), stats.pop("_failures")
    return {"stats": dict(stats), "rejections": dict(rej.most_common()), "failures": fails,
            "rss_after_warm_up_bytes": rss0, "rss_peak_bytes": _rss_bytes(), "wall_s": time.monotonic() - t0}


def _row(kind: str, s: dict) -> dict:
    cpu = np.array(s["cpu"]) if s["cpu"] else np.zeros(1)
    peaks = np.array(s["peaks"]) if s["peaks"] else np.zeros(1)
    return {"cases": s["cases"], "kind": kind, "internal errors": s["errors"], "ended in a refusal": s["refused"],
            "CPU mean ms": round(1000 * float(cpu.mean()), 1), "CPU p99 ms": round(1000 * float(np.percentile(cpu, 99)), 1),
            "CPU max ms": round(1000 * float(cpu.max()), 1), "traced": len(s["peaks"]),
            "largest allocation MB": round(float(peaks.max()) / 1e6, 2)}


def report(res: dict, results: pathlib.Path, commit: str) -> dict:
    rows = [_row(k, s) for k, s in res["stats"].items()]
    total = {"cases": sum(r["cases"] for r in rows), "internal_errors": sum(r["internal errors"] for r in rows),
             "cpu_max_s": max(r["CPU max ms"] for r in rows) / 1000,
             "largest_allocation_bytes": max(max(s["peaks"], default=0) for s in res["stats"].values()),
             "rss_peak_bytes": res["rss_peak_bytes"], "rss_after_warm_up_bytes": res["rss_after_warm_up_bytes"],
             "wall_s": round(res["wall_s"], 1), "commit": commit}
    total["targets_met"] = bool(total["internal_errors"] == 0 and total["cpu_max_s"] <= MAX_CPU_S
                                and total["rss_peak_bytes"] < MAX_PEAK_BYTES)
    rej = [{"field": k, "packets refused": v} for k, v in res["rejections"].items()]
    md = ["# The stream decoder, fuzzed with whole streams (`python -m bench fuzz`)", "",
          f"{total['cases']} cases from {len(F.seeds())} real streams ({', '.join(s.name for s in F.seeds())}), "
          f"through `stream unpack -o --track-out`, `decode` and the daemon's paths; commit {commit}.", "",
          f"- internal errors: **{total['internal_errors']}**",
          f"- CPU per case (three paths): at most **{total['cpu_max_s']:.3f} s** (target ≤ {MAX_CPU_S} s)",
          f"- peak resident memory of the whole run: **{total['rss_peak_bytes'] / 1e6:.0f} MB** "
          f"({total['rss_after_warm_up_bytes'] / 1e6:.0f} MB after the warm-up; target < 200 MB); largest "
          f"allocation of a traced case {total['largest_allocation_bytes'] / 1e6:.2f} MB",
          f"- wall clock {total['wall_s']:.0f} s", "", md_table(rows), "",
          "Packets refused after their CRC passed, by the field that refused them (`docs/stream.md`, "
          "Decoder bounds):", "", md_table(rej) if rej else "(none)", ""]
    if res["failures"]:
        md += ["Failures (bytes in `fuzz_failures/`):", "", md_table(res["failures"][:50]), ""]
    (results / "fuzz.md").write_text("\n".join(md), "utf-8")
    write_csv(results / "fuzz.csv", rows)
    (results / "fuzz.json").write_text(json.dumps({"summary": total, "by_kind": rows, "rejections": rej,
                                                   "failures": res["failures"]}, indent=1), "utf-8")
    print("\n".join(md[:8]))
    return total


def _commit() -> str:
    import subprocess
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=pathlib.Path(__file__).parent, timeout=10).stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def main(results_dir: pathlib.Path, cases: int | None = None) -> None:
    results = pathlib.Path(results_dir)
    results.mkdir(parents=True, exist_ok=True)
    cases = cases or int(os.environ.get("CUECAST_BENCH_FUZZ_CASES", CASES))
    report(run(cases, results), results, _commit())


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=None, help=f"cases to run (default {CASES})")
    a = ap.parse_args()
    main(pathlib.Path(__file__).resolve().parent / "results", a.cases)
    sys.exit(0)
