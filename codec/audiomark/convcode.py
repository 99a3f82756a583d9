"""Rate-1/2, constraint-length-7 convolutional code (generators 133, 171 octal) with soft Viterbi.

Symmetric pair (as audiowmark's convcode):
    conv_encode(bits) -> coded bits        (len = conv_code_size(len(bits)))
    conv_decode_soft(soft) -> (bits, error)
``soft`` holds one value per coded bit, positive for a 1 and negative for a
0, magnitude = confidence (0 = erased). The encoder ends in state 0 (six tail
zeros); ``error`` is the share of coded bits whose hard decision disagrees
with the re-encoded decoded bits, an estimate of the raw bit error rate.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

K = 7
GENERATORS = (0o133, 0o171)
N_STATES = 1 << (K - 1)


def conv_code_size(n_bits: int) -> int:
    return 2 * (n_bits + K - 1)


@lru_cache(maxsize=1)
def _trellis():
    s = np.arange(N_STATES)
    out = np.zeros((N_STATES, 2, 2), dtype=np.int8)     # state, input -> two coded bits
    for b in (0, 1):
        reg = (b << (K - 1)) | s
        for j, g in enumerate(GENERATORS):
            out[:, b, j] = np.array([bin(int(r) & g).count("1") & 1 for r in reg])
    ns = np.arange(N_STATES)
    b_of_ns = ns >> (K - 2)
    pred = np.stack([((ns & (N_STATES // 2 - 1)) << 1) | x for x in (0, 1)])  # (2, states)
    sign = 2.0 * out - 1.0                               # +-1
    # branch sign vectors per (predecessor choice, next state): (2, states, 2)
    bsign = np.stack([sign[pred[x], b_of_ns] for x in (0, 1)])
    return out, pred, b_of_ns, bsign


def conv_encode(bits) -> np.ndarray:
    bits = np.asarray(bits, dtype=np.int64).ravel()
    out, *_ = _trellis()
    data = np.concatenate([bits, np.zeros(K - 1, dtype=np.int64)])
    res = np.empty(2 * len(data), dtype=np.uint8)
    s = 0
    for i, b in enumerate(data):
        res[2 * i:2 * i + 2] = out[s, b]
        s = ((int(b) << (K - 1)) | s) >> 1
    return res


def conv_decode_soft(soft) -> tuple[np.ndarray, float]:
    soft = np.asarray(soft, dtype=np.float64).ravel()
    if len(soft) % 2 or len(soft) < 2 * (K - 1):
        raise ValueError(f"soft input of {len(soft)} values is not a terminated rate-1/2 codeword")
    _, pred, b_of_ns, bsign = _trellis()
    n = len(soft) // 2
    y = soft.reshape(n, 2)
    pm = np.full(N_STATES, -1e18)
    pm[0] = 0.0
    dec = np.empty((n, N_STATES), dtype=np.uint8)
    p0, p1 = pred
    bs0 = bsign[0]          # (states, 2)
    bs1 = bsign[1]
    for t in range(n):
        yt = y[t]
        m0 = pm[p0] + bs0 @ yt
        m1 = pm[p1] + bs1 @ yt
        c = m1 > m0
        dec[t] = c
        pm = np.where(c, m1, m0)
    # traceback from state 0 (terminated)
    s = 0
    bits = np.empty(n, dtype=np.uint8)
    for t in range(n - 1, -1, -1):
        bits[t] = b_of_ns[s]
        s = pred[dec[t, s], s]
    info = bits[:n - (K - 1)]
    re = conv_encode(info)
    hard = (soft > 0).astype(np.uint8)
    live = soft != 0
    err = float(np.mean(re[live] != hard[live])) if live.any() else 0.5
    return info, err
