"""P-layer distortion through the cuer models: mean marker error in mm.

input: a loaded cuer model set (``codec.cuer.models.load()``: ``.hand.generate(pmH, paH)``
and ``.face.generate(pmF, paF)`` -> markers in mm) and two parameter tracks
(frames, 29); output: the mean Euclidean distance between the markers the two
tracks give, over frames and markers (hand and face together).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .player import GROUPS

_SL = {}
_a = 0
for _name, _n in GROUPS:
    _SL[_name] = slice(_a, _a + _n)
    _a += _n


def markers(models, x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, float)
    if hasattr(models, "generate"):
        return np.asarray(models.generate(x), float).reshape(len(x), -1, 3)
    h = np.asarray(models.hand.generate(x[:, _SL["hand_motion"]], x[:, _SL["hand_shape"]]), float)
    f = np.asarray(models.face.generate(x[:, _SL["head"]], x[:, _SL["face"]]), float)
    return np.concatenate([h.reshape(len(x), -1, 3), f.reshape(len(x), -1, 3)], axis=1)


def sensitivity(models, track: np.ndarray, every: int = 25) -> np.ndarray:
    """Mean marker displacement (mm, over all 113 markers) per unit of each parameter, around the
    poses of ``track`` (forward differences)."""
    p0 = np.asarray(track, float)[::every]
    base = markers(models, p0)
    out = np.zeros(p0.shape[1])
    for j in range(p0.shape[1]):
        d = max(1e-3, 1e-3 * float(np.std(track[:, j])))
        q = p0.copy()
        q[:, j] += d
        out[j] = float(np.linalg.norm(markers(models, q) - base, axis=2).mean()) / d
    return out


def marker_error_fn(models) -> Callable[[np.ndarray, np.ndarray], float]:
    def err(ref: np.ndarray, dec: np.ndarray) -> float:
        ok = ~np.isnan(dec).any(axis=1)
        a, b = markers(models, ref[ok]), markers(models, dec[ok])
        return float(np.linalg.norm(a - b, axis=2).mean())
    return err
