"""The 113 markers of a cuer, in the order cuecast reads, writes and models them: the 50 of the
hand (``handskel.MARKERS``) then the 63 of the face (``faceskel.MARKERS``), labelled
``hand:<name>`` / ``face:<name>`` in C3D files; and a ``Recording`` of them (what ``c3d_io``
reads and writes, and what the laboratory's corpora are made of).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..score import KeyGesture, PhonemeTime
from . import RATE_HZ, faceskel, handskel

MARKERS = tuple(f"hand:{n}" for n in handskel.MARKERS) + tuple(f"face:{n}" for n in faceskel.MARKERS)
N_MARKERS = len(MARKERS)
HAND = slice(0, handskel.N_MARKERS)
FACE = slice(handskel.N_MARKERS, N_MARKERS)


@dataclass
class Recording:
    name: str
    markers: np.ndarray                  # (T, N, 3) float32, NaN = not seen
    labels: tuple[str, ...]
    rate_hz: int = RATE_HZ
    truth: dict = field(default_factory=dict)    # evaluation only
    phonemes: list[PhonemeTime] = field(default_factory=list)
    keys: list[KeyGesture] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return len(self.markers)
