"""The recognizer's training and the paper's analysis of labelled recordings (Tables I-III,
Figs. 6-9); the recognizer itself (features, Gaussians, ``probabilities``, ``load``) is
``codec.cuer.recognize``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from codec import rng as crng
from codec.cuer.recognize import (COMPETITION, COMPETITIONS, N_PLACEMENTS, N_SHAPES, POOLING, _H, Gaussians,
                                  HeadFrame, Recognizer, fill_gaps, regularize, shape_features, stride_frames,
                                  tips_in_head)
from codec.errors import ModelError

from . import corpus


def target_frames(rec, articulator: str = "placement") -> list[tuple[int, int, int, object]]:
    """(frame, shape, placement, key) at the labelled target of every key of a recording
    (the shape's or the placement's target)."""
    out = []
    n = len(rec.markers)
    for k in rec.keys:
        i = int(round(getattr(k, f"{articulator}_target_ms") * rec.rate_hz / 1000))
        if 0 <= i < n:
            out.append((i, int(k.shape), int(k.placement), k))
    return out


def train(recordings, models=None, pooling: float = POOLING) -> Recognizer:
    """Gaussian models from the labelled target frames of training recordings (`pooling`: see
    Gaussians.train; 1, pooled, by default)."""
    recs = list(recordings)
    head = HeadFrame.from_markers(np.concatenate([fill_gaps(r.markers[::10]) for r in recs]))
    xs, ys, xp, yp = [], [], [], []
    for r in recs:
        tg = target_frames(r)
        if not tg:
            continue
        ts = target_frames(r, "shape")
        idx = np.array([t[0] for t in tg])
        ids = np.array([t[0] for t in ts])
        both = regularize(r.markers, models, np.r_[idx, ids])
        tips = tips_in_head(both[:len(idx)], head)
        f = shape_features(both[len(idx):])
        for j, (_, s, p, _) in enumerate(tg):
            xp.append(tips[j, 0 if s in (1, 6) else 1]), yp.append(p)
        for j, (_, s, _p, _) in enumerate(ts):
            xs.append(f[j]), ys.append(s)
    if not xs:
        raise ModelError("no labelled targets in the training recordings (keys with target times are needed)")
    return Recognizer(Gaussians.train(np.array(xs), np.array(ys), range(N_SHAPES), pooling=pooling),
                      Gaussians.train(np.array(xp), np.array(yp), range(N_PLACEMENTS), pooling=pooling), head,
                      float(pooling))


@dataclass
class Analysis:
    shape_confusion: np.ndarray = field(default_factory=lambda: np.zeros((N_SHAPES, N_SHAPES), int))
    placement_confusion: np.ndarray = field(default_factory=lambda: np.zeros((N_PLACEMENTS, N_PLACEMENTS), int))
    head_shares: list = field(default_factory=list)
    phasing: dict = field(default_factory=dict)          # kind -> articulator -> event -> [measured - acoustic]
    given: dict = field(default_factory=dict)            # the same for the times the cuer was given
    shape_dikeys: np.ndarray = field(default_factory=lambda: np.zeros((N_SHAPES, N_SHAPES), int))
    placement_dikeys: np.ndarray = field(default_factory=lambda: np.zeros((N_PLACEMENTS, N_PLACEMENTS), int))
    tips: list = field(default_factory=list)             # (placement, tip in head frame) at targets
    example: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)         # the instrument: covariance pooling, competition


def _extension(prob, cls, i0, lo, hi, prev=None, nxt=None):
    """[start, end) of the run around frame i0 where class `cls` dominates, within [lo, hi):
    dominates every other class, or (prev, nxt given) the previous key's class before i0
    and the next key's class after it."""
    if prev is None or nxt is None:
        dom_b = dom_a = prob.argmax(1) == cls
    else:
        dom_b, dom_a = prob[:, cls] > prob[:, prev], prob[:, cls] > prob[:, nxt]
    dom = dom_b & dom_a
    if not dom[i0]:
        # the target frame itself may miss: take the nearest dominant frame within 60 ms
        w = [j for j in range(max(lo, i0 - 7), min(hi, i0 + 8)) if dom[j]]
        if not w:
            return None
        i0 = min(w, key=lambda j: abs(j - i0))
    a = i0
    while a > lo and dom_b[a - 1]:
        a -= 1
    b = i0 + 1
    while b < hi and dom_a[b]:
        b += 1
    return a, b


def analyze(recognizer: Recognizer, recordings, analysis: Analysis | None = None, keep_example: bool = True,
            models=None, stride: int = 2, progress=None, competition: str = COMPETITION,
            regularized: dict | None = None) -> Analysis:
    """The paper's analysis of labelled recordings (accumulated into `analysis` if given).

    competition: "neighbours" or "all" (see the module's docstring); regularized: a dict
    the caller keeps to reuse the hand-model regularization of a recording (by name)
    across several analyses of it."""
    if competition not in COMPETITIONS:
        raise ValueError(f"competition must be one of {COMPETITIONS}, not {competition!r}")
    an = analysis or Analysis()
    an.settings = {"pooling": float(getattr(recognizer, "pooling", POOLING)), "competition": competition,
                   "stride": int(stride)}
    for kind in ("CV", "C", "V"):
        for a in ("shape", "position"):
            an.phasing.setdefault(kind, {}).setdefault(a, {"onset": [], "offset": [], "target": []})
            an.given.setdefault(kind, {}).setdefault(a, {"onset": [], "offset": [], "target": []})
    for r in recordings:
        if progress:
            progress(1)
        m = fill_gaps(r.markers)
        reg = None
        if regularized is not None:
            if r.name not in regularized:
                regularized[r.name] = regularize(r.markers, models, stride_frames(len(r.markers), stride))
            reg = regularized[r.name]
        ps, pp, tips, feats = recognizer.probabilities(r.markers, models, stride, features=True, regularized=reg)
        rate = r.rate_hz
        tg = target_frames(r)
        # Table I at the targets (each articulator at its own target)
        for (i, s, p, _k), (i_s, _, _, _) in zip(tg, target_frames(r, "shape")):
            an.shape_confusion[int(ps[i_s].argmax()), s] += 1
            an.placement_confusion[int(pp[i].argmax()), p] += 1
            an.tips.append((p, tips[i, 0 if s in (1, 6) else 1]))
        # Table III: successions of targets
        for (_, s0, p0, _), (_, s1, p1, _) in zip(tg, tg[1:]):
            an.shape_dikeys[s0, s1] += 1
            an.placement_dikeys[p0, p1] += 1
        # Fig. 6: share of the hand-face approach covered by the head
        _, (rh, th) = recognizer.head.to_head(m, m[:, :1])
        for (i0, _s0, p0, _), (i1, s1, p1, _) in zip(tg, tg[1:]):
            if p1 == 0 or p0 == p1 or i1 - i0 < 3:
                continue
            mu = recognizer.placement.means[p1]
            tip = m[i0:i1 + 1, _H["index_tip"] if s1 in (1, 6) else _H["middle_tip"]]
            place = np.einsum("tij,j->ti", rh[i0:i1 + 1], mu) + th[i0:i1 + 1]
            dist = np.linalg.norm(tip - place, axis=-1)
            j = int(dist.argmax())
            u = (tip[j] - place[j]) / max(dist[j], 1e-9)
            head_prog = float((place[-1] - place[j]) @ u)
            hand_prog = float((tip[j] - tip[-1]) @ u)
            if head_prog + hand_prog > 20:
                an.head_shares.append(head_prog / (head_prog + hand_prog))
        # Table II / Fig. 9: phasing of the gestures whose key differs from its neighbours
        starts = [ph.start_ms for ph in r.phonemes]
        for j, (i, s, p, k) in enumerate(tg):
            if k.kind not in ("CV", "C", "V") or k.first_phoneme < 0 or j == 0 or j + 1 >= len(tg):
                continue
            a1 = starts[k.first_phoneme]
            prev_t, next_t = tg[j - 1][0], tg[j + 1][0]
            for art, cls, prob, nb in (("shape", s, ps, (tg[j - 1][1], tg[j + 1][1])),
                                       ("position", p, pp, (tg[j - 1][2], tg[j + 1][2]))):
                if cls in nb:
                    continue
                ext = (_extension(prob, cls, i, prev_t, next_t + 1) if competition == "all" else
                       _extension(prob, cls, i, prev_t, next_t + 1, nb[0], nb[1]))      # nb: previous, next
                if ext is None:
                    continue
                on_ms = (ext[0] - 0.5) * 1000 / rate      # dominance starts between two frames
                off_ms = (ext[1] - 0.5) * 1000 / rate
                # target: the stillest frame of the gesture (its features' slowest) inside the extension
                feat = feats[ext[0]:ext[1]] if art == "shape" else tips[ext[0]:ext[1], 0 if s in (1, 6) else 1]
                sp = np.linalg.norm(np.gradient(feat, axis=0), axis=-1) if len(feat) > 2 else np.zeros(len(feat))
                tgt_ms = (ext[0] + int(np.argmin(sp))) * 1000 / rate
                d = an.phasing[k.kind][art]
                d["onset"].append(on_ms - a1), d["offset"].append(off_ms - a1), d["target"].append(tgt_ms - a1)
                g = an.given[k.kind][art]
                name = "shape" if art == "shape" else "placement"
                g["onset"].append(getattr(k, f"{name}_onset_ms") - a1)
                g["offset"].append(getattr(k, f"{name}_offset_ms") - a1)
                g["target"].append(getattr(k, f"{name}_target_ms") - a1)
        if keep_example and not an.example:
            an.example = {"name": r.name, "ps": ps, "pp": pp, "rate": rate, "targets": [(t[0], t[1], t[2]) for t in tg],
                          "phonemes": [(ph.symbol, ph.start_ms, ph.end_ms) for ph in r.phonemes]}
    return an


#: the check of the measuring chain: measured minus given, per Table II cell (issue 5)
PHASING_TOLERANCE_MS = 20


def accuracy(conf) -> float:
    conf = np.asarray(conf)
    return float(np.trace(conf) / max(conf.sum(), 1))


def summary(an: Analysis) -> dict:
    """The JSON of `cuecast analyze --json`."""
    ph = {k: {a: {e: (float(np.mean(v)) if v else None) for e, v in d.items()} for a, d in arts.items()}
          for k, arts in an.phasing.items()}
    gv = {k: {a: {e: (float(np.mean(v)) if v else None) for e, v in d.items()} for a, d in arts.items()}
          for k, arts in an.given.items()}
    dev = {k: {a: {e: (ph[k][a][e] - gv[k][a][e] if ph[k][a][e] is not None else None)
                   for e in ("onset", "offset", "target")} for a in ph[k]} for k in ph}
    cells = [v for arts in dev.values() for d in arts.values() for v in d.values() if v is not None]
    counts = {k: {a: len(d["onset"]) for a, d in arts.items()} for k, arts in an.phasing.items()}
    return {
        "shape_accuracy": accuracy(an.shape_confusion),
        "placement_accuracy": accuracy(an.placement_confusion),
        "shape_confusion": an.shape_confusion.tolist(),
        "placement_confusion": an.placement_confusion.tolist(),
        "n_targets": int(an.shape_confusion.sum()),
        "head_share_mean": float(np.mean(an.head_shares)) if an.head_shares else None,
        "phasing_ms": ph,
        "phasing_given_ms": gv,
        "phasing_deviation_ms": dev,
        "phasing_max_deviation_ms": float(max(map(abs, cells))) if cells else None,
        "phasing_cells_within_20ms": sum(abs(v) <= PHASING_TOLERANCE_MS for v in cells),
        "phasing_cells": len(cells),
        "settings": dict(an.settings),
        "phasing_counts": counts,
        "dikey_counts": {"shape": an.shape_dikeys.tolist(), "placement": an.placement_dikeys.tolist()},
    }


def run_reference(models, key, train_idx, test_idx, stride: int = 2, progress=None, pooling: float = POOLING,
                  competition: str = COMPETITION):
    """Train the recognizers on the training sentences of corpus 3 and analyse the test ones."""
    rec = train(corpus.corpus3(train_idx, key), models, pooling)
    an = analyze(rec, corpus.corpus3(test_idx, key), models=models, stride=stride, progress=progress,
                 competition=competition)
    return rec, an


def train_reference(models, key: bytes | None = None, n_train: int = 68, progress=None) -> Recognizer:
    """The recognizer of the reference cuer: trained on the first ``n_train`` sentences of corpus 3
    (the models' own training sentences; the analysis measures on the others)."""

    def recs():
        for r in corpus.corpus3(range(n_train), key or crng.DEFAULT_KEY):
            if progress:
                progress(1)
            yield r
    return train(recs(), models)
