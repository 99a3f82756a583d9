"""The eight LPC hand shapes and the rest fist as joint-angle targets.

input: a shape number (0 = rest fist, 1-8 as in the chart) and a random
       generator for natural variation;
output: 23 joint angles (handskel.JOINTS order, radians).

Each realisation differs: every joint gets a little noise, the whole
configuration may undershoot toward the relaxed hand, and folded fingers fold
more or less. The reference finger (index for shapes 1 and 6, middle
otherwise) is in codec.chart.REFERENCE_FINGER.
"""

from __future__ import annotations

import numpy as np

from . import handskel

# finger states (mcp_flex, spread, pip, dip)
_EXT = (0.05, 0.0, 0.06, 0.05)
_FOLD = (1.35, 0.0, 1.65, 0.85)
# thumb states (cmc_flex, cmc_abd, mcp_flex, mcp_abd, ip)
_T_FOLD = (0.75, 0.55, 0.75, 0.0, 0.7)       # folded across the palm, over the folded fingers
_T_PINCH = (0.45, 0.7, 0.45, 0.05, 0.45)     # holding the folded index (shape 3)
_T_EXT = (-0.35, 0.05, 0.0, 0.0, 0.05)       # out to the side (shapes 5, 6, 7)
_T_FLAT = (0.7, 0.45, 0.6, 0.0, 0.5)         # folded into the palm under the fingers (shape 4)


def _target(thumb, fingers, spreads=(0.0, 0.0, 0.0, 0.0), wrist=(0.0, 0.0)):
    out = list(wrist) + list(thumb)
    for (fl, _, pip, dip), sp in zip(fingers, spreads):
        out += [fl, sp, pip, dip]
    return np.array(out)


TARGETS = {
    0: _target(_T_FOLD, [_FOLD] * 4, wrist=(0.15, -0.05)),
    1: _target(_T_FOLD, [_EXT, _FOLD, _FOLD, _FOLD]),
    2: _target(_T_FOLD, [_EXT, _EXT, _FOLD, _FOLD], (-0.07, 0.03, 0.0, 0.0)),
    3: _target(_T_PINCH, [(1.2, 0.0, 1.45, 0.7), _EXT, _EXT, _EXT], (0.0, 0.0, -0.02, -0.02)),
    4: _target(_T_FLAT, [_EXT] * 4, (-0.06, 0.0, 0.05, 0.12)),
    5: _target(_T_EXT, [_EXT] * 4, (0.1, 0.0, -0.08, -0.14)),
    6: _target(_T_EXT, [_EXT, _FOLD, _FOLD, _FOLD]),
    7: _target(_T_EXT, [_EXT, _EXT, _FOLD, _FOLD], (0.0, 0.0, 0.0, 0.0)),
    8: _target(_T_FOLD, [_EXT, _EXT, _FOLD, _FOLD], (0.22, -0.16, 0.0, 0.0)),
}
SHAPES = tuple(sorted(TARGETS))
#: spread of the natural variation per joint (radians)
VARIATION_SD = 0.05


def target(shape: int) -> np.ndarray:
    """The nominal joint angles of a shape (0-8)."""
    return TARGETS[int(shape)].copy()


def realize(shapes, rng: np.random.Generator, sd: float = VARIATION_SD) -> np.ndarray:
    """One natural realisation per shape: (n,) shapes -> (n, 23) angles within limits."""
    shapes = np.atleast_1d(np.asarray(shapes, dtype=int))
    base = np.stack([TARGETS[int(s)] for s in shapes])
    n = len(shapes)
    under = rng.uniform(0.0, 0.12, (n, 1))                 # undershoot toward the relaxed hand
    out = base + under * (handskel.NEUTRAL - base)
    fold = rng.normal(1.0, 0.05, (n, 1))                    # how tightly folded fingers fold
    folded = base > 0.9
    out = np.where(folded, out * fold, out)
    out = out + rng.normal(0.0, sd, out.shape)
    # the wrist wanders more than the fingers
    out[:, :2] += rng.normal(0.0, 0.08, (n, 2))
    return handskel.clip(out)


#: palm orientation at each placement, in the head frame: (finger direction, back-of-hand direction)
_ORIENT = {
    0: ((0.45, 0.25, -0.85), (0.85, -0.2, 0.45)),
    1: ((0.05, 0.25, 0.97), (1.0, 0.05, -0.05)),
    2: ((0.0, 0.72, 0.7), (1.0, 0.0, 0.0)),
    3: ((0.0, 0.82, 0.55), (1.0, 0.0, 0.1)),
    4: ((0.0, 0.5, 0.86), (1.0, 0.1, 0.0)),
    5: ((0.0, 0.93, 0.35), (1.0, 0.0, 0.15)),
}


def orientation(placement: int) -> np.ndarray:
    """Palm frame at a placement (columns: fingers, thumb side, back of the hand), head frame: the
    reference cuer's (``lab.cuer.performer``), which the decoder's preview holds the hand as."""
    fx, bz = (np.array(v, float) for v in _ORIENT[placement])
    fx /= np.linalg.norm(fx)
    bz = bz - (bz @ fx) * fx
    bz /= np.linalg.norm(bz)
    return np.stack([fx, np.cross(bz, fx), bz], -1)
