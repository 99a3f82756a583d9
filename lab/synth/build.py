"""Building the synthesizer's unit dictionary (``codec.synth.dictionary.Dictionary``) from the
reference cuer's recordings: the models fitted to every ``STRIDE``-th frame of corpus 3 (cued
sentences: dikeys and diphones) and corpus 2 (face only: diphones), cleaned as a lab cleans
fitted tracks, with the corpus's kinematic figures. ``cuecast synth build`` runs
``build_reference``; its output ships as ``codec/data/synth/units.npz``.
"""

from __future__ import annotations

from typing import Callable, Iterable

import numpy as np

from codec import chart, rng as crng
from codec.cuer import N_PARAMS, RATE_HZ, models as cmodels
from codec.cuer.fitting import single_thread
from codec.errors import ModelError
from codec.synth.dictionary import FIT_ITERS_FACE, FIT_ITERS_HAND, STEP_MS, STRIDE, Dictionary, Take, models_fingerprint
from codec.synth.kinematics import CorpusKinematics, marker_kinematics
from codec.synth.warp import resample_grid

from lab.cuer import corpus


def fit_take(models, rec, has_hand: bool = True) -> Take:
    """A recording -> a Take: the models fitted to every STRIDE-th frame of its markers."""
    if rec.rate_hz != RATE_HZ:
        raise ModelError(f"{rec.name}: recorded at {rec.rate_hz} Hz, the dictionary is built from {RATE_HZ} Hz recordings")
    m = np.asarray(rec.markers[::STRIDE], float)
    p = np.zeros((len(m), N_PARAMS))
    with single_thread():
        if has_hand:
            p[:, :17] = models.hand.fit(m[:, :50], iters=FIT_ITERS_HAND)
        p[:, 17:] = models.face.fit(m[:, 50:], iters=FIT_ITERS_FACE)
    p = clean_track(p)
    keys = [(int(k.shape), int(k.placement), int(k.shape_target_ms), int(k.placement_target_ms)) for k in rec.keys] \
        if has_hand else []
    ph = [(chart.normalize(q.symbol), int(q.start_ms), int(q.end_ms), int(q.group)) for q in rec.phonemes]
    return Take(rec.name, p, has_hand, keys, ph)


def clean_track(p: np.ndarray) -> np.ndarray:
    """What a lab does to fitted tracks before cutting units: a 3-tap median (single-frame fit
    failures where the hand is mostly hidden, at rest) then a [1 2 1]/4 low-pass."""
    if len(p) < 3:
        return p
    q = np.concatenate([p[:1], p, p[-1:]])
    med = np.median(np.stack([q[:-2], q[1:-1], q[2:]]), 0)
    q = np.concatenate([med[:1], med, med[-1:]])
    return 0.25 * q[:-2] + 0.5 * q[1:-1] + 0.25 * q[2:]


def build(models, cued: Iterable, face_only: Iterable = (), progress: Callable[[int], None] | None = None,
          meta: dict | None = None) -> Dictionary:
    """A dictionary from cued recordings (corpus 3) and face-only recordings (corpus 2)."""
    takes = []
    ck = CorpusKinematics(RATE_HZ)
    for rec in cued:
        takes.append(fit_take(models, rec, True))
        ck.add(rec.markers)
        if progress:
            progress(1)
    for rec in face_only:
        takes.append(fit_take(models, rec, False))
        if progress:
            progress(1)
    if not any(t.has_hand and len(t.keys) > 1 for t in takes):
        raise ModelError("no cued recordings with labelled key targets: nothing to cut dikeys from")
    info = dict(meta or {})
    info["models_fingerprint"] = models_fingerprint(models)
    info.update(corpus_kinematics(models, [t for t in takes if t.has_hand]))
    info.update(ck.figures())
    return Dictionary(takes, info)


def corpus_kinematics(models, takes, rate: int = RATE_HZ) -> dict:
    """The 99.9th percentiles of the per-frame largest marker speed and acceleration of the
    fitted, cleaned tracks as the models reproduce them (``units_*``: the units' own motion, a
    stricter yardstick than the recordings, whose figures ``kinematics.CorpusKinematics`` gives)."""
    sp, ac = [], []
    for t in takes:
        times = np.arange(0, (len(t.params) - 1) * STEP_MS + 1, 1000 / rate)
        p = resample_grid(t.params, times)
        s, a = marker_kinematics(models.generate(p), rate)
        sp.append(s), ac.append(a)
    sp, ac = np.concatenate(sp), np.concatenate(ac)
    return {"units_speed_p999_mm_s": float(np.percentile(sp, 99.9)),
            "units_accel_p999_mm_s2": float(np.percentile(ac, 99.9)),
            "units_speed_max_mm_s": float(sp.max()), "units_accel_max_mm_s2": float(ac.max())}


def build_reference(key: bytes | None = None, sentences=None, models=None, progress=None, out=None,
                    checkpoint_every: int = 0) -> Dictionary:
    """The reference cuer's dictionary: corpus 3 (the given sentences, default all 238) and corpus 2.

    With `out` and `checkpoint_every`, a dictionary of the sentences done so
    far is written every that many sentences (a long build can be used early)."""
    key = crng.DEFAULT_KEY if key is None else key
    models = cmodels.load() if models is None else models
    idx = list(range(len(corpus.sentences()))) if sentences is None else [int(i) for i in sentences]
    meta = {"source": "reference cuer", "sentences": idx, "models_fingerprint": models_fingerprint(models),
            "key_hash": crng.seed_bytes(key, "synth-dictionary", size=8).hex()}
    face_takes = [fit_take(models, r, False) for r in corpus.corpus2(key)]
    if progress:
        progress(0)
    takes = []
    ck = CorpusKinematics(RATE_HZ)
    for n, rec in enumerate(corpus.corpus3(idx, key), 1):
        takes.append(fit_take(models, rec, True))
        ck.add(rec.markers)
        if progress:
            progress(1)
        if out is not None and checkpoint_every and n % checkpoint_every == 0 and n < len(idx):
            part = dict(meta, sentences=idx[:n])
            Dictionary(takes + face_takes, dict(part, **corpus_kinematics(models, takes), **ck.figures())).save(out)
    d = Dictionary(takes + face_takes, dict(meta, **corpus_kinematics(models, takes), **ck.figures()))
    if out is not None:
        d.save(out)
    return d
