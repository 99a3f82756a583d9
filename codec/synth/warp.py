"""Time: resampling the units' 25 ms tracks and warping them onto the score's times.

input:  a unit's anchor times in its take (first target, transition middle,
        second target, in ms) and the score's times for the same events;
output: for every output frame time, the take time to read, and the
        parameters read there.

The warp is a monotone cubic (Fritsch-Carlson) through the anchors, so it is
smooth (no speed jump at the middle of a transition, where the hand moves
fastest) and never runs backwards. Reading is Catmull-Rom cubic between the
25 ms samples. Elementwise float64 arithmetic only: the same bytes on every
machine.
"""

from __future__ import annotations

import numpy as np

from .dictionary import STEP_MS


def resample_grid(params: np.ndarray, t_ms, step_ms: float = STEP_MS) -> np.ndarray:
    """Catmull-Rom read of rows sampled every step_ms (default STEP_MS) from 0 at times t_ms
    (clamped to the ends); beyond the first and last rows the track continues in a straight line."""
    p = np.asarray(params, float)
    n = len(p)
    x = np.clip(np.asarray(t_ms, float) / step_ms, 0.0, n - 1.0)
    i = np.minimum(x.astype(np.int64), n - 2)            # x >= 0: truncation is the floor
    f = (x - i)[:, None]
    p1 = p[i]
    p2 = p[i + 1]
    p0 = p[np.maximum(i - 1, 0)]
    p3 = p[np.minimum(i + 2, n - 1)]
    first = i == 0
    if first.any():
        p0[first] = 2.0 * p1[first] - p2[first]
    last = i + 2 >= n
    if last.any():
        p3[last] = 2.0 * p2[last] - p1[last]
    return p1 + 0.5 * f * ((p2 - p0) + f * ((2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) + f * (3.0 * p1 - p0 - 3.0 * p2 + p3)))


def monotone_map(src, dst, t):
    """The monotone cubic through (dst[k], src[k]) evaluated at t: output time -> take time.

    src and dst are increasing anchor times (the unit's and the score's)."""
    xs = np.asarray(dst, float)
    ys = np.asarray(src, float)
    t = np.asarray(t, float)
    h = np.diff(xs)
    dl = np.diff(ys) / h
    m = np.empty(len(xs))
    m[0], m[-1] = dl[0], dl[-1]
    for k in range(1, len(xs) - 1):
        if dl[k - 1] * dl[k] <= 0:
            m[k] = 0.0
        else:
            w1, w2 = 2 * h[k] + h[k - 1], h[k] + 2 * h[k - 1]
            m[k] = (w1 + w2) / (w1 / dl[k - 1] + w2 / dl[k])
    k = np.clip(np.searchsorted(xs, t, side="right") - 1, 0, len(xs) - 2)
    hk = h[k]
    s = np.clip((t - xs[k]) / hk, 0.0, 1.0)
    s2, s3 = s * s, s * s * s
    y = ((2 * s3 - 3 * s2 + 1) * ys[k] + (s3 - 2 * s2 + s) * hk * m[k]
         + (-2 * s3 + 3 * s2) * ys[k + 1] + (s3 - s2) * hk * m[k + 1])
    return y


#: a warped half-transition runs at most this much faster or slower than the unit as a whole
MAX_SLOPE_RATIO = 1.6


def anchors(unit_ms, score_ms, onset_weight: float = 0.0, min_gap: float = 1.0):
    """Anchor pairs (unit times, score times) for a unit spanning score_ms[0]..score_ms[2].

    The first and last anchors map the unit's targets onto the score's. The
    middle one (the unit's transition middle) goes `onset_weight` of the way
    from where a uniform stretch puts it toward the score's onset, within
    MAX_SLOPE_RATIO of the uniform stretch: the recorded dynamics are kept,
    the score's phasing is followed as far as they allow."""
    u0, um, u1 = (float(v) for v in unit_ms)
    s0, sm, s1 = (float(v) for v in score_ms)
    if s1 - s0 < min_gap:
        s1 = s0 + min_gap
    if u1 - u0 < min_gap:
        u1 = u0 + min_gap
    if not (u0 + min_gap < um < u1 - min_gap):
        return [u0, u1], [s0, s1]
    k = (s1 - s0) / (u1 - u0)
    natural = s0 + (um - u0) * k
    m = natural + onset_weight * (sm - natural)
    lo = s0 + (um - u0) * k / MAX_SLOPE_RATIO
    hi = s0 + (um - u0) * k * MAX_SLOPE_RATIO
    lo = max(lo, s1 - (u1 - um) * k * MAX_SLOPE_RATIO)
    hi = min(hi, s1 - (u1 - um) * k / MAX_SLOPE_RATIO)
    m = min(max(m, lo), hi) if lo <= hi else natural
    if not (s0 + min_gap < m < s1 - min_gap):
        return [u0, u1], [s0, s1]
    return [u0, um, u1], [s0, m, s1]


#: compression (unit duration / score span) from which a dikey's transition is spread over the
#: whole span, and at which it is spread fully (the holds at the targets are given up first)
SPREAD_FROM = 1.0
SPREAD_FULL = 2.0
#: the path length the hold parts of a unit keep when spread (share of the whole path per unit time)
SPREAD_FLOOR = 0.03
#: unit time step (ms) of the path-length table
SPREAD_STEP_MS = 5.0


def minimum_jerk(s):
    s = np.clip(np.asarray(s, float), 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def spread_weight(unit_ms: float, span_ms: float) -> float:
    """0 (keep the recorded dynamics) .. 1 (spread fully) from the compression unit_ms / span_ms."""
    k = float(unit_ms) / max(float(span_ms), 1.0)
    return float(min(max((k - SPREAD_FROM) / (SPREAD_FULL - SPREAD_FROM), 0.0), 1.0))


def spread_map(params: np.ndarray, u0: float, u1: float, sd, beta: float):
    """A monotone map g of take time [u0, u1] onto itself that spreads a compressed unit's motion
    over its whole span: g(u) = (1 - beta) u + beta L^-1(minimum_jerk((u - u0) / (u1 - u0))),
    L the unit's cumulative path length (parameters in standard deviations), so that with
    beta = 1 the path is travelled with a minimum-jerk speed profile over the span and the holds
    at the targets are given up. Returns (g, slope at u0, slope at u1); g(u0) = u0, g(u1) = u1."""
    if beta <= 0.0 or u1 - u0 < 2 * SPREAD_STEP_MS:
        return (lambda u: np.asarray(u, float)), 1.0, 1.0
    n = max(2, int(np.ceil((u1 - u0) / SPREAD_STEP_MS)) + 1)
    uu = u0 + (u1 - u0) * np.arange(n) / (n - 1)
    v = resample_grid(params, uu) / np.asarray(sd, float)
    dv = v[1:] - v[:-1]
    step = np.sqrt(np.sum(dv * dv, -1))
    total = float(np.sum(step))
    if total <= 1e-9:
        return (lambda u: np.asarray(u, float)), 1.0, 1.0
    lam = np.concatenate([[0.0], np.cumsum(step + SPREAD_FLOOR * total / (n - 1))])
    lam = lam / lam[-1]

    def g(u):
        u = np.asarray(u, float)
        s = (u - u0) / (u1 - u0)
        inv = np.interp(minimum_jerk(s), lam, uu)
        return np.where((s > 0.0) & (s < 1.0), (1.0 - beta) * u + beta * inv, u)

    return g, 1.0 - beta, 1.0 - beta
