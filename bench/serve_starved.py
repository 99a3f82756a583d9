"""The daemon short of CPU: `python -m bench serve --starved` (also `python -m bench.bench_serve starved`).

The daemon gets a fraction of a core, fed a marked programme over UDP in real time (``ffmpeg -re``)
at broadcast sizes and bitrates: 720p25 at 3.2 Mbit/s, and 1080i25 at 8 Mbit/s (MBAFF), GOP 1 s,
audio and video carriers. The programme is sent twice with a 5 s cut between (a new sender).

How it is starved: with CUECAST_BENCH_STARVED_CORES=F (e.g. 0.25), a CPU cgroup limited to F of a
core (cgroup v2 ``cpu.max``, else v1 ``cpu.cfs_quota_us``; its weight raised so that the daemon does
get that share on a loaded machine); else, or when no cgroup is writable here, pinned with
``taskset`` to one core beside busy loops (CUECAST_BENCH_STARVED_BUSY, default 3: with the other
jobs of a shared machine it gets a fraction of that core). Either way the share it got is measured
(its CPU time over the wall time) and reported. CUECAST_BENCH_STARVED_INPUTS: which rows (720p,1080i).

Per input, the table: the daemon's CPU share; the output's end after each send's end; programme
pictures in, written, and found in the output received; the degradation counted (pictures reused,
with the cuer slowed, passed through; the ladder's changes); latency arrival -> write (p50, p95,
max of the daemon's histogram and window); the input's losses; the cut's recovery (the first K window
after the new sender's first datagram); each thread's CPU. Results: bench/results/serve_starved.{md,json}
(serve_starved_0.25core.* with a cgroup quota of 0.25).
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


def _moment(h: dict, w0: float) -> dict:
    """What /health said at one moment: the last picture's latency and the ladder's step."""
    d = h.get("degradation") or {}
    return {"t": round(time.monotonic() - w0, 2), "latency_ms": h.get("latency_ms"), "step": d.get("step"),
            "every": d.get("cuer_every"), "state": h.get("state")}


def _thread_cpu(m0: dict, m: dict) -> dict:
    """CPU seconds of each of the daemon's threads between two scrapes (``cuecast_thread_cpu_seconds``)."""
    out = {}
    for k, v in m.items():
        if k.startswith("cuecast_thread_cpu_seconds{"):
            d = v - m0.get(k, 0.0)
            if d >= 0.05:
                out[k.split('thread="')[1].split('"')[0]] = round(d, 1)
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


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


def _profiler(pid: int, out: Path):
    """With CUECAST_BENCH_STARVED_PYSPY=PATH (py-spy, not a cuecast dependency: ``pip install
    py-spy==0.4.3`` in any environment): the daemon sampled while it serves, on CPU only, every thread,
    as collapsed stacks (``out``; ``python -m bench.serve_starved profile FILE`` sums them by part)."""
    exe = os.environ.get("CUECAST_BENCH_STARVED_PYSPY")
    if not exe:
        return None
    return subprocess.Popen([exe, "record", "--pid", str(pid), "--nonblocking", "--threads", "--rate", "100",
                             "--format", "raw", "--output", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


#: the cgroup's CFS period (us)
PERIOD_US = 100000


class CpuGroup:
    """A CPU cgroup of its own limited to ``cores`` of a core: cgroup v2 (``cpu.max``, ``cpu.weight``)
    where the cpu controller is there, else v1 (``cpu.cfs_quota_us``, ``cpu.shares``). Its weight is
    raised to the top: on a machine loaded by other jobs the daemon gets its quota, no more. ``make()``
    returns None (saying why) when neither can be written here (not root, no cpu controller)."""

    def __init__(self, path: Path, version: int):
        self.path, self.version = path, version

    @classmethod
    def make(cls, cores: float, name: str) -> "CpuGroup | None":
        quota = max(1000, int(cores * PERIOD_US))
        root = Path("/sys/fs/cgroup")
        try:
            for v2 in (root, root / "unified"):
                ctl = v2 / "cgroup.controllers"
                if ctl.is_file() and "cpu" in ctl.read_text().split():
                    (v2 / "cgroup.subtree_control").write_text("+cpu")
                    d = v2 / name
                    d.mkdir(exist_ok=True)
                    (d / "cpu.max").write_text(f"{quota} {PERIOD_US}")
                    (d / "cpu.weight").write_text("10000")
                    return cls(d, 2)
            v1 = root / "cpu"
            if (v1 / "cpu.cfs_quota_us").is_file():
                d = v1 / name
                d.mkdir(exist_ok=True)
                (d / "cpu.cfs_period_us").write_text(str(PERIOD_US))
                (d / "cpu.cfs_quota_us").write_text(str(quota))
                (d / "cpu.shares").write_text("262144")
                return cls(d, 1)
            print("[serve --starved] no cgroup CPU controller here (v2 cpu.max or v1 cpu.cfs_quota_us)", flush=True)
        except OSError as e:
            print(f"[serve --starved] cannot make a CPU cgroup ({e}): taskset and busy loops instead", flush=True)
        return None

    def enter(self, pid: int) -> None:
        """Process ``pid`` into the group, all its threads (``cgroup.procs``; those it starts later too)."""
        (self.path / "cgroup.procs").write_text(str(pid))

    def stat(self) -> dict:
        """{nr_periods, nr_throttled, throttled_ms}: how often the quota held the group back."""
        kv = dict(line.split() for line in (self.path / "cpu.stat").read_text().splitlines() if " " in line)
        ms = int(kv.get("throttled_usec", 0)) // 1000 if self.version == 2 else int(kv.get("throttled_time", 0)) // 10 ** 6
        return {"nr_periods": int(kv.get("nr_periods", 0)), "nr_throttled": int(kv.get("nr_throttled", 0)),
                "throttled_ms": ms}

    def remove(self) -> None:
        try:
            self.path.rmdir()
        except OSError as e:
            print(f"[serve --starved] cgroup {self.path} left ({e})", flush=True)


def run_one(name: str, ts: Path, work: Path, busy: int, core: int, cores: float | None = None) -> dict:
    pin, http = _port(socket.SOCK_DGRAM), _port()
    rec, ev = _Udp(), work / f"events_{ts.stem}.jsonl"
    rec.start()
    ev.unlink(missing_ok=True)
    group = CpuGroup.make(cores, f"cuecast_serve_starved_{os.getpid()}") if cores else None
    loops = []
    if group is not None:                  # started outside it, moved in once ready (below)
        wrap, busy = (lambda cmd: cmd), 0                            # noqa: E731
    else:
        pin_cmd = ["taskset", "-c", str(core)]
        wrap = lambda cmd: pin_cmd + cmd                                # noqa: E731
        loops = [subprocess.Popen(pin_cmd + [sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
    log = open(work / f"serve_{ts.stem}.log", "w")
    proc = subprocess.Popen(wrap([sys.executable, "-m", "cuecast", "serve", "--input", f"udp://127.0.0.1:{pin}",
                                  "--output", f"udp://127.0.0.1:{rec.port}", "--events", str(ev),
                                  "--http", f"127.0.0.1:{http}"]), stderr=log)
    relay = _Udp(to=pin)
    relay.start()
    said: list = []
    spy = None
    try:
        t0 = time.monotonic()
        while not _health(http).get("ready") and time.monotonic() - t0 < 300:
            time.sleep(0.5)
        if group is not None:              # its start (models, the renderer's shaders) is not the soak's subject
            group.enter(proc.pid)
            time.sleep(2.0)                # the daemon reads its quota every second
        spy = _profiler(proc.pid, work / f"profile_{ts.stem}.txt")
        cpu0, w0, m0 = _cpu_s(proc.pid), time.monotonic(), _metrics(http)
        ends, firsts, timeline = [], [], []
        for k in range(2):
            relay.first = None
            sender = threading.Thread(target=_send, args=(ts, relay.port))
            sender.start()
            while sender.is_alive():
                h = _health(http)
                if h.get("degraded"):
                    said.append(h.get("degraded_reason"))
                timeline.append(_moment(h, w0))
                time.sleep(0.25)
            firsts.append(relay.first)
            end_in = relay.last
            while not (rec.last and time.time() - rec.last > 1.5):
                timeline.append(_moment(_health(http), w0))
                time.sleep(0.25)
                if time.time() - end_in > 120:       # the output stopped (or never started): said in the row
                    break
            ends.append((end_in, rec.last))
            if k == 0:
                time.sleep(max(0.0, end_in + 5.0 - time.time()))     # the cut: 5 s without input
        cpu_s, wall_s = _cpu_s(proc.pid) - cpu0, time.monotonic() - w0
        cpu = cpu_s / wall_s
        m = _metrics(http)
        throttle = group.stat() if group is not None else None
    finally:
        if spy is not None:
            spy.send_signal(2)
            try:
                spy.wait(timeout=30)
            except subprocess.TimeoutExpired:
                spy.kill()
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
        if group is not None:
            group.remove()
    (work / f"timeline_{ts.stem}.jsonl").write_text("".join(json.dumps(x) + "\n" for x in timeline))
    events = [json.loads(x) for x in ev.read_text().splitlines() if x.strip()]
    win = [e for e in events if e["event"] == "window"]
    ep2 = max((e["epoch"] for e in events if e["event"] == "epoch"), default=None)
    first2 = next((e["t"] for e in win if e["epoch"] == ep2), None)
    g = lambda k: m.get(k, 0)                                      # noqa: E731
    return {
        "input": name, "daemon_cpu_cores": round(cpu, 3), "daemon_cpu_s": round(cpu_s, 1),
        "wall_s": round(wall_s, 1),
        "starved_by": (f"cgroup v{group.version} quota {cores:g} core" if group is not None
                       else f"taskset: {busy} busy loops on core {core}"),
        "quota_throttled_periods": f"{throttle['nr_throttled']}/{throttle['nr_periods']}" if throttle else None,
        "machine_load1": round(os.getloadavg()[0], 1),
        "output_end_after_input_end_s": [round(b - a, 2) if b else None for a, b in ends],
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
        "audio_blocks_dropped": int(g("cuecast_carrier_audio_blocks_dropped_total")),
        "cued_gops_given_up": int(g("cuecast_cued_gops_given_up_total")),
        "cut_recovery_s": round(first2 - firsts[1], 2) if first2 and firsts[1] else None,
        "health_said": sorted({(r or "").split(":")[0] for r in said if r})[:6],
        "thread_cpu_s": _thread_cpu(m0, m),
    }


def main(results_dir: Path) -> None:
    work = results_dir / "serve_starved_work"
    work.mkdir(parents=True, exist_ok=True)
    busy = int(os.environ.get("CUECAST_BENCH_STARVED_BUSY", "3"))
    core = int(os.environ.get("CUECAST_BENCH_STARVED_CORE", str((os.cpu_count() or 1) - 1)))
    cores = float(os.environ.get("CUECAST_BENCH_STARVED_CORES", "0") or 0) or None
    want = os.environ.get("CUECAST_BENCH_STARVED_INPUTS", "720p,1080i").split(",")
    rows = []
    for name, size, rate, il in INPUTS:
        if not any(name.startswith(w.strip()) for w in want):
            continue
        print(f"[serve --starved] {name}: building the programme", flush=True)
        ts = _programme(work, size, rate, il)
        how = f"a cgroup quota of {cores:g} core" if cores else f"core {core} beside {busy} busy loops"
        print(f"[serve --starved] {name}: the daemon on {how} (load average {os.getloadavg()[0]:.1f})", flush=True)
        rows.append(run_one(name, ts, work, busy, core, cores))
        print(json.dumps(rows[-1]), flush=True)
    tag = f"_{cores:g}core" if cores else ""
    (results_dir / f"serve_starved{tag}.json").write_text(json.dumps(rows, indent=1))
    keys = list(rows[0])
    md = ["# cuecast serve, short of CPU", "", "`python -m bench serve --starved`: " + __doc__.split("\n\n")[1].replace("\n", " "),
          "", "| measure | " + " | ".join(r["input"] for r in rows) + " |", "|---|" + "---|" * len(rows)]
    md += [f"| {k} | " + " | ".join(str(r[k]) for r in rows) + " |" for k in keys[1:]]
    (results_dir / f"serve_starved{tag}.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
