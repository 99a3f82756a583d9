"""decoder.serve.outputs: the RGBA overlay stream (what a box with its own compositor reads)."""

from __future__ import annotations

import gc

import numpy as np
import pytest

from decoder.serve import memory
from decoder.serve.outputs import OverlayWriter


def _frames(w: OverlayWriter, n: int, start: int = 0) -> None:
    img = np.zeros((w.size, w.size, 4), np.uint8)
    for i in range(start, start + n):
        img[..., 3] = i % 256
        w.frame(img if i % 4 else None, i * 40)


def test_the_overlay_reads_back_frame_for_frame_transparent_when_off(tmp_path):
    import av
    p = tmp_path / "cuer.nut"
    w = OverlayWriter("file", p, 64, 25)
    _frames(w, 40)
    w.close()
    with av.open(str(p)) as c:
        a = [f.to_ndarray(format="rgba")[..., 3] for f in c.decode(video=0)]
    assert len(a) == 40 and a[0].shape == (64, 64)
    assert [int(x.max()) for x in a] == [0 if i % 4 == 0 else i for i in range(40)]


@pytest.mark.slow
@pytest.mark.skipif(memory.in_use_bytes() is None, reason="needs glibc's mallinfo2 to count C allocations")
def test_the_overlay_keeps_nothing_per_frame_for_a_daemon_that_runs_for_days(tmp_path):
    # the NUT muxer's seek index would keep an entry per frame (~140 bytes) for the daemon's life
    w = OverlayWriter("file", "/dev/null", 240, 25)
    _frames(w, 500)
    gc.collect()
    before = memory.in_use_bytes()
    _frames(w, 4000, 500)
    gc.collect()
    grown = memory.in_use_bytes() - before
    w.close()
    assert grown < 100_000, f"{grown} bytes kept over 4000 frames"
