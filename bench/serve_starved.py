"""The daemon short of CPU: `python -m bench serve --starved` (also `python -m bench.bench_serve starved`).

The daemon is pinned to one core (``taskset``) beside busy loops on that core
(CUECAST_BENCH_STARVED_BUSY, default 3: with the other jobs of a shared machine it gets a fraction of
that core, measured and reported), and fed a marked programme over UDP in real time (``ffmpeg -re``)
at broadcast sizes and bitrates: 720p50-less 720p25 at 3.2 Mbit/s, and 1080i25 at 8 Mbit/s (MBAFF),
GOP 1 s, audio and video carriers. The programme is sent twice with a 5 s cut between (a new sender).

Per input, the table: the daemon's CPU share; the output's end after each send's end; programme
pictures in, written, and found in the output received; the degradation counted (pictures reused,
with the cuer slowed, passed through; the ladder's changes); latency arrival -> write (p50, p95,
max of the daemon's histogram and window); the input's losses; the cut's recovery (the first K window
after the new sender's first datagram). Results: bench/results/serve_starved.{md,json}.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from bench.bench_serve import _cpu_s, _metrics, _port

#: (name, size, video bitrate, interlaced)
INPUTS = (("720p25 3.2 Mbit/s", (1280, 720), "3200k", False), ("1080i25 8 Mbit/s", (1920, 1080), "8000k", True))
SECONDS = 12


def _programme(d: Path, size, rate: str, interlaced: bool) -> Path:
    from codec.media import ffmpeg_exe
    from cuecast.cli import main as cli
    from cuecast.demo import short_programme
    from cuecast.material import programmes
    ts = d / f"in_{size[1]}.ts"
    if ts.is_file():
        return ts
    programmes.PROGRAMMES["starved"] = short_programme("starved", SECONDS, 2)
    try:
        s = programmes.build("starved", d / f"src_{size[1]}", size=size, preset="ultrafast")
    finally:
        programmes.PROGRAMMES.pop("starved", None)
    marked = d / f"marked_{size[1]}.mp4"
    assert cli(["-q", "encode", str(s.media), "--subs", str(s.srt), "-o", str(marked), "--carriers",
                "audio,video", "--video-preset", "ultrafast"]) == 0
    il = ["-flags", "+ildct+ilme", "-x264opts", "tff=1"] if interlaced else []
    subprocess.run([ffmpeg_exe(), "-v", "error", "-y", "-i", str(marked), "-c:v", "libx264", "-preset", "veryfast",
                    *il, "-b:v", rate, "-maxrate", rate, "-bufsize", rate, "-g", "25", "-c:a", "mp2", "-b:a", "192k",
                    "-f", "mpegts", str(ts)], check=True)
    return ts


class _Udp(threading.Thread):
    """A UDP endpoint noting its datagrams' times; ``to``: relay them on (the sender's side)."""

    def __init__(self, to: int | None = None):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.to, self.out = to, socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.first = self.last = None
        self.data = bytearray()
        self.stop = threading.Event()

    def run(self):
        while not self.stop.is_set():
            try:
                b = self.sock.recv(65536)
            except socket.timeout:
                continue
            if self.to:
                self.out.sendto(b, ("127.0.0.1", self.to))
            else:
                self.data += b
            self.last = time.time()
            self.first = self.first or self.last


def _send(ts: Path, port: int) -> None:
    from codec.media import ffmpeg_exe
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-v", "error", "-nostdin", "-re", "-i", str(ts), "-c", "copy",
                    "-f", "mpegts", f"udp://127.0.0.1:{port}?pkt_size=1316"], check=True, timeout=120)


def _pictures(data: bytes, path: Path) -> int:
    import av
    path.write_bytes(data)
    try:
        with av.open(str(path)) as c:
            return sum(1 for _ in c.decode(video=0))
    except Exception:
        return 0


def _health(port: int) -> dict:
    import urllib.request
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=3) as r:
            return json.loads(r.read())
    except Exception as e:                        # 503 carries the same JSON
        try:
            return json.loads(e.read())
        except Exception:
            return {}


def run_one(name: str, ts: Path, work: Path, busy: int, core: int) -> dict:
    pin, http = _port(socket.SOCK_DGRAM), _port()
    rec, ev = _Udp(), work / f"events_{ts.stem}.jsonl"
    rec.start()
    ev.unlink(missing_ok=True)
    pin_cmd = ["taskset", "-c", str(core)]
    loops = [subprocess.Popen(pin_cmd + [sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
    log = open(work / f"serve_{ts.stem}.log", "w")
    proc = subprocess.Popen(pin_cmd + [sys.executable, "-m", "cuecast", "serve", "--input", f"udp://127.0.0.1:{pin}",
                                       "--output", f"udp://127.0.0.1:{rec.port}", "--events", str(ev),
                                       "--http", f"127.0.0.1:{http}"], stderr=log)
    relay = _Udp(to=pin)
    relay.start()
    said: list = []
    try:
        t0 = time.monotonic()
        while not _health(http).get("ready") and time.monotonic() - t0 < 180:
            time.sleep(0.5)
        cpu0, w0 = _cpu_s(proc.pid), time.monotonic()
        ends, firsts = [], []
        for k in range(2):
            relay.first = None
            sender = threading.Thread(target=_send, args=(ts, relay.port))
            sender.start()
            while sender.is_alive():
                h = _health(http)
                if h.get("degraded"):
                    said.append(h.get("degraded_reason"))
                time.sleep(0.25)
            firsts.append(relay.first)
            end_in = relay.last
            while not (rec.last and time.time() - rec.last > 1.5):
                time.sleep(0.1)
            ends.append((end_in, rec.last))
            if k == 0:
                time.sleep(max(0.0, end_in + 5.0 - time.time()))     # the cut: 5 s without input
        cpu = (_cpu_s(proc.pid) - cpu0) / (time.monotonic() - w0)
        m = _metrics(http)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        for lp in loops:
            lp.kill()
        rec.stop.set()
        relay.stop.set()
        log.close()
    events = [json.loads(x) for x in ev.read_text().splitlines() if x.strip()]
    win = [e for e in events if e["event"] == "window"]
    ep2 = max((e["epoch"] for e in events if e["event"] == "epoch"), default=None)
    first2 = next((e["t"] for e in win if e["epoch"] == ep2), None)
    g = lambda k: m.get(k, 0)                                      # noqa: E731
    return {
        "input": name, "daemon_cpu_cores": round(cpu, 3), "busy_loops_on_its_core": busy,
        "machine_load1": round(os.getloadavg()[0], 1),
        "output_end_after_input_end_s": [round(b - a, 2) for a, b in ends],
        "pictures_in": int(g("cuecast_frames_in_total")), "pictures_written": int(g("cuecast_frames_out_total")),
        "pictures_in_output_received": _pictures(bytes(rec.data), work / f"out_{ts.stem}.ts"),
        "pictures_sent": 2 * _pictures(ts.read_bytes(), work / f"copy_{ts.stem}.ts"),
        "pictures_dropped_late": int(g("cuecast_frames_late_total")),
        "degraded_reuse": int(g('cuecast_degraded_pictures_total{step="reuse"}')),
        "degraded_cuer_rate": int(g('cuecast_degraded_pictures_total{step="cuer_rate"}')),
        "degraded_passthrough": int(g('cuecast_degraded_pictures_total{step="passthrough"}')),
        "ladder_changes": {k.split('to="')[1][:-2]: int(v) for k, v in m.items()
                           if k.startswith("cuecast_degradation_changes_total{")},
        "cuer_drawn": int(g('cuecast_cuer_drawn_total{source="P"}') + g('cuecast_cuer_drawn_total{source="K"}')),
        "latency_max_ms": round(1000 * g("cuecast_frame_latency_max_seconds")),
        "latency_last_30s_ms": {q: round(1000 * g(f'cuecast_latency_recent_seconds{{quantile="{q}"}}'))
                                for q in ("0.5", "0.95", "1")},
        "input_dropped_datagrams": int(g('cuecast_input_dropped_datagrams_total{where="socket"}')
                                       + g('cuecast_input_dropped_datagrams_total{where="queue"}')),
        "input_continuity_errors": int(g("cuecast_input_continuity_errors_total")),
        "key_windows": len(win),
        "cut_recovery_s": round(first2 - firsts[1], 2) if first2 and firsts[1] else None,
        "health_said": sorted({(r or "").split(":")[0] for r in said if r})[:6],
    }


def main(results_dir: Path) -> None:
    work = results_dir / "serve_starved_work"
    work.mkdir(parents=True, exist_ok=True)
    busy = int(os.environ.get("CUECAST_BENCH_STARVED_BUSY", "3"))
    core = int(os.environ.get("CUECAST_BENCH_STARVED_CORE", str((os.cpu_count() or 1) - 1)))
    rows = []
    for name, size, rate, il in INPUTS:
        print(f"[serve --starved] {name}: building the programme", flush=True)
        ts = _programme(work, size, rate, il)
        print(f"[serve --starved] {name}: the daemon on core {core} beside {busy} busy loops", flush=True)
        rows.append(run_one(name, ts, work, busy, core))
        print(json.dumps(rows[-1]), flush=True)
    (results_dir / "serve_starved.json").write_text(json.dumps(rows, indent=1))
    keys = list(rows[0])
    md = ["# cuecast serve, short of CPU", "", "`python -m bench serve --starved`: " + __doc__.split("\n\n")[1].replace("\n", " "),
          "", "| measure | " + " | ".join(r["input"] for r in rows) + " |", "|---|" + "---|" * len(rows)]
    md += [f"| {k} | " + " | ".join(str(r[k]) for r in rows) + " |" for k in keys[1:]]
    (results_dir / "serve_starved.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
