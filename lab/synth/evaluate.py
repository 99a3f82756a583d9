"""How good is a synthesis: the recognizer on the synthesized markers, and the kinematics.

input:  Tracks at 120 Hz (the recognizer's rate), the models, a recognizer
        (``codec.cuer.recognize``, trained on the labelled targets of corpus
        3 recordings: it never sees the synthesizer);
output: the intended keys, the keys recognized at their targets, shape and
        placement accuracy, the largest marker speed and acceleration and
        how they compare with the corpus's 99.9th percentiles.
"""

from __future__ import annotations

import numpy as np

from codec.cuer import RATE_HZ
from codec.synth.kinematics import marker_kinematics

#: corpus 3 sentences the default recognizer is trained on (their labelled targets)
RECOGNIZER_SENTENCES = tuple(range(0, 24))
_RECOGNIZER: dict = {}


def recognizer(key: bytes | None = None, sentences=None, models=None):
    """The recognizer of codec.cuer.recognize: the shipped one if it has ``load()``, else trained
    on the labelled targets of corpus 3 recordings, the hand regularized by the models as the
    recognizer's own analysis does (kept for the process)."""
    from codec.cuer import recognize
    if hasattr(recognize, "load"):
        try:
            return recognize.load()
        except Exception:           # no shipped recognizer yet: train one below
            pass
    from codec import rng as crng
    from lab.cuer import corpus, recognize as lab_recognize
    key = crng.DEFAULT_KEY if key is None else key
    sentences = RECOGNIZER_SENTENCES if sentences is None else sentences
    if models is None:
        from codec.cuer import models as cmodels
        models = cmodels.load()
    ck = (key, tuple(sentences))
    if ck not in _RECOGNIZER:
        _RECOGNIZER[ck] = lab_recognize.train(corpus.corpus3(sentences, key), models)
    return _RECOGNIZER[ck]


#: a placement (or shape) the recognizer finds for less than this is a transit, not a gesture: the
#: real cuer's readings of its keys last 100 ms or more in 99 % of cases (corpus 3 sentences 24-47,
#: the recognizer's held-out recordings), its transits 33 ms at the median
MIN_GESTURE_MS = 60


def reading(classes, rate: int, min_ms: float = MIN_GESTURE_MS) -> list[int]:
    """The sequence of classes a frame-wise recognition reads as gestures: runs of one class
    shorter than min_ms are transits and do not count; equal neighbours then merge."""
    runs: list[list[int]] = []
    for v in np.asarray(classes).tolist():
        if runs and runs[-1][0] == v:
            runs[-1][1] += 1
        else:
            runs.append([int(v), 1])
    out: list[int] = []
    for c, n in runs:
        if n * 1000.0 / rate >= min_ms and (not out or out[-1] != c):
            out.append(c)
    return out


def transits(readings) -> dict[tuple[int, int], set[int]]:
    """The classes read *between* two successive keys (a, b): from readings [(a, b, reading of the
    frames from a's target to b's target)], those that start with a and end with b (the keys
    themselves recognized); what the real cuer is read passing on its way from a to b."""
    out: dict[tuple[int, int], set[int]] = {}
    for a, b, r in readings:
        if a == b or not r or r[0] != a or r[-1] != b:
            continue
        out.setdefault((int(a), int(b)), set()).update(int(c) for c in r[1:-1])
    return out


def reads_as(reading, intended, allowed: dict | None = None) -> bool:
    """True if a reading is the intended sequence, with between two intended classes (a, b) only
    classes in allowed[(a, b)] (the transits the real cuer is read making there, ``transits``)."""
    allowed = allowed or {}
    want = [int(v) for v in intended]
    if not want or not reading or int(reading[0]) != want[0]:
        return False
    j = 0
    for c in list(reading)[1:]:
        c = int(c)
        if j + 1 < len(want) and c == want[j + 1]:
            j += 1
        elif j + 1 < len(want) and c in allowed.get((want[j], want[j + 1]), ()):
            continue
        else:
            return False
    return j == len(want) - 1


def recognize_keys(tracks, markers, rec) -> tuple[list[list[int]], list[list[int]], np.ndarray, np.ndarray]:
    """(intended, recognized) [shape, placement] at each key's target, and the probabilities per frame."""
    if tracks.fps != RATE_HZ:
        raise ValueError(f"recognition runs on {RATE_HZ} Hz tracks, these are {tracks.fps} fps")
    ps, pp = rec.probabilities(markers, stride=1)[:2]
    intended, found = [], []
    n = len(markers)
    for k in tracks.keys:
        i = int(round(k.placement_target_ms * RATE_HZ / 1000))
        j = int(round(k.shape_target_ms * RATE_HZ / 1000))
        if not (0 <= i < n and 0 <= j < n):
            continue
        intended.append([int(k.shape), int(k.placement)])
        found.append([int(ps[j].argmax()), int(pp[i].argmax())])
    return intended, found, ps, pp


def report(tracks, models, rec, corpus_meta: dict | None = None) -> dict:
    """The `cuecast synth --json` figures for 120 Hz tracks."""
    m = tracks.markers(models)
    intended, found, _, _ = recognize_keys(tracks, m, rec)
    sp, ac = marker_kinematics(m, tracks.fps)
    n = max(len(intended), 1)
    out = {
        "keys_intended": intended,
        "keys_recognized": found,
        "shape_accuracy": sum(a[0] == b[0] for a, b in zip(intended, found)) / n,
        "placement_accuracy": sum(a[1] == b[1] for a, b in zip(intended, found)) / n,
        "max_speed_mm_s": float(sp.max()) if len(sp) else 0.0,
        "max_accel_mm_s2": float(ac.max()) if len(ac) else 0.0,
    }
    # the hand's travel and the head (the back of the hand and the face: what the kinematic limit holds to
    # the corpus), apart from the fingers' own motion (the hand shape, held fully formed at its targets)
    from codec.synth.synthesizer import TRAVEL_MARKERS
    tsp, tac = marker_kinematics(m[:, TRAVEL_MARKERS], tracks.fps)
    out["max_travel_speed_mm_s"] = float(tsp.max()) if len(tsp) else 0.0
    out["max_travel_accel_mm_s2"] = float(tac.max()) if len(tac) else 0.0
    if corpus_meta:
        for k in ("corpus_speed_p999_mm_s", "corpus_accel_p999_mm_s2"):
            if k in corpus_meta:
                out[k] = corpus_meta[k]
    out["dikeys_replaced"] = [list(r) for r in tracks.replacements]
    return out
