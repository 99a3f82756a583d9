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


class CorpusKinematics:
    """The yardstick for joins, accumulated over recordings: the per-frame largest speed and
    acceleration of the markers *as recorded* (noise, gaps as NaN, mislabelled frames and all),
    by the same differences at the same rate as the synthesis, pooled over all the frames of all
    the recordings added."""

    def __init__(self, rate: int):
        self.rate = int(rate)
        self.speed: list[np.ndarray] = []
        self.accel: list[np.ndarray] = []

    def add(self, markers) -> None:
        sp, ac = marker_kinematics(markers, self.rate)
        ok = np.isfinite(sp) & np.isfinite(ac)
        self.speed.append(sp[ok])
        self.accel.append(ac[ok])

    def figures(self) -> dict:
        sp, ac = np.concatenate(self.speed), np.concatenate(self.accel)
        return {"corpus_speed_p999_mm_s": float(np.percentile(sp, 99.9)),
                "corpus_accel_p999_mm_s2": float(np.percentile(ac, 99.9)),
                "corpus_speed_max_mm_s": float(sp.max()), "corpus_accel_max_mm_s2": float(ac.max()),
                "corpus_frames": int(len(sp)), "corpus_sentences": len(self.speed),
                "corpus_kinematics": "recorded markers, pooled over all frames of all corpus 3 sentences, "
                                     f"central differences at {self.rate} Hz, largest over the visible markers"}
