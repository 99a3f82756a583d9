"""The service around the engine: config, signals, status server, events, logs.

    serve(cfg, config_path=None) -> int     runs until SIGTERM/SIGINT (exit 0 within 2 s)

SIGHUP re-reads ``config_path``: the live settings change at once; a changed input,
output, key or HTTP address restarts the input session (the output clock carries on).
A config file that does not load is logged and ignored (the running settings stay).
"""

from __future__ import annotations

import logging
import signal
import threading
import time

from . import config as C
from . import memory
from .engine import Engine
from .outputs import EventWriter
from .status import Metrics, StatusServer, setup_logging

log = logging.getLogger("cuecast.serve")

#: SIGTERM: the threads get this long before the process exits regardless
STOP_GRACE_S = 1.2
#: glibc malloc arenas at most (default 8 per core): each thread may get an arena of its own, which
#: glibc seldom gives back to the system; a daemon of a dozen threads running for days keeps few
ARENA_MAX = 2


def serve(cfg: C.ServeConfig, config_path=None, overrides: dict | None = None,
          ready: threading.Event | None = None) -> int:
    import os
    capped = memory.cap_arenas(ARENA_MAX)       # before the engine's threads exist
    _check_input_port(cfg)
    setup_logging(cfg.log_level)
    log.debug("malloc arenas capped at %d: %s", ARENA_MAX, capped)
    # llvmpipe's worker threads would fight the decoder and the encoder for the same cores
    os.environ.setdefault("LP_NUM_THREADS", "1")
    metrics = Metrics()
    ek, ew = C.parse_sink(cfg.events, "events")
    events = EventWriter(ek, ew)
    eng = Engine(cfg, metrics, events)
    http = None
    addr = cfg.http_address()
    if addr is not None:
        http = StatusServer(addr, metrics, eng.health)
    state = {"stop_at": None}

    def on_term(signum, _frame):
        log.info("signal %s: stopping", signal.Signals(signum).name, extra={"fields": {"event": "stop"}})
        state["stop_at"] = time.monotonic()
        eng.stop.set()

    def on_hup(_signum, _frame):
        try:
            new = C.load(config_path, **(overrides or {}))
        except Exception as e:
            log.error("reload: %s (keeping the running settings)", e)
            return
        old = eng.cfg
        eng.cfg = new
        setup_logging(new.log_level)
        restart = any(getattr(old, f) != getattr(new, f) for f in ("input", "output", "key_file", "overlay"))
        if new.key_file != old.key_file:
            from codec import rng
            eng.key = rng.load_key(new.key_file or None)
        eng.reloads += 1
        log.info("reloaded %s%s", config_path or "(no config file)", ": restarting the input" if restart else "",
                 extra={"fields": {"event": "reload"}})
        if restart:
            eng.sizes = None
            eng.reload.set()

    in_main = threading.current_thread() is threading.main_thread()
    if in_main:
        signal.signal(signal.SIGTERM, on_term)
        signal.signal(signal.SIGINT, on_term)
        signal.signal(signal.SIGHUP, on_hup)
    log.info("serving %s -> %s", cfg.input, cfg.output or "none",
             extra={"fields": {"event": "start", "http": f"{http.address[0]}:{http.address[1]}" if http else None}})
    t = threading.Thread(target=eng.run, name="engine", daemon=True)
    t.start()
    if ready is not None:
        ready.set()
    try:
        while t.is_alive():
            t.join(0.2)
            if state["stop_at"] is not None and time.monotonic() - state["stop_at"] > STOP_GRACE_S:
                log.warning("threads still busy after %.1f s; exiting anyway", STOP_GRACE_S)
                break
    finally:
        eng.stop.set()
        if http is not None:
            http.close()
        events.close()
        log.info("stopped", extra={"fields": {"event": "stopped", "health": eng.health()}})
    return 0 if not eng.errors else 1


def _check_input_port(cfg: C.ServeConfig) -> None:
    """A UDP port already taken is a one-line error before anything starts."""
    import socket
    from codec.errors import InputError
    kind, where = C.parse_input(cfg.input)
    if kind != "udp":
        return
    s = socket.socket(socket.AF_INET6 if ":" in where[0] else socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(where)
    except OSError as e:
        raise InputError(f"--input {cfg.input}: cannot listen there ({e.strerror}); "
                         f"is another program using the port?") from None
    finally:
        s.close()
