"""Run-in pattern and the per-frame adaptive threshold.

Input: the mean luma of every symbol of every row (``(N_ROWS, SYMBOLS_PER_ROW)``
floats, from :func:`codec.videomark.modem.VideoModem.symbol_means`).
Output: per row a threshold, the contrast between the 1 and 0 levels and the
run-in's errors — or ``None`` when a row does not look marked.

The run-in (the first ``RUNIN_SYMBOLS`` symbols of each row) is a balanced
pattern drawn from the key, so unmarked video and video marked with another
key rarely pass this first gate; the CRC behind it decides in the end.
The threshold starts half-way between the run-in's mean 1 and mean 0 and is
refined by two-means clustering over the whole row (the data is whitened, so
about half its symbols are 1s), which follows the codec's level shifts.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .. import rng
from . import params as P


@lru_cache(maxsize=16)
def runin_pattern(key: bytes) -> np.ndarray:
    """The run-in bits, ``(N_ROWS, RUNIN_SYMBOLS)`` uint8, each row half 0s and half 1s."""
    out = np.zeros((P.N_ROWS, P.RUNIN_SYMBOLS), np.uint8)
    for r in range(P.N_ROWS):
        g = rng.generator(key, P.STREAM_RUNIN, r)
        bits = np.array([0, 1] * (P.RUNIN_SYMBOLS // 2), np.uint8)
        out[r] = g.permutation(bits)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class RowLevels:
    threshold: float
    contrast: float        # mean of the 1s minus mean of the 0s, in luma steps
    runin_errors: int      # run-in symbols on the wrong side of the threshold


def row_levels(means: np.ndarray, runin: np.ndarray) -> RowLevels | None:
    """Levels of one row from its symbol means; None when the row is not marked (by this key)."""
    head = means[: P.RUNIN_SYMBOLS]
    ones, zeros = head[runin == 1], head[runin == 0]
    m1, m0 = float(ones.mean()), float(zeros.mean())
    if m1 - m0 < P.MIN_CONTRAST:
        return None
    thr = 0.5 * (m0 + m1)
    # two-means refinement over the whole row, bounded to stay between the run-in levels
    for _ in range(2):
        hi, lo = means[means >= thr], means[means < thr]
        if len(hi) < 8 or len(lo) < 8:
            break
        t = 0.5 * (float(hi.mean()) + float(lo.mean()))
        thr = min(max(t, m0 + 0.25 * (m1 - m0)), m1 - 0.25 * (m1 - m0))
    errors = int(np.count_nonzero((head >= thr) != (runin == 1)))
    if errors > P.MAX_RUNIN_ERRORS:
        return None
    return RowLevels(thr, m1 - m0, errors)
