"""The modulated complex lapped transform (MCLT) whose real part is the MDCT.

input: a mono signal x (float) and a hop N; frame t covers samples
[t*N - N, t*N + N) (the signal is read as zero outside itself), windowed by the
sine window of length 2N.
output: X[t, k], k = 0..N-1, complex; Re(X) is the MDCT (an orthogonal lapped
transform: imdct(Re(X)) overlap-added gives x back), |X|^2 a shift-tolerant
power estimate used by the masking model and the sync search.

    X[t, k] = sqrt(2/N) * sum_n x[tN - N + n] w[n] exp(-i pi/N (n + 1/2 + N/2)(k + 1/2))

A shift of the signal by d samples (|d| << N) multiplies X[t, k] by about
exp(i pi d (k + 1/2) / N): the sync search uses it to try many fine shifts
from one transform.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


@lru_cache(maxsize=8)
def _tables(N: int):
    n = np.arange(2 * N)
    k = np.arange(N)
    w = np.sin(np.pi * (n + 0.5) / (2 * N))
    pre = (w * np.exp(-1j * np.pi * n / (2 * N))).astype(np.complex128)
    n0 = 0.5 + N / 2
    post = np.sqrt(2.0 / N) * np.exp(-1j * np.pi * n0 * (k + 0.5) / N)
    # inverse: y[n] = sqrt(2/N) w[n] sum_k C[k] cos(pi/N (n + n0)(k + 1/2))
    #        = sqrt(2/N) w[n] Re( exp(i pi (n+n0)/(2N)) * sum_k C[k] e^{i pi n0 k/N} e^{i 2 pi n k /(2N)} )
    ipre = np.exp(1j * np.pi * n0 * k / N)
    ipost = np.sqrt(2.0 / N) * w * np.exp(1j * np.pi * (n + n0) / (2 * N))
    return w, pre, post, ipre, ipost


def n_frames(n_samples: int, N: int) -> int:
    """Frames needed so that every sample of [0, n_samples) is covered twice."""
    return -(-n_samples // N) + 1


def frames(x: np.ndarray, N: int, start: int = 0, count: int | None = None) -> np.ndarray:
    """The (count, 2N) windowless frames t = start..start+count-1 of x (zero outside x)."""
    if count is None:
        count = n_frames(len(x), N) - start
    a = start * N - N
    b = a + (count + 1) * N
    lo, hi = max(a, 0), min(b, len(x))
    buf = np.zeros(b - a, dtype=np.float64)
    if hi > lo:
        buf[lo - a:hi - a] = x[lo:hi]
    # (count, 2N) view with hop N
    return np.lib.stride_tricks.sliding_window_view(buf, 2 * N)[::N][:count]


def mclt(x: np.ndarray, N: int, start: int = 0, count: int | None = None, kmax: int | None = None,
         single: bool = False) -> np.ndarray:
    """X[t, k] for frames start..start+count-1, bins k < kmax (see the module docstring).

    single=True computes in single precision (the detector's search).
    """
    import scipy.fft
    _, pre, post, _, _ = _tables(N)
    kmax = N if kmax is None else kmax
    fr = frames(x, N, start, count)
    if single:
        y = scipy.fft.fft(fr.astype(np.float32) * pre.astype(np.complex64), axis=1, overwrite_x=True)
        return y[:, :kmax] * post[:kmax].astype(np.complex64)
    return scipy.fft.fft(fr * pre, axis=1, overwrite_x=True)[:, :kmax] * post[:kmax]


def imdct_ola(C: np.ndarray, N: int, n_samples: int, start: int = 0) -> np.ndarray:
    """Overlap-add the inverse MDCT of real coefficients C (frames start.., bins 0..K-1) into n_samples."""
    a, out = imdct_segment(C, N, start)
    res = np.zeros(n_samples, dtype=np.float64)
    lo, hi = max(a, 0), min(a + len(out), n_samples)
    if hi > lo:
        res[lo:hi] = out[lo - a:hi - a]
    return res


def imdct_segment(C: np.ndarray, N: int, start: int = 0) -> tuple[int, np.ndarray]:
    """(a, y): the overlap-added inverse MDCT of C (frames start..) as samples a .. a + len(y) - 1."""
    _, _, _, ipre, ipost = _tables(N)
    T = C.shape[0]
    Z = np.zeros((T, 2 * N), dtype=np.complex128)
    K = C.shape[1]                      # bins above K are zero
    Z[:, :K] = C * ipre[:K]
    y = (np.fft.ifft(Z, axis=1) * (2 * N) * ipost).real
    a = start * N - N
    out = np.zeros((T + 1) * N, dtype=np.float64)
    out[:T * N] += y[:, :N].reshape(-1)
    out[N:] += y[:, N:].reshape(-1)
    return a, out
