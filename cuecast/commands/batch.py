"""`cuecast batch`: encode a catalogue of programmes on a Dask cluster.

    cuecast batch MANIFEST [--scheduler tcp://HOST:8786] [--workers N] [--out DIR]
                  [--key FILE] [--retries N] [--json]

MANIFEST is a CSV file (header line: programme,subtitles[,name,output,carriers,
timing,window_ms,video_preset,audio_track,subtitle_track]) or JSON lines with
the same fields; relative paths are relative to the manifest's folder. Every
programme is encoded, read back and verified (the keys that come out of the
file are the keys that were sent), then written under --out with a sidecar
record (NAME.cs.mp4.cuecast.json); a rerun skips what is done and verified.
A programme that fails is reported with its reason and never stops the batch.
Without --scheduler the batch runs on a local cluster of --workers processes
(loopback only). Writes batch-summary.json and batch-summary.md into --out.
Exit status 0 when every programme is encoded or skipped, 1 when some failed.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from cuecast.cli import Command
from cuecast.cliutil import Progress, add_json, print_json


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("manifest", metavar="MANIFEST", help="the programmes to encode (CSV or JSON lines)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786",
                   help="a running Dask scheduler (default: a local cluster on this machine)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local cluster: worker processes (default: the machine's cores)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: cued/ next to the manifest); on a "
                   "real cluster a folder every worker sees at the same path")
    p.add_argument("--key", metavar="FILE", help="the broadcaster's key file, read by each worker "
                   "(default: the public test key)")
    p.add_argument("--retries", type=int, default=2, metavar="N",
                   help="retries of a programme whose task raised (default 2)")
    add_json(p)


def run(args: argparse.Namespace) -> int:
    from codec import rng
    from codec.errors import InputError
    from encoder.batch import local_cluster, read, run_batch, write_summary

    entries = read(args.manifest)
    out = Path(args.out) if args.out else Path(args.manifest).resolve().parent / "cued"
    key_file = str(Path(args.key).resolve()) if args.key else None
    rng.load_key(key_file)                            # a bad key file fails here, before any work
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise InputError("--workers must be 1..256")
    if args.retries < 0:
        raise InputError("--retries must be 0 or more")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{out}: cannot make the output folder ({e.strerror})") from None
    import logging
    from distributed import Client
    logging.getLogger("distributed").setLevel(logging.INFO if getattr(args, "verbose", 0) else logging.WARNING)
    cluster = None
    try:
        if args.scheduler:
            try:
                client = Client(args.scheduler, timeout="20s")
            except (OSError, TimeoutError) as e:
                raise InputError(f"--scheduler {args.scheduler}: cannot reach the scheduler ({e}); start it with "
                                 f"`dask scheduler` and give its address") from None
        else:
            cluster = local_cluster(args.workers or os.cpu_count() or 1)
            client = Client(cluster)
        with client, Progress(len(entries), "batch") as bar:
            def progress(done, total, r):
                bar.update(1)
                if r["status"] == "failed" and not args.json:
                    print(f"\n{r['name']} (line {r['line']}): failed: {r['reason']}", file=sys.stderr)
            summary = run_batch(entries, out, client, key_file, args.retries, progress)
    finally:
        if cluster is not None:
            cluster.close()
    j, m = write_summary(summary, out)
    summary["summary_files"] = [str(j), str(m)]
    if args.json:
        print_json(summary)
    else:
        rate = summary["programme_hours_per_hour"]
        print(f"{out}: {summary['encoded']} encoded and verified, {summary['skipped']} skipped (done), "
              f"{summary['failed']} failed, of {summary['programmes']}; {summary['wall_s']:.1f} s on "
              f"{summary['workers']} workers" + (f", {rate:.2f} programme hours per hour" if rate else "")
              + f"; summary in {m}")
    return 1 if summary["failed"] else 0


COMMANDS = [Command(name="batch", help="encode a catalogue of programmes on a Dask cluster",
                    description=__doc__, add_arguments=add_arguments, run=run, side="encoder",
                    extra="batch")]
