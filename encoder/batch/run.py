"""The batch on a Dask cluster: one task per programme, results as they come, a summary.

    run_batch(entries, out_dir, client, key_file=None, retries=2, progress=None) -> summary dict
    local_cluster(workers) -> a LocalCluster on this machine (processes, loopback only)
    write_summary(summary, out_dir) -> (batch-summary.json, batch-summary.md)

input:  manifest entries, the output folder (shared storage on a real
        cluster: every worker sees the same paths), a ``distributed.Client``;
output: every programme encoded and verified, or skipped (done and verified
        before), or failed with its reason — a failure never stops the
        batch; the summary: per programme status, worker, seconds, figures,
        and for the batch the wall time and the throughput in programme hours
        per hour.

Graph: a flat one — one independent task per programme
(``encoder.batch.task.encode_entry``), submitted with ``retries`` (an
exception other than a ``CuecastError`` is retried; a worker that dies under
a task has it rescheduled by the scheduler, up to its
``distributed.scheduler.allowed-failures``). The tasks run longest first, so
that a long programme does not start last. Once every task has ended, the
part files of tasks killed half-way are removed (so: one batch at a time per
output folder).

Programmes are not split into segments: see ``docs/batch.md`` (Splitting) —
the carriers' placement and the audio re-encoding are whole-track operations,
and a catalogue gives the cluster one task per programme to spread anyway.
"""

from __future__ import annotations

import json
import logging
import os
import time
import uuid
from pathlib import Path
from typing import Callable, Sequence

from .manifest import Entry
from .record import write_atomic
from .task import encode_entry

SUMMARY_JSON = "batch-summary.json"
SUMMARY_MD = "batch-summary.md"


def local_cluster(workers: int = 2, threads_per_worker: int = 1, memory_limit: str | int = "auto"):
    """Worker processes on this machine, everything listening on 127.0.0.1 only (scheduler, nannies,
    workers, and the scheduler's HTTP server), on ports the system picks, no dashboard.

    The scheduler starts its HTTP server (health, metrics) even without the dashboard, on
    127.0.0.1:8787 when given no address: a second batch on the machine would collide there."""
    from distributed import LocalCluster
    return LocalCluster(n_workers=workers, threads_per_worker=threads_per_worker, processes=True,
                        host="127.0.0.1", scheduler_port=0, dashboard_address="127.0.0.1:0",
                        worker_dashboard_address=None, scheduler_kwargs={"dashboard": False},
                        memory_limit=memory_limit, silence_logs=logging.ERROR)


def _size(e: Entry) -> int:
    try:
        return os.stat(e.programme).st_size
    except OSError:
        return 0


def remove_parts(out: Path) -> list[Path]:
    """Remove the part files a task killed half-way left beside OUT (run once every task has ended)."""
    gone = []
    for p in out.parent.glob(f".{out.stem}.*.part{out.suffix}*"):
        try:
            p.unlink()
            gone.append(p)
        except FileNotFoundError:
            pass
    return gone


def run_batch(entries: Sequence[Entry], out_dir: str | os.PathLike, client, key_file: str | None = None,
              retries: int = 2, progress: Callable[[int, int, dict], None] | None = None) -> dict:
    """Encode ENTRIES on CLIENT's cluster into OUT_DIR; returns the summary (see the module's docstring).

    ``progress(done, total, result)`` is called as each programme ends."""
    from distributed import as_completed
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    started = time.time()
    order = sorted(entries, key=_size, reverse=True)           # longest first
    run = uuid.uuid4().hex[:8]
    futs = {}
    for e in order:
        f = client.submit(encode_entry, e.to_json(), str(out_dir), key_file, key=f"cuecast-{e.name}-{run}",
                          retries=retries, pure=False)
        futs[f] = e
    results: dict[str, dict] = {}
    for f in as_completed(list(futs)):
        e = futs[f]
        if f.status == "finished":
            r = f.result()
        else:
            try:
                ex = f.exception()
                reason = f"{type(ex).__name__}: {ex}"
            except Exception as err:                      # cancelled, or the cluster went away
                reason = f"{type(err).__name__}: {err}"
            r = {"name": e.name, "line": e.line, "programme": e.programme, "output": e.output,
                 "status": "failed", "reason": reason, "error": "task", "seconds": {}}
        results[e.name] = r
        f.release()
        if progress:
            progress(len(results), len(futs), r)
    wall = time.monotonic() - t0
    for e in entries:
        remove_parts(out_dir / e.output)
    rows = [results[e.name] for e in entries]
    return summarize(rows, wall, started, workers=len(client.scheduler_info().get("workers", {})),
                     out_dir=out_dir)


def summarize(rows: list[dict], wall_s: float, started: float, workers: int, out_dir: Path) -> dict:
    enc = [r for r in rows if r["status"] == "encoded"]
    prog_ms = sum((r.get("figures") or {}).get("duration_ms", 0) for r in enc)
    return {
        "output_folder": str(out_dir), "started": started, "wall_s": round(wall_s, 3), "workers": workers,
        "programmes": len(rows),
        "encoded": len(enc), "skipped": sum(r["status"] == "skipped" for r in rows),
        "failed": sum(r["status"] == "failed" for r in rows),
        "verified": sum(bool((r.get("verified") or {}).get("ok")) for r in rows if r["status"] != "failed"),
        "programme_hours_encoded": round(prog_ms / 3.6e6, 5),
        # programme hours per hour of wall time, for what this run encoded (skipped ones cost only a check)
        "programme_hours_per_hour": round(prog_ms / 1000 / wall_s, 3) if wall_s > 0 and enc else None,
        "results": rows,
    }


def _md(s: dict) -> str:
    L = ["# cuecast batch", "",
         f"{s['programmes']} programmes: {s['encoded']} encoded, {s['skipped']} skipped (done and verified), "
         f"{s['failed']} failed; {s['workers']} workers, {s['wall_s']:.1f} s"
         + (f", {s['programme_hours_per_hour']:.2f} programme hours per hour" if s["programme_hours_per_hour"]
            else "") + ".", "",
         "| line | programme | status | worker | programme s | encode s | self-check s | keys back | worst ms | reason |",
         "|---:|---|---|---|---:|---:|---:|---|---:|---|"]
    for r in s["results"]:
        fg, v, sec = r.get("figures") or {}, r.get("verified") or {}, r.get("seconds") or {}
        keys = f"{v.get('keys_matching', '')}/{v.get('keys_sent', '')}" if v else ""
        reason = str(r.get("reason", "")).replace("|", "\\|").replace("\n", " ")
        L.append(f"| {r.get('line', '')} | {r['name']} | {r['status']} | {r.get('worker', '')} | "
                 f"{fg.get('duration_ms', 0) / 1000:.1f} | {sec.get('encode', '')} | {sec.get('self_check', '')} | "
                 f"{keys} | {v.get('worst_time_error_ms', '')} | {reason} |")
    return "\n".join(L) + "\n"


def write_summary(summary: dict, out_dir: str | os.PathLike) -> tuple[Path, Path]:
    out_dir = Path(out_dir)
    j, m = out_dir / SUMMARY_JSON, out_dir / SUMMARY_MD
    write_atomic(j, json.dumps(summary, ensure_ascii=False, indent=1) + "\n")
    write_atomic(m, _md(summary))
    return j, m
