"""What the box's CPU allows: how much of a core the daemon can have, and what cueing costs.

A try at cueing again after passthrough costs the programme a lag when it fails: the cued GOP's
pictures (decoded, converted, composited, encoded) must all be written before the next passed-through
one, and on a box with a quarter of a core that took 2-4 s (``python -m bench serve --starved``). So
the ladder tries again only when cueing looks affordable (and at its longest back-off regardless,
since the estimate of what is available errs low on a machine shared with other jobs):

    b = CpuBudget()
    b.sample()                     # every 0.25 s (the watch thread)
    b.cost(part, cpu_s)            # CPU one cued picture's part took ("decode", "write", "draw")
    b.passing()                    # a passed-through picture written (the programme's own pace)
    why = b.short()                # None: cueing looks affordable; else why not (for /health)

Available: the daemon's cgroup CPU quota when it has one (v2 ``cpu.max``, v1 ``cpu.cfs_quota_us``,
the tightest on its path: a container's share), else its own CPU rate plus the machine's idle cores
(``/proc/stat``) over the last ``WINDOW_S``. Needed: the CPU per second of programme of the passthrough path (measured while passing
through) plus what cued pictures cost (measured while cued, per picture, times the frame rate). Linux
only; elsewhere ``short()`` is always None (the ladder retries on its back-off alone).
"""

from __future__ import annotations

import collections
import os
import threading
import time
from pathlib import Path

#: the rates are measured over this long (s)
WINDOW_S = 5.0
#: cueing is tried when what it needs is at most this share of what is available
MARGIN = 0.9
#: cued pictures' costs kept (their median is the cost of one)
COSTS_KEPT = 50


def write_cost_per_pixel(size=(640, 360), frames: int = 4) -> float:
    """CPU (s, this thread's) per pixel of writing a cued picture: an RGB picture with a cuer composited
    on it, encoded as the output does (libx264 ultrafast, zerolatency, one thread); the least of
    ``frames`` after the encoder's first."""
    import av
    import numpy as np
    from .outputs import TB
    from .picture import _composite
    w, h = size
    cc = av.CodecContext.create("libx264", "w")
    cc.width, cc.height, cc.pix_fmt, cc.time_base = w, h, "yuv420p", TB
    cc.options = {"preset": "ultrafast", "tune": "zerolatency", "threads": "1"}
    g = np.random.default_rng(0)
    rgb = g.integers(0, 256, (h, w, 3), dtype=np.uint8)
    cuer = g.integers(0, 256, (h // 3, h // 3, 4), dtype=np.uint8)

    class _Place:
        x, y, width, height = w - h // 3, h - h // 3, h // 3, h // 3
    best = None
    for k in range(frames + 1):
        c = time.thread_time()
        f = av.VideoFrame.from_ndarray(_composite(rgb.copy(), cuer, _Place), format="rgb24")
        f.pts, f.time_base = k * 3600, TB
        cc.encode(f)
        d = time.thread_time() - c
        if k:
            best = d if best is None else min(best, d)
    cc.encode(None)                          # drained: nothing of the encoder left behind
    return best / (w * h)


def cgroup_quota(proc_cgroup: str = "/proc/self/cgroup", root: Path = Path("/sys/fs/cgroup")) -> float | None:
    """The tightest CPU quota (cores) on this process's cgroup path, v2 or v1; None when unlimited or
    unknown."""
    try:
        lines = Path(proc_cgroup).read_text().splitlines()
    except OSError:
        return None
    best = None
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        _, ctl, path = parts
        v2 = ctl == ""
        if not v2 and "cpu" not in ctl.split(","):
            continue
        base = root if v2 else next((root / d for d in (ctl, "cpu", "cpu,cpuacct") if (root / d).is_dir()), None)
        if v2 and not (root / "cgroup.controllers").is_file():
            base = root / "unified"
        if base is None:
            continue
        p = Path(path.lstrip("/"))
        for d in [p, *p.parents]:
            q = _quota_of(base / d, v2)
            if q is not None:
                best = q if best is None else min(best, q)
    return best


def _quota_of(d: Path, v2: bool) -> float | None:
    try:
        if v2:
            quota, period = (d / "cpu.max").read_text().split()[:2]
            return None if quota == "max" else int(quota) / int(period)
        quota = int((d / "cpu.cfs_quota_us").read_text())
        return None if quota < 0 else quota / int((d / "cpu.cfs_period_us").read_text())
    except (OSError, ValueError):
        return None


def idle_seconds(stat: str = "/proc/stat") -> float | None:
    """The machine's idle CPU time so far (idle + iowait, s, all cores); None when not known."""
    try:
        with open(stat) as f:
            x = f.readline().split()
        return (int(x[4]) + int(x[5])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


#: the parts of a cued picture's cost: the worker's (decoded, its carrier read, converted), the
#: output's (composited, encoded), the drawer's (one drawing of the cuer)
PARTS = ("decode", "write", "draw")


class CpuBudget:
    def __init__(self, clock=time.monotonic, cpu=time.process_time, idle=idle_seconds, quota=cgroup_quota):
        self.clock, self._cpu, self._idle, self._quota_fn = clock, cpu, idle, quota
        self._s: collections.deque = collections.deque()        # (t, own cpu s, idle s | None)
        self._costs = {p: collections.deque(maxlen=COSTS_KEPT) for p in PARTS}    # CPU s each
        self._pass: collections.deque = collections.deque()     # (t, own cpu s) at passed-through pictures
        self.fps = 25.0
        self.pixels: int | None = None       # the session's picture size (w * h)
        self.write_per_px: float | None = None   # a picture's writing (composited, encoded) per pixel, at start
        self.quota: float | None = None
        self._lock = threading.Lock()
        self._quota_at = -1e9

    def sample(self) -> None:
        now = self.clock()
        with self._lock:
            self._s.append((now, self._cpu(), self._idle()))
            while len(self._s) > 2 and self._s[1][0] < now - WINDOW_S:
                self._s.popleft()
            if now - self._quota_at > 1:                # a quota may change (a reload of the unit, a move)
                self.quota, self._quota_at = self._quota_fn(), now

    def cost(self, part: str, cpu_s: float) -> None:
        """``cpu_s`` of CPU one cued picture's ``part`` took (one drawing, for "draw")."""
        if cpu_s >= 0:
            with self._lock:
                self._costs[part].append(cpu_s)

    def passing(self) -> None:
        """A passed-through picture was written: the passthrough path's own rate is measured meanwhile."""
        now = self.clock()
        with self._lock:
            self._pass.append((now, self._cpu()))
            while len(self._pass) > 2 and self._pass[1][0] < now - WINDOW_S:
                self._pass.popleft()

    def available(self) -> float | None:
        """Cores the daemon may have: its cgroup's CPU quota when it has one, else its own rate plus
        the machine's idle cores over the last WINDOW_S (an under-estimate where other jobs would give
        way); None when not known."""
        with self._lock:
            if self.quota is not None:
                return self.quota
            if len(self._s) < 2 or self._s[0][2] is None or self._s[-1][2] is None:
                return None
            (t0, c0, i0), (t1, c1, i1) = self._s[0], self._s[-1]
        if t1 - t0 < 1.0:
            return None
        return ((c1 - c0) + (i1 - i0)) / (t1 - t0)

    def needed(self, draw_every: int = 2) -> float | None:
        """Cores cueing would need with the cuer drawn for 1 picture in ``draw_every``: the passthrough
        path's rate plus the cued pictures' parts (medians) at the frame rate; None before the cost of
        a cued picture is known."""
        with self._lock:
            med = {p: sorted(c)[len(c) // 2] if c else None for p, c in self._costs.items()}
            base = 0.0
            if len(self._pass) >= 2 and self._pass[-1][0] - self._pass[0][0] >= 1.0:
                (t0, c0), (t1, c1) = self._pass[0], self._pass[-1]
                base = (c1 - c0) / (t1 - t0)
        if med["write"] is None and self.write_per_px is not None and self.pixels:
            med["write"] = self.write_per_px * self.pixels      # none written yet: the start's measure
        if med["decode"] is None and med["write"] is None:
            return None
        per = (med["decode"] or 0.0) + (med["write"] or 0.0) + (med["draw"] or 0.0) / max(1, draw_every)
        return base + per * self.fps

    def short(self, draw_every: int = 2) -> str | None:
        """Why cueing is not affordable now, or None (affordable, or not known)."""
        need, have = self.needed(draw_every), self.available()
        if need is None or have is None or need <= MARGIN * have:
            return None
        return f"cueing needs about {need:.2f} of a core, the box gives about {have:.2f}"
