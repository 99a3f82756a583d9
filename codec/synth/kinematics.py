"""Marker speed and acceleration: the yardstick for invisible joins.

input:  markers (T, N, 3) mm at a frame rate (NaN allowed);
output: per frame, the largest speed (mm/s) and acceleration (mm/s^2) over
        the markers, by central differences (the end frames repeat their
        neighbours'). The same function measures the corpus and the
        synthesis, at the same rate.
"""

from __future__ import annotations

import numpy as np


def marker_kinematics(markers, rate: int) -> tuple[np.ndarray, np.ndarray]:
    m = np.asarray(markers, float)
    if len(m) < 3:
        z = np.zeros(len(m))
        return z, z.copy()
    v = (m[2:] - m[:-2]) * (rate / 2.0)
    a = (m[2:] - 2.0 * m[1:-1] + m[:-2]) * float(rate * rate)
    sp = np.sqrt(np.sum(v * v, -1))
    ac = np.sqrt(np.sum(a * a, -1))
    sp = np.nanmax(np.where(np.isfinite(sp), sp, -np.inf), 1)
    ac = np.nanmax(np.where(np.isfinite(ac), ac, -np.inf), 1)
    sp = np.concatenate([sp[:1], sp, sp[-1:]])
    ac = np.concatenate([ac[:1], ac, ac[-1:]])
    return sp, ac
