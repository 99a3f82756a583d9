"""Training the hand and face models (``codec.cuer.models.Models``) from corpora or C3D
recordings, and measuring them on recordings with ground truth (``evaluate``).
"""

from __future__ import annotations

from typing import Callable, Iterable

import numpy as np

from codec import rng as crng
from codec.cuer.fitting import single_thread
from codec.cuer.models import Models
from codec.errors import ModelError

from . import corpus
from .facemodel import train as train_face
from .handmodel import train as train_hand


def train_from_recordings(hand_recs, face_recs, motion_recs, log=None, meta=None) -> Models:
    """Models from recordings: hand model from `hand_recs`, face model from `face_recs`;
    the rigid-motion PCAs from `motion_recs` (the cued sentences)."""
    hand_recs, face_recs, motion_recs = list(hand_recs), list(face_recs), list(motion_recs)
    hm = np.concatenate([r.markers[:, :50] for r in hand_recs]) if hand_recs else None
    fm = np.concatenate([r.markers[:, 50:] for r in face_recs]) if face_recs else None
    mot = [r for r in motion_recs if np.isfinite(r.markers[:, :50]).any() and np.isfinite(r.markers[:, 50:]).any()]
    mh = np.concatenate([r.markers[:, :50] for r in mot]) if mot else hm
    mf = np.concatenate([r.markers[:, 50:] for r in mot]) if mot else fm
    if hm is None or not np.isfinite(hm).any():
        raise ModelError("no hand markers in the training recordings (labels hand:<name>); nothing to train the hand model on")
    if fm is None or not np.isfinite(fm).any():
        raise ModelError("no face markers in the training recordings (labels face:<name>); nothing to train the face model on")
    with single_thread():
        hand = train_hand(hm, mh, log=log)
        face = train_face(fm, mf, log=log)
    info = dict(meta or {})
    info.update(n_hand_frames=int(len(hm)), n_face_frames=int(len(fm)),
                n_hand_train=int(hand.a["n_train"]), n_face_train=int(face.a["n_train"]))
    return Models(hand, face, info)


def train_reference(key: bytes = crng.DEFAULT_KEY, n_train: int = corpus.N_TRAIN_SENTENCES,
                    progress: Callable[[int], None] | None = None, log=None, sentences=None) -> Models:
    """Models of the reference cuer: corpora 1 and 2 plus the first `n_train` sentences of corpus 3."""
    c1 = corpus.corpus1(key)
    c2 = corpus.corpus2(key)
    idx = range(n_train) if sentences is None else sentences
    c3 = []
    for r in corpus.corpus3(idx, key):
        c3.append(r)
        if progress:
            progress(1)
    return train_from_recordings(c1 + c3, c2 + c3, c3, log=log,
                                 meta={"source": "reference cuer", "key_hash": crng.seed_bytes(key, "models", size=8).hex(),
                                       "train_sentences": [int(i) for i in idx]})


def hide_share(markers, share: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """Hide `share` of each frame's visible markers at random: (markers with more NaN, mask of the hidden)."""
    m = np.array(markers, float)
    vis = np.isfinite(m).all(-1)
    u = rng.random(vis.shape)
    u[~vis] = 2.0
    k = np.floor(vis.sum(1) * share).astype(int)
    order = np.argsort(u, 1)
    ranks = np.empty_like(order)
    np.put_along_axis(ranks, order, np.arange(vis.shape[1])[None].repeat(len(m), 0), 1)
    hidden = ranks < k[:, None]
    m[hidden] = np.nan
    return m, hidden


def evaluate(models: Models, recordings: Iterable, stride: int = 6, missing_share: float = 0.2,
             key: bytes = crng.DEFAULT_KEY, progress=None) -> dict:
    """Mean absolute (Euclidean) marker error against the ground truth.

    For every recording: the models are fitted to the recorded markers (noise,
    occlusion, mislabelled markers and all) on every `stride`-th frame; the
    error is taken at the markers that were seen (``*_mae_mm``), then again
    with `missing_share` of each frame's seen markers hidden, at the hidden
    ones (``*_missing_mae_mm``). Per-sentence means and spreads feed Fig. 5.
    """
    per = []
    acc = {k: [0.0, 0] for k in ("hand", "face", "hand_missing", "face_missing", "hand_raw", "face_raw")}
    for i, rec in enumerate(recordings):
        obs = rec.markers[::stride].astype(float)
        tru = rec.truth["markers"][::stride].astype(float)
        g = crng.generator(key, "models-evaluate-hide", i)
        row = {"name": rec.name, "frames": int(len(obs))}
        for part, sl, model in (("hand", slice(0, 50), models.hand), ("face", slice(50, 113), models.face)):
            o, t = obs[:, sl], tru[:, sl]
            seen = np.isfinite(o).all(-1)
            rec_m = model.reconstruct(o)
            e = np.linalg.norm(rec_m - t, axis=-1)
            raw = np.linalg.norm(o - t, axis=-1)
            o2, hid = hide_share(o, missing_share, g)
            e2 = np.linalg.norm(model.reconstruct(o2) - t, axis=-1)
            fe = np.array([e[j][seen[j]].mean() for j in range(len(e)) if seen[j].any()])
            row.update({f"{part}_mae_mm": float(e[seen].mean()), f"{part}_sd_mm": float(fe.std()),
                        f"{part}_missing_mae_mm": float(e2[hid].mean()) if hid.any() else float("nan")})
            for k, v in ((part, e[seen]), (f"{part}_missing", e2[hid]), (f"{part}_raw", raw[seen])):
                acc[k][0] += float(v.sum())
                acc[k][1] += int(v.size)
        per.append(row)
        if progress:
            progress(1)
    res = {f"{k}_mae_mm": (s / n if n else float("nan")) for k, (s, n) in acc.items()}
    out = {
        "hand_mae_mm": res["hand_mae_mm"], "face_mae_mm": res["face_mae_mm"],
        "hand_missing_mae_mm": res["hand_missing_mae_mm"], "face_missing_mae_mm": res["face_missing_mae_mm"],
        "hand_raw_error_mm": res["hand_raw_mae_mm"], "face_raw_error_mm": res["face_raw_mae_mm"],
        "hand_variance_explained": models.hand.variance_explained,
        "face_variance_explained": models.face.variance_explained,
        "frame_stride": stride, "missing_share": missing_share,
        "n_sentences": len(per), "n_frames": int(sum(r["frames"] for r in per)),
        "per_sentence": per,
    }
    return out
