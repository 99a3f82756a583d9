"""The picture carrier's channel code: a terminated convolutional code with soft Viterbi decoding.

Constraint length 7, rate 1/2, generators 133 and 171 (octal), the code of
CCSDS, 802.11 and DVB-S: for each input bit ``u`` the 7-bit register
``reg = u << 6 | state`` gives the two output bits ``parity(reg & G0)``,
``parity(reg & G1)``, then ``state = reg >> 1``. The encoder starts in state 0
and is terminated by 6 zero bits, so ``n`` information bits give
``2 · (n + 6)`` coded bits.

``decode(soft)`` takes one value per coded bit, positive for a 0 and negative
for a 1 (a log-likelihood ratio or any value proportional to one; 0 = erased),
and returns the most likely information bits (maximum-likelihood sequence by
the Viterbi algorithm on correlation metrics), and the path metric. A batch of
independent words decodes at once (``soft`` of shape ``(batch, n_coded)``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

K = 7
MEMORY = K - 1
G = (0o133, 0o171)
RATE_INV = len(G)
N_STATES = 1 << MEMORY


def _parity(x: np.ndarray) -> np.ndarray:
    x = x.copy()
    for s in (4, 2, 1):
        x ^= x >> s
    return x & 1


@lru_cache(maxsize=1)
def _trellis() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per next state: its two predecessor states, and the ±1 outputs of each transition."""
    ns = np.arange(N_STATES)
    u = ns >> (MEMORY - 1)
    prev = np.stack([((ns & (N_STATES // 2 - 1)) << 1) | b for b in (0, 1)], axis=1)      # (64, 2)
    reg = (u[:, None] << MEMORY) | prev                                                     # (64, 2)
    outs = np.stack([_parity(reg & g) for g in G], axis=-1)                                 # (64, 2, 2)
    return prev, 1 - 2 * outs.astype(np.float32), u


def n_coded(n_info: int) -> int:
    return RATE_INV * (n_info + MEMORY)


def encode(bits: np.ndarray) -> np.ndarray:
    """Information bits (0/1) -> coded bits, terminated (``2 · (len + 6)`` of them)."""
    b = np.concatenate([np.asarray(bits, np.int64) & 1, np.zeros(MEMORY, np.int64)])
    out = np.empty((len(b), RATE_INV), np.uint8)
    state = 0
    for i, u in enumerate(b):
        reg = (int(u) << MEMORY) | state
        for j, g in enumerate(G):
            out[i, j] = bin(reg & g).count("1") & 1
        state = reg >> 1
    return out.reshape(-1)


def decode(soft: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Soft values (positive = 0) of one or a batch of terminated words -> (bits, path metric).

    ``soft``: ``(n_coded,)`` or ``(batch, n_coded)``; returns bits ``(n_info,)`` or
    ``(batch, n_info)`` uint8, and the metric of the survivor (per word)."""
    s = np.asarray(soft, np.float32)
    single = s.ndim == 1
    s = s.reshape(1, -1) if single else s
    nb, nc = s.shape
    if nc % RATE_INV or nc // RATE_INV <= MEMORY:
        raise ValueError(f"{nc} coded values are not a terminated rate-1/{RATE_INV} word")
    T = nc // RATE_INV
    s = s.reshape(nb, T, RATE_INV)
    prev, sym, _u = _trellis()
    pm = np.full((nb, N_STATES), -1e30, np.float32)
    pm[:, 0] = 0.0
    dec = np.empty((T, nb, N_STATES), np.uint8)
    for t in range(T):
        bm = np.einsum("bj,spj->bsp", s[:, t], sym)                   # (nb, 64, 2)
        cand = pm[:, prev] + bm
        d = cand[:, :, 1] > cand[:, :, 0]
        dec[t] = d
        pm = np.where(d, cand[:, :, 1], cand[:, :, 0])
    # terminated: the survivor ends in state 0
    state = np.zeros(nb, np.int64)
    bits = np.empty((nb, T), np.uint8)
    rows = np.arange(nb)
    for t in range(T - 1, -1, -1):
        bits[:, t] = state >> (MEMORY - 1)
        state = prev[state, dec[t, rows, state]]
    out = bits[:, : T - MEMORY]
    metric = pm[:, 0]
    return (out[0], metric[0]) if single else (out, metric)
