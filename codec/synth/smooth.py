"""Anticipatory smoothing (Bailly 2002; the paper's §V A and Fig. 10).

input:  concatenated unit tracks, each unit's position in time (which unit a
        frame belongs to, and how far into it, 0..1) and the jump at the end
        of every unit (start of the next unit minus end of this one);
output: the tracks with the jump taken up gradually *within the preceding
        unit*, so that its final target coincides with the onset of the
        current one. The start of each unit is left as it is: a unit's start
        is the recorded realization of the key both units share.

The paper interpolates linearly in time (``ramp="linear"``);
``ramp="smooth"`` lets the correction in and out with zero slope
(3 s^2 - 2 s^3); ``ramp="path"`` (the synthesizer's default) applies it in
proportion to the unit's own progress from its start toward its end, so
that the corrected hand reaches the right target when the replacement would
have reached the wrong one, and does not drift during holds.
"""

from __future__ import annotations

import numpy as np

RAMPS = ("linear", "smooth", "path")


def ramp(s, kind: str = "smooth") -> np.ndarray:
    s = np.clip(np.asarray(s, float), 0.0, 1.0)
    if kind == "linear":
        return s
    if kind == "smooth":
        return s * s * (3.0 - 2.0 * s)
    if kind == "path":          # the progress is already the unit's own progress along its path
        return s
    raise ValueError(f"unknown ramp {kind!r}; use one of {', '.join(RAMPS)}")


def anticipatory(values: np.ndarray, segment: np.ndarray, progress: np.ndarray, end_jumps: np.ndarray,
                 start_jumps: np.ndarray | None = None, kind: str = "smooth") -> np.ndarray:
    """values (n, d) + ramp(progress) * end_jumps[segment] (+ (1 - ramp) * start_jumps[segment])."""
    w = ramp(progress, kind)
    out = values + w[:, None] * end_jumps[segment]
    if start_jumps is not None:
        out = out + (1.0 - w)[:, None] * start_jumps[segment]
    return out


def path_progress(values, segment, time_progress, starts, ends, sd, min_move: float = 1.0,
                  straight: tuple[float, float] = (0.4, 0.7)) -> np.ndarray:
    """How far each frame's unit has gone from its start toward its end (0..1): the projection
    of (value - start) on (end - start), in parameter standard deviations, frame by frame (so the
    same at every frame rate), never going back (a running maximum). Units that hardly move
    (less than `min_move` s.d. between their targets) keep the time progress, and so, gradually,
    do units whose path is far from straight (straightness = distance between the targets / path
    length, from straight[1] down to straight[0]): the projection of a detour or of a fit glitch
    on a short chord swings back and forth, and the correction with it."""
    out = np.asarray(time_progress, float).copy()
    segment = np.asarray(segment)
    ordered = bool(np.all(segment[1:] >= segment[:-1]))
    for i in range(len(starts)):
        if ordered:                   # the synthesizer's frames: each unit's are one run
            sel = np.arange(np.searchsorted(segment, i, "left"), np.searchsorted(segment, i, "right"))
        else:
            sel = np.nonzero(segment == i)[0]
        if len(sel) < 2:
            continue
        d = (ends[i] - starts[i]) / sd
        dd = float(np.sum(d * d))
        if np.sqrt(dd) < min_move:
            continue
        x = ((values[sel] - starts[i]) / sd)
        dx = x[1:] - x[:-1]
        length = float(np.sum(np.sqrt(np.sum(dx * dx, -1))))
        q = np.sqrt(dd) / max(length, 1e-12)
        w = min(max((q - straight[0]) / (straight[1] - straight[0]), 0.0), 1.0)
        if w <= 0.0:
            continue
        p = np.maximum.accumulate(np.clip(np.sum(x * d, -1) / dd, 0.0, 1.0))
        out[sel] = w * p + (1.0 - w) * out[sel]
    return out


def join_values(starts: np.ndarray, ends: np.ndarray, start_is_right, end_is_right=None, targets=None) -> np.ndarray:
    """The value each join takes: the next unit's start (the paper); where the next unit's first
    key (phoneme) is itself a replacement, the previous unit's end if that one is right, else
    ``targets[i]`` (a recorded realization of the key from elsewhere) when given."""
    v = starts[1:].copy()
    ok = np.asarray(start_is_right, bool)
    end_ok = np.ones(len(ends), bool) if end_is_right is None else np.asarray(end_is_right, bool)
    for i in range(len(v)):
        if ok[i + 1]:
            continue
        if end_ok[i]:
            v[i] = ends[i]
        elif targets is not None and targets[i] is not None:
            v[i] = targets[i]
    return v


def jumps(starts: np.ndarray, ends: np.ndarray, start_is_right, end_is_right=None,
          targets=None) -> tuple[np.ndarray, np.ndarray]:
    """(end jumps, start jumps) per unit so that every join lands on its join value."""
    v = join_values(starts, ends, start_is_right, end_is_right, targets)
    ej = np.zeros_like(ends)
    sj = np.zeros_like(starts)
    ej[:-1] = v - ends[:-1]
    sj[1:] = v - starts[1:]
    return ej, sj
