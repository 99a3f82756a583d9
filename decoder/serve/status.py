"""Status, metrics and logs: what the box tells its operator.

- ``Metrics``: the Prometheus series (``prometheus_client``, one registry per daemon).
- ``StatusServer``: GET /health (JSON; HTTP 200 when cueing or legitimately idle, 503 when the
  input is lost) and GET /metrics (Prometheus text format). Read-only: every other method or
  path is refused; it binds to 127.0.0.1 unless the config says otherwise.
- ``JsonFormatter``: one JSON object per log line.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from codec.errors import InputError


class Metrics:
    def __init__(self):
        from prometheus_client import CollectorRegistry
        r = self.registry = CollectorRegistry()
        self._stream_series(r)
        self._picture_series(r)
        self._input_series(r)
        self._process_series(r)
        self.t0 = time.monotonic()
        self.on_scrape = None               # the engine's: the input's counters, the recent latencies
        for x in ("socket", "queue"):
            self.in_dropped_dgrams.labels(x)
        self.in_dropped_bytes.labels("queue")
        for x in ("reuse", "cuer_rate", "passthrough"):
            self.degraded.labels(x)

    def _stream_series(self, r) -> None:
        """The series of the cue stream: packets, MAC groups, carrier frames, sync."""
        from prometheus_client import Counter, Gauge
        self.packets = Counter("cuecast_packets", "cue stream data packets by layer (K, P) and outcome "
                               "(good, repaired, lost)", ["layer", "outcome"], registry=r)
        self.mac_groups = Counter("cuecast_mac_groups", "cue stream packet groups whose MAC was checked with the "
                                  "daemon's key, by layer and outcome (verified, failed: packets not from "
                                  "this key's broadcaster; counted apart from losses)", ["layer", "outcome"],
                                  registry=r)
        self.carrier_frames = Counter("cuecast_carrier_frames", "carrier frames that checked", ["carrier"],
                                      registry=r)
        self.damaged = Counter("cuecast_damaged_runs", "byte runs between packets that did not parse",
                               ["carrier"], registry=r)
        self.sync = Gauge("cuecast_sync", "1 in the state named by the label", ["state"], registry=r)

    def _picture_series(self, r) -> None:
        """The series of the pictures: latency, in and out, degraded, drawn, dropped."""
        from prometheus_client import Counter, Gauge, Histogram
        self.latency = Gauge("cuecast_latency_seconds", "latency of the last picture written (its datagram's "
                             "arrival -> the output's write)", registry=r)
        self.latency_recent = Gauge("cuecast_latency_recent_seconds", "latency (arrival -> write) of the "
                                    "pictures written in the last 30 s: p50, p95 and max (quantile 1)",
                                    ["quantile"], registry=r)
        self.latency_h = Histogram("cuecast_frame_latency_seconds", "latency per picture written (arrival -> "
                                   "write)",
                                   buckets=(.1, .2, .3, .325, .35, .375, .4, .45, .5, .6, .7, .8, .9, 1.0, 1.5,
                                            2, 3, 5), registry=r)
        self.latency_max = Gauge("cuecast_frame_latency_max_seconds", "largest latency (arrival -> write) of a "
                                 "picture written since start", registry=r)
        self.frames_in = Counter("cuecast_frames_in", "programme pictures received (video packets demuxed)",
                                 registry=r)
        self.frames_out = Counter("cuecast_frames_out", "programme pictures written (cued or passed through)",
                                  registry=r)
        self.undecodable = Counter("cuecast_frames_undecodable", "pictures of a cued GOP the decoder refused "
                                   "(damaged input)", registry=r)
        self.degraded = Counter("cuecast_degraded_pictures", "programme pictures written degraded, by step: "
                                "reuse (an older cuer picture), cuer_rate (the cuer drawn for 1 picture in 2-8), "
                                "passthrough (passed through uncued)", ["step"], registry=r)
        self.degradation = Gauge("cuecast_degradation_step", "the ladder now: 0 all cued, 1 cuer reused, "
                                 "2 cuer rate lowered, 3 passthrough", registry=r)
        self.degradation_changes = Counter("cuecast_degradation_changes", "steps taken on the ladder, by the "
                                           "step taken (cuer_rate, passthrough, retry, full)", ["to"], registry=r)
        self.gops_given_up = Counter("cuecast_cued_gops_given_up", "cued GOPs passed through instead before "
                                     "their first picture was written (the worker could not keep pace)",
                                     registry=r)
        self.carrier_skipped = Counter("cuecast_carrier_pictures_skipped", "passed-through pictures not read for "
                                       "the video carrier (in passthrough only its key frames are, for the "
                                       "clock; none when the box is behind)", registry=r)
        self.audio_blocks_dropped = Counter("cuecast_carrier_audio_blocks_dropped", "decoded audio blocks the "
                                            "audio carrier's detector had no room for", registry=r)
        self.rendered = Counter("cuecast_overlay_frames_rendered", "frames that got a freshly drawn cuer",
                                registry=r)
        self.dropped = Counter("cuecast_overlay_frames_dropped", "frames that showed an older cuer picture "
                               "(the drawing could not keep up)", registry=r)
        self.late = Counter("cuecast_frames_late", "programme pictures dropped late: only for an input that "
                            "cannot be passed through (not H.264)", registry=r)

    def _input_series(self, r) -> None:
        """The series of the input and what it decodes to: restarts, bytes, datagrams, K and P windows, clocks."""
        from prometheus_client import Counter, Gauge, Histogram
        self.restarts = Counter("cuecast_restarts", "input sessions restarted, by reason", ["reason"], registry=r)
        self.bytes_in = Gauge("cuecast_input_bytes", "bytes received on the input", registry=r)
        self.in_datagrams = Counter("cuecast_input_datagrams", "datagrams (or reads) received on the input",
                                    registry=r)
        self.in_dropped_bytes = Counter("cuecast_input_dropped_bytes", "input bytes dropped, by where (queue: "
                                        "the demuxer did not keep up)", ["where"], registry=r)
        self.in_dropped_dgrams = Counter("cuecast_input_dropped_datagrams", "input datagrams dropped, by where "
                                         "(socket: the kernel, the receive buffer full; queue)", ["where"],
                                         registry=r)
        self.in_cc_errors = Counter("cuecast_input_continuity_errors", "TS packets whose continuity counter "
                                    "skipped (packets lost before the daemon, or by it)", registry=r)
        self.windows = Counter("cuecast_key_windows", "K windows decoded", registry=r)
        self.stale_windows = Counter("cuecast_key_windows_stale", "K windows dropped: their time had passed "
                                     "when they arrived (sent late by the encoder)", registry=r)
        self.p_windows = Counter("cuecast_p_windows", "P windows received, by outcome (decoded, undecodable)",
                                 ["outcome"], registry=r)
        self.clock_check = Histogram("cuecast_audio_clock_error_seconds", "|audio-alone clock - video clock| at "
                                     "each K window decoded with both carriers (what an audio-only programme's "
                                     "clock is off by)", buckets=(.005, .01, .02, .04, .1, .25, .48, 1.0, 2.0),
                                     registry=r)
        self.cuer_from = Counter("cuecast_cuer_drawn", "cuer pictures drawn, by where their parameters came "
                                 "from (P: the P layer; K: resynthesized from the K layer)", ["source"], registry=r)

    def _process_series(self, r) -> None:
        """The series of the process: drawing time, memory, uptime, CPU."""
        from prometheus_client import Gauge
        self.render_s = Gauge("cuecast_render_seconds", "time to draw the last cuer frame", registry=r)
        self.rss = Gauge("cuecast_resident_bytes", "resident memory of the daemon", registry=r)
        self.heap_free = Gauge("cuecast_malloc_held_free_bytes", "bytes freed that the C allocator still "
                               "held, measured before its last trim (glibc only)", registry=r)
        self.heap_used = Gauge("cuecast_malloc_in_use_bytes", "bytes the C allocator has handed out and not "
                               "got back, measured before its last trim (glibc only)", registry=r)
        self.up = Gauge("cuecast_uptime_seconds", "seconds since start", registry=r)
        self.cpu = Gauge("cuecast_cpu_seconds", "CPU time (user+sys) the daemon has used since start", registry=r)
        self.thread_cpu = Gauge("cuecast_thread_cpu_seconds", "CPU time (user+sys) of each of the daemon's "
                                "threads (Linux); other: the codecs' own threads, HTTP requests, threads "
                                "that ended", ["thread"], registry=r)

    def text(self) -> bytes:
        from prometheus_client import generate_latest
        if self.on_scrape is not None:
            self.on_scrape()
        self.up.set(time.monotonic() - self.t0)
        self.rss.set(rss_bytes())
        self._cpu()
        return generate_latest(self.registry)

    def _cpu(self) -> None:
        """The process's CPU time, and each named thread's (from /proc: Linux only, else left unset)."""
        total = _cpu_of("/proc/self/stat")
        if total is None:
            return
        self.cpu.set(total)
        named = 0.0
        for t in threading.enumerate():
            if t.native_id is None or t.name.startswith("Thread-"):
                continue                             # a request's thread: in "other"
            c = _cpu_of(f"/proc/self/task/{t.native_id}/stat")
            if c is not None:
                self.thread_cpu.labels(t.name).set(c)
                named += c
        self.thread_cpu.labels("other").set(max(0.0, total - named))


def _cpu_of(path: str) -> float | None:
    """utime + stime (s) of a /proc stat file (a process, or one of its threads)."""
    try:
        with open(path) as f:
            x = f.read().rsplit(")", 1)[1].split()
        import os
        return (int(x[11]) + int(x[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def rss_bytes() -> int:
    try:
        with open("/proc/self/statm") as f:
            import os
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


class StatusServer:
    def __init__(self, address: tuple[str, int], metrics: Metrics, health):
        m, h = metrics, health

        class Handler(BaseHTTPRequestHandler):
            server_version = "cuecast-serve"

            def do_GET(self):
                path = self.path.split("?", 1)[0]
                if path == "/metrics":
                    from prometheus_client import CONTENT_TYPE_LATEST
                    self._send(200, m.text(), CONTENT_TYPE_LATEST)
                elif path in ("/health", "/healthz", "/"):
                    st = h()
                    self._send(200 if st.get("healthy") else 503,
                               json.dumps(st, indent=1).encode(), "application/json")
                else:
                    self._send(404, b"not found: GET /health or /metrics\n", "text/plain")

            def _refuse(self):
                self._send(405, b"read-only: GET /health or /metrics\n", "text/plain")

            do_POST = do_PUT = do_DELETE = do_PATCH = _refuse

            def _send(self, code, body, ctype):
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *a):
                pass

        try:
            self.httpd = ThreadingHTTPServer(address, Handler)
        except OSError as e:
            raise InputError(f"--http {address[0]}:{address[1]}: cannot listen there ({e.strerror})") from None
        self.httpd.daemon_threads = True
        self.address = self.httpd.server_address[:2]
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.2},
                                       daemon=True, name="status-http")
        self.thread.start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


class JsonFormatter(logging.Formatter):
    def format(self, r: logging.LogRecord) -> str:
        d = {"ts": round(r.created, 3), "level": r.levelname.lower(), "logger": r.name, "msg": r.getMessage()}
        extra = getattr(r, "fields", None)
        if extra:
            d.update(extra)
        if r.exc_info:
            d["exc"] = self.formatException(r.exc_info).splitlines()[-1]
        return json.dumps(d, ensure_ascii=False)


def setup_logging(level: str) -> None:
    root = logging.getLogger()
    for h in list(root.handlers):
        if getattr(h, "_cuecast_serve", False):
            root.removeHandler(h)
    h = logging.StreamHandler()
    h.setFormatter(JsonFormatter())
    h._cuecast_serve = True
    # the CLI's plain handler would print every line twice
    for other in list(root.handlers):
        root.removeHandler(other)
    root.addHandler(h)
    root.setLevel(getattr(logging, level.upper()))
    logging.getLogger("libav").setLevel(logging.ERROR)
