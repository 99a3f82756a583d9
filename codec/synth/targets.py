"""Targets held: every key's hand shape fully formed and held at its target; the lips shut on [p b m].

input:  concatenated and smoothed tracks (n, d) on the frame times t (ms), and
        the holds: for each target its centre (ms), its half-width (ms) and
        the value the tracks must hold there (d,);
output: the tracks equal to each target's value over its hold, and between
        two holds the units' own transition with its time compressed into the
        gap and its ends moved onto the two targets:

            x'(t) = x(tau) + (1 - s) (T_i - x(c_i)) + s (T_i+1 - x(c_i+1)),
            u = (t - (c_i + h_i)) / gap,  tau = c_i + u (c_i+1 - c_i),  s = 3u^2 - 2u^3,

        so the shape of each transition is the recorded cuer's, it starts and
        ends at rest on the held targets (the units are still at their
        targets), and nothing jumps. Before the first hold and after the last
        the correction fades in and out over ``EDGE_MS`` (the time read the
        same way, from the hold's centre).

Why: the dikeys are the corpus cuer's realizations, each a little different
and some under-formed (a thumb half out for shape 6, an index half folded for
3); at the TV tempo the hand also reaches a shape only in passing. A viewer
reads the shape in the frame or two around its target: it must be the chart's
shape, fully formed, for long enough (at least one picture at 25 fps). The
target values are the recorded realizations' mean (``Dictionary.shape_targets``,
``Dictionary.phone_targets``): the lab's own typical shape, not a generator's.

Elementwise float64 only (``np.interp`` and arithmetic): the same bytes everywhere.
"""

from __future__ import annotations

import numpy as np

#: how long a key's shape is held at its target: half of it on either side (ms), at most a
#: share of the time to the neighbouring targets
SHAPE_HOLD_MS = 40.0
#: a hold takes at most this share of the time to a neighbouring target
HOLD_SHARE = 0.3
#: no hold narrower than this half-width (ms): a 25 fps picture must fall inside it
MIN_HALF_MS = 20.0
#: the lips shut on [p b m] over this share of the consonant, at most LIP_HOLD_MS either side of its middle
LIP_SHUT = ("p", "b", "m")
LIP_SHARE = 0.4
LIP_HOLD_MS = 40.0
#: and rounded on [u o y] over this share of the vowel
LIP_ROUND = ("u", "o", "y")
ROUND_SHARE = 0.3
#: before the first and after the last hold the correction fades over this long
EDGE_MS = 150.0


#: the held interval reaches this far (ms) past the picture shown at a target, so that a picture
#: read off the analysis rate (120 Hz, 8.3 ms apart) by interpolation still holds the target
PICTURE_MARGIN_MS = 9.0


def on_picture(centres, wanted, picture_fps: int | None):
    """(centres, half-widths wanted) of holds that cover the picture on screen at each target.

    A viewer at a target's time sees the picture that began at or before it (frame
    ``floor(c * fps / 1000)``): the hold must hold there, not only around c. With
    ``picture_fps`` each hold spans [that picture's time - PICTURE_MARGIN_MS, c + PICTURE_MARGIN_MS]
    at least (and ``wanted`` either side of its new centre when that is wider); without it
    the holds are centred on the targets."""
    c = np.asarray(centres, float)
    w = np.broadcast_to(np.asarray(wanted, float), c.shape).astype(float)
    if not picture_fps or len(c) == 0:
        return c, w
    f = np.floor(c * picture_fps / 1000.0 + 1e-9) * 1000.0 / picture_fps
    mid = (f + c) / 2.0
    return mid, np.maximum(w, (c - f) / 2.0 + PICTURE_MARGIN_MS)


def half_widths(centres, wanted) -> np.ndarray:
    """Each hold's half-width: as wanted, at most HOLD_SHARE of the time to either neighbour, and at
    least MIN_HALF_MS where the neighbours leave room for it (never more than half the gap)."""
    c = np.asarray(centres, float)
    w = np.broadcast_to(np.asarray(wanted, float), c.shape).copy()
    if len(c) == 0:
        return w
    gaps = np.diff(c)
    left = np.concatenate([[np.inf], gaps])
    right = np.concatenate([gaps, [np.inf]])
    room = np.minimum(left, right)
    h = np.minimum(w, HOLD_SHARE * room)
    h = np.maximum(h, np.minimum(MIN_HALF_MS, w))
    return np.minimum(h, 0.45 * room)


def hold(values: np.ndarray, t: np.ndarray, centres, halves, targets) -> np.ndarray:
    """The tracks through every target, held over [c - h, c + h] (see the module doc)."""
    x = np.asarray(values, float)
    t = np.asarray(t, float)
    c = np.asarray(centres, float)
    if len(c) == 0:
        return x.copy()
    order = np.argsort(c, kind="stable")
    c, h = c[order], np.asarray(halves, float)[order]
    tg = np.asarray(targets, float)[order]
    d = x.shape[1]

    def at(times):
        times = np.asarray(times, float)
        return np.stack([np.interp(times, t, x[:, j]) for j in range(d)], -1)

    delta = tg - at(c)                                     # what each target needs at its centre
    out = x.copy()
    # before the first hold, after the last: the correction fades in / out, the time read from the
    # hold's centre (as between two holds), so that the edge of the hold joins without a step
    a0, b1 = c[0] - h[0], c[-1] + h[-1]
    pre = (t < a0) & (t > a0 - EDGE_MS)
    if np.any(pre):
        u = (t[pre] - (a0 - EDGE_MS)) / EDGE_MS
        tau = (a0 - EDGE_MS) + u * (c[0] - (a0 - EDGE_MS))
        out[pre] = at(tau) + _smooth(u)[:, None] * delta[0]
    post = (t > b1) & (t < b1 + EDGE_MS)
    if np.any(post):
        u = ((b1 + EDGE_MS) - t[post]) / EDGE_MS
        tau = (b1 + EDGE_MS) - u * ((b1 + EDGE_MS) - c[-1])
        out[post] = at(tau) + _smooth(u)[:, None] * delta[-1]
    for i in range(len(c)):
        inside = (t >= c[i] - h[i]) & (t <= c[i] + h[i])
        out[inside] = tg[i]
        if i + 1 == len(c):
            break
        b, a = c[i] + h[i], c[i + 1] - h[i + 1]
        sel = (t > b) & (t < a)
        if not np.any(sel) or a <= b:
            continue
        u = (t[sel] - b) / (a - b)
        tau = c[i] + u * (c[i + 1] - c[i])
        s = _smooth(u)[:, None]
        out[sel] = at(tau) + (1.0 - s) * delta[i] + s * delta[i + 1]
    return out


def _smooth(u) -> np.ndarray:
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)
