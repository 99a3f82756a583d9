"""Kinematic limit: undershoot where the synthesis would move faster than the corpus cuer.

input:  parameter tracks (n, 29) at 120 Hz, the models (parameters -> markers),
        the largest marker speed (mm/s) and acceleration (mm/s^2) allowed;
output: the tracks, low-passed in time only around the frames where the
        markers' speed or acceleration (``kinematics.marker_kinematics``, the
        yardstick of the bench) would exceed the limits, and only as much as
        needed: the hand then undershoots a target it has no time to reach,
        as a human cuer does at a fast rate, instead of jumping to it.

Where the score leaves a dikey less time than any recorded motion took
(a lone consonant's key 40 ms after the previous target at a TV tempo), no
warp can keep the speed down and still stop on both targets: the smoothing
level (a Gaussian of LEVEL_MS more standard deviation per level) is raised
step by step over the offending frames, with a cosine taper of TAPER_MS on
either side, until the markers are within the limits or MAX_LEVEL is
reached.

Determinism: the markers (BLAS) only decide *where* and *how much* to
smooth, through comparisons with the limits, a margin away from them; the
smoothing itself is elementwise float64 (explicit taps, no np.convolve,
which calls BLAS dot), so the same inputs give the same bytes.
"""

from __future__ import annotations

import math

import numpy as np


#: the smoothing level's step: each level adds this much standard deviation (ms) to the Gaussian
LEVEL_MS = 5.0
MAX_LEVEL = 16
#: a raised level covers the offending frames plus the Gaussian's reach, then tapers off over this
TAPER_MS = 80.0
#: aim this far below the limits (share of them)
MARGIN = 0.97
MAX_ROUNDS = 24


def gaussian(params: np.ndarray, sigma_frames: float) -> np.ndarray:
    """Gaussian low-pass along time, the ends held (explicit taps: elementwise, deterministic)."""
    p = np.asarray(params, float)
    if sigma_frames <= 0.0 or len(p) < 2:
        return p.copy()
    r = max(1, int(math.ceil(3.0 * sigma_frames)))
    w = [math.exp(-0.5 * (k / sigma_frames) ** 2) for k in range(-r, r + 1)]
    tot = math.fsum(w)
    w = [x / tot for x in w]
    n = len(p)
    pad = np.concatenate([np.repeat(p[:1], r, 0), p, np.repeat(p[-1:], r, 0)])
    out = w[0] * pad[0:n]
    for k in range(1, 2 * r + 1):
        out = out + w[k] * pad[k:k + n]
    return out


def _taper(n: int, a: int, b: int, reach: int, taper: int) -> tuple[slice, np.ndarray]:
    """(frames, weights): 1 on [a - reach, b + reach], falling to 0 by a raised cosine over `taper`
    frames either side (the weights of the frames of the slice; 0 elsewhere)."""
    lo, hi = a - reach, b + reach
    s0, s1 = max(0, lo - taper), min(n, hi + taper + 1)
    i = np.arange(s0, s1, dtype=float)
    d = np.maximum(np.maximum(lo - i, i - hi), 0.0)
    w = np.where(d >= taper, 0.0, 0.5 + 0.5 * np.cos(np.pi * np.minimum(d / max(taper, 1), 1.0)))
    return slice(s0, s1), w


def _kinematics2(m: np.ndarray, idx: np.ndarray | None, rate: int) -> tuple[np.ndarray, np.ndarray]:
    """Squared largest speed and acceleration over the markers at interior frames idx (all of them
    if None): the differences of ``kinematics.marker_kinematics``, squared (no square roots)."""
    if idx is None:
        a, b, c = m[:-2], m[1:-1], m[2:]
    else:
        a, b, c = m[idx - 1], m[idx], m[idx + 1]
    v = c - a
    w = (c - b) - (b - a)
    v2 = np.einsum("ijk,ijk->ij", v, v).max(-1)
    w2 = np.einsum("ijk,ijk->ij", w, w).max(-1)
    return v2 * (rate / 2.0) ** 2, w2 * float(rate * rate) ** 2


class Report:
    def __init__(self):
        self.rounds = 0
        self.frames_smoothed = 0
        self.max_level = 0.0
        self.within = True


def _raised(lev: np.ndarray, idx: np.ndarray, taper: int, max_level: int, step: float) -> np.ndarray | None:
    """The smoothing levels one step up over each run of offending frames ``idx`` (closer than the
    taper: one run), tapered at its ends; None when every run is at ``max_level`` already."""
    n = len(lev)
    cuts = np.nonzero(np.diff(idx) > taper)[0]
    runs = zip(np.r_[idx[0], idx[cuts + 1]], np.r_[idx[cuts], idx[-1]])
    new = lev.copy()
    raised = False
    for a, b in runs:
        cur = float(lev[a:b + 1].max())
        if cur >= max_level:
            continue
        want = min(float(max_level), math.floor(cur) + 1.0)
        reach = int(math.ceil(3.0 * want * LEVEL_MS / step)) + 1
        sl, w = _taper(n, int(a), int(b), reach, taper)
        new[sl] = np.maximum(new[sl], want * w)
        raised = True
    return new if raised else None


def _blend(lev: np.ndarray, level, max_level: int, p0: np.ndarray) -> np.ndarray:
    """Each frame between the two whole smoothing levels around its own (``level(k)``: the tracks
    smoothed at level k)."""
    lo = np.floor(lev).astype(np.int64)
    frac = (lev - lo)[:, None]
    nxt = np.empty_like(p0)
    for k in np.unique(lo).tolist():
        sel = lo == k
        a_, b_ = level(k), level(k + 1) if k < max_level else level(k)
        nxt[sel] = (1.0 - frac[sel]) * a_[sel] + frac[sel] * b_[sel]
    return nxt


def limit(params: np.ndarray, rate: int, generate, speed_max: float, accel_max: float,
          margin: float = MARGIN, max_level: int = MAX_LEVEL, report: Report | None = None,
          cols=None, watch=None) -> np.ndarray:
    """The tracks with the least smoothing (in levels) that keeps the markers within the limits.

    cols: the columns that may be smoothed (default all); the others are kept as they are.
    watch: the markers whose speed and acceleration are held to the limits (default all).
    The synthesizer smooths the hand's travel and the head (cols), judged on the markers they
    carry (the back of the hand, the face): the fingers' own motion is the hand shape's, which
    it never smooths (where the tempo does not allow both, the shape wins)."""
    p0 = np.asarray(params, float)
    keep = None
    if cols is not None:
        keep = np.ones(p0.shape[1], bool)
        keep[np.asarray(cols)] = False
    n = len(p0)
    rep = report if report is not None else Report()
    if n < 3:
        return p0.copy()
    vmax, amax = margin * float(speed_max), margin * float(accel_max)
    step = 1000.0 / rate
    taper = int(round(TAPER_MS / step))
    levels: dict[int, np.ndarray] = {0: p0}

    def level(k: int) -> np.ndarray:
        if k not in levels:
            levels[k] = gaussian(p0, k * LEVEL_MS / step)
            if keep is not None:
                levels[k][:, keep] = p0[:, keep]
        return levels[k]

    lev = np.zeros(n)
    out = p0
    watched = slice(None) if watch is None else np.asarray(watch)
    m = np.asarray(generate(out), float)[:, watched]
    sp2, ac2 = np.empty(n), np.empty(n)

    def update(idx):
        if idx is None:
            sp2[1:-1], ac2[1:-1] = _kinematics2(m, None, rate)
        else:
            sp2[idx], ac2[idx] = _kinematics2(m, idx, rate)
        sp2[0], ac2[0], sp2[-1], ac2[-1] = sp2[1], ac2[1], sp2[-2], ac2[-2]

    update(None)
    v2, a2 = vmax * vmax, amax * amax
    for rnd in range(MAX_ROUNDS):
        bad = (sp2 > v2) | (ac2 > a2)
        if not np.any(bad):
            break
        rep.rounds = rnd + 1
        new = _raised(lev, np.nonzero(bad)[0], taper, max_level, step)
        if new is None:
            break
        lev = new
        nxt = _blend(lev, level, max_level, p0)
        changed = np.nonzero(np.any(nxt != out, 1))[0]
        out = nxt
        if len(changed):
            m[changed] = np.asarray(generate(out[changed]), float)[:, watched]
            near = np.unique(np.clip(np.concatenate([changed - 1, changed, changed + 1]), 1, n - 2))
            update(near)
    sp, ac = np.sqrt(sp2), np.sqrt(ac2)
    rep.within = bool(np.all(sp <= float(speed_max)) and np.all(ac <= float(accel_max)))
    rep.frames_smoothed = int(np.count_nonzero(lev > 0))
    rep.max_level = float(lev.max())
    return out
