"""`cuecast serve`: the set-top decoder daemon.

    cuecast serve --input URL --output URL [--http 127.0.0.1:8080] [--config FILE]
                  [--overlay PATH|udp://..] [--events PATH|udp://..|-] [--key FILE]

Watches a live channel (MPEG-TS over UDP or HTTP, or a file played at real-time
pace), pulls the cue stream out of its sound and picture, and puts out the
programme with the virtual cuer composited (MPEG-TS over UDP, or an HLS folder),
the cuer alone as an RGBA stream (NUT), and a JSON-lines stream of the keys and
of its status. GET /health and /metrics (Prometheus) on 127.0.0.1. SIGTERM stops
it, SIGHUP re-reads --config. Logs are JSON lines on stderr. Details: docs/serve.md.
"""

from __future__ import annotations

import argparse

from cuecast.cli import Command


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--input", metavar="URL", help="udp://127.0.0.1:PORT, http://HOST:PORT/PATH, or a file")
    p.add_argument("--output", metavar="URL", help="udp://127.0.0.1:PORT (MPEG-TS), hls:FOLDER, or none")
    p.add_argument("--http", metavar="HOST:PORT", help="status server (default 127.0.0.1:8080; none: off)")
    p.add_argument("--config", metavar="FILE", help="JSON settings (re-read on SIGHUP); the options override it")
    p.add_argument("--overlay", metavar="PATH|URL", help="also the cuer alone, RGBA (NUT rawvideo)")
    p.add_argument("--events", metavar="PATH|URL", help="also JSON lines of keys and status (- for stdout)")
    p.add_argument("--key", metavar="FILE", help="the broadcaster's key file (default: the public test key)")
    p.add_argument("--delay-ms", type=int, help="each picture goes out this long after it is decoded (default 300)")
    p.add_argument("--loop", action="store_true", help="with a file input: play it again and again")


def run(args: argparse.Namespace) -> int:
    from decoder.serve import config as C
    from decoder.serve.daemon import serve
    ov = {"input": args.input, "output": args.output, "http": args.http, "overlay": args.overlay,
          "events": args.events, "key_file": args.key, "delay_ms": args.delay_ms,
          "loop": True if args.loop else None}
    cfg = C.load(args.config, **ov)
    return serve(cfg, args.config, ov)


COMMANDS = [Command(name="serve", help="the set-top decoder daemon: live input in, the cuer on the programme out",
                    description=__doc__, add_arguments=add_arguments, run=run, side="decoder")]
