"""decoder.serve.memory: glibc's arenas capped, a stall's freed pictures given back (each in a fresh process)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or os.confstr("CS_GNU_LIBC_VERSION") is None,
                                reason="glibc only")

_ARENAS = r"""
import ctypes, sys, threading
from decoder.serve import memory
capped = memory.cap_arenas(2) if sys.argv[1] == "cap" else False
libc = ctypes.CDLL("libc.so.6")
libc.malloc.restype = ctypes.c_void_p
go = threading.Barrier(12)
def work():
    go.wait()                                  # all at once: contention makes glibc hand out arenas
    ps = [libc.malloc(2000) for _ in range(2000)]
    for p in ps:
        libc.free(ctypes.c_void_p(p))
ts = [threading.Thread(target=work) for _ in range(12)]
[t.start() for t in ts]; [t.join() for t in ts]
sys.stderr.flush()
libc.malloc_stats()                            # one 'Arena N:' block per arena, on stderr
print(capped)
"""

# a stalled output: pictures (640x360 RGB, as the demuxer makes them) pile up in a queue with small
# objects made between them, then drain from other threads; resident MB printed after each drain
_STALLS = r"""
import collections, queue, sys, threading, time
import numpy as np
from decoder.serve import memory
def rss():
    for l in open("/proc/self/status"):
        if l.startswith("VmRSS"):
            return int(l.split()[1]) / 1024
keep = collections.deque(maxlen=2000)
rng = np.random.default_rng(7)
base = rss()
out = []
for peak in (40, 120, 80, 150):
    q = queue.Queue()
    for i in range(peak):
        a = np.empty((360, 640, 3), np.uint8)
        a[:] = rng.integers(0, 255)
        q.put(a)
        keep.append(bytearray(int(rng.integers(50, 400))))
    held = None
    ts = [threading.Thread(target=q.get) for _ in range(peak)]
    [t.start() for t in ts]; [t.join() for t in ts]
    if sys.argv[1] == "trim":
        held = memory.held_free_bytes()
        memory.trim()
    out.append((round(rss() - base), None if held is None else round(held / 2 ** 20)))
print(out)
"""


def _run(code, *args, env=None):
    env = {k: v for k, v in (env or os.environ).items()}
    r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    return r


@pytest.mark.slow
def test_arenas_are_capped_which_threads_otherwise_multiply_and_the_units_setting_wins():
    env = {k: v for k, v in os.environ.items() if k != "MALLOC_ARENA_MAX"}
    n = {}
    for mode in ("cap", "free"):
        r = _run(_ARENAS, mode, env=env)
        n[mode] = r.stderr.count("Arena ")
        assert r.stdout.strip() == str(mode == "cap")
    assert 1 <= n["cap"] <= 2 < n["free"], n
    r = _run(_ARENAS, "cap", env={**env, "MALLOC_ARENA_MAX": "2"})
    assert r.stdout.strip() == "False" and r.stderr.count("Arena ") <= 2
    unit = (Path(__file__).parents[3] / "decoder" / "serve" / "cuecast-serve.service").read_text()
    assert "Environment=MALLOC_ARENA_MAX=2" in unit


@pytest.mark.slow
def test_a_stalls_pictures_stay_resident_unless_trimmed_and_trimming_gives_them_back():
    import ast
    kept = ast.literal_eval(_run(_STALLS, "none").stdout.strip())
    trimmed = ast.literal_eval(_run(_STALLS, "trim").stdout.strip())
    # without: the worst stall so far (150 pictures = 100 MB) stays resident after the queue drained
    assert kept[-1][0] > 60, kept
    # with: back near where it started after every stall, and the allocator had said what it held
    assert all(mb < 25 for mb, _ in trimmed), trimmed
    assert trimmed[-1][1] is not None and trimmed[-1][1] > 60, trimmed
