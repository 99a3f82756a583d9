"""Recognition of hand shapes and placements, and the analysis of cueing (paper §IV).

input:  recordings (markers at 120 Hz with NaN, the 113 labels) and, for
        training and for scoring, the labelled targets (the keys given to the
        cuer, with their target times);
output: per frame the a posteriori probability of every shape (0-8) and
        placement (0-5), the decoded gestures (onset, target, offset of
        each key's shape and placement: where its key dominates the others),
        and the paper's analysis: confusion matrices at the targets (Table I),
        the head's share of each hand-face approach (Fig. 6), the phasing of
        gestures against the acoustic onsets (Table II, Fig. 9), dikey counts
        (Table III).

Features come from the markers only, regularised and reconstructed by the
hand model as in the paper (§IV: "movements and articulations of hand and
face were regularized and reconstructed using the hand and face models"):
the model is fitted to the visible markers of every `stride`-th frame and
the probabilities are interpolated in between; the head frame comes from
the rigid face markers, gaps filled by interpolation along their
trajectories. Shape: the seven distances of §IV B: for each digit
the distance between its marker nearest the palm and its tip marker, the
index-middle tip distance, and the thumb tip-palm distance. Placement: the
reference finger tip (index for shapes 1 and 6, middle finger otherwise) in
a head frame given by the rigid forehead and nose markers. One Gaussian per
class, equal priors; the classes share one covariance, pooled over them
(POOLING = 1: linear discriminants) -- see below.

The extension of a gesture (paper §IV D: "the time interval where the
probability of the appropriate key dominates the other competing keys") is
measured against the keys that compete for that stretch of time: from the
previous key's target to the next key's, the run around the gesture's target
where its key's probability exceeds the previous key's (before the target)
and the next key's (after it). Its onset is where the new key overtakes the
old one. Classes that a move passes near (the chin between mouth and throat,
the paper's Fig. 8 zone 3) are not competing keys and do not cut the
extension (COMPETITION = "neighbours"; "all" takes the argmax over every
class instead). The target is the gesture's stillest frame inside its
extension.

Why pooled covariances: the onset of a gesture is where its key starts to
dominate the previous one, i.e. where the hand crosses the boundary between
the two classes. With one covariance per class that boundary is a quadric
that hugs the narrower class: a move from the broad rest or side classes to a
face placement (4-9 mm spread) is counted as the old key until it is nearly
there, and the onset comes out late (about 30 ms for CV and V placements).
With a covariance pooled over the classes the boundary between two keys is
the hyperplane half-way between their means in that metric, and a move from
one target to the other crosses it half-way -- the instant the gesture
starts to dominate. Recognition at the targets is unchanged (the classes are
tens of mm apart).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import faceskel, handskel
from .geometry import kabsch, procrustes_mean

N_SHAPES = 9
N_PLACEMENTS = 6
#: covariance of the class Gaussians: 0 = one per class, 1 = pooled over the classes (tied)
POOLING = 1.0
#: what a gesture's key must dominate to extend: "neighbours" (the previous and next keys) or "all" classes
COMPETITION = "neighbours"
COMPETITIONS = ("neighbours", "all")
_H = {n: i for i, n in enumerate(handskel.MARKERS)}
_F = {n: 50 + i for i, n in enumerate(faceskel.MARKERS)}
RIGID = [50 + i for i in faceskel.RIGID]
_DIGIT_BASE = {"thumb": "thumb_pp_prox", "index": "index_pp_prox", "middle": "middle_pp_prox",
               "ring": "ring_pp_prox", "little": "little_pp_prox"}
FEATURE_NAMES = ("thumb extension", "index extension", "middle extension", "ring extension", "little extension",
                 "index-middle tips", "thumb tip-palm")


def fill_gaps(markers, max_gap: int = 120) -> np.ndarray:
    """Linear interpolation over each marker's gaps (up to max_gap frames); ends held."""
    m = np.array(markers, float)
    t = np.arange(len(m))
    for j in range(m.shape[1]):
        ok = np.isfinite(m[:, j]).all(-1)
        if ok.all() or not ok.any():
            continue
        for c in range(3):
            m[~ok, j, c] = np.interp(t[~ok], t[ok], m[ok, j, c])
    return m


def shape_features(markers) -> np.ndarray:
    """(T, 113 or 50, 3) -> (T, 7) distances in mm."""
    h = markers[:, :50]
    d = lambda a, b: np.linalg.norm(h[:, _H[a]] - h[:, _H[b]], axis=-1)
    palm = h[:, list(handskel.BACK)].mean(1)
    out = [d(_DIGIT_BASE[f], f"{f}_tip") for f in ("thumb", "index", "middle", "ring", "little")]
    out += [d("index_tip", "middle_tip"), np.linalg.norm(h[:, _H["thumb_tip"]] - palm, axis=-1)]
    return np.stack(out, -1)


class HeadFrame:
    """Head pose from the rigid face markers: world -> head-frame coordinates."""

    def __init__(self, ref):
        self.ref = np.asarray(ref, float)

    @classmethod
    def from_markers(cls, markers):
        m = markers[:, RIGID]
        ok = np.isfinite(m).all((-1, -2))
        return cls(procrustes_mean(m[ok][:: max(1, ok.sum() // 2000)]))

    def to_head(self, markers, points):
        """points (T, k, 3) world -> head frame, with the head pose of each frame of markers."""
        r, t = kabsch(self.ref, markers[:, RIGID])
        return np.einsum("tji,tkj->tki", r, points - t[:, None, :]), (r, t)


def tips_in_head(markers, head: HeadFrame):
    """(T, 2, 3): index and middle finger tips in the head frame."""
    pts = markers[:, [_H["index_tip"], _H["middle_tip"]]]
    loc, _ = head.to_head(markers, pts)
    return loc


class Gaussians:
    """One full-covariance Gaussian per class; a posteriori probabilities with equal priors."""

    def __init__(self, means, covs, classes):
        self.means, self.covs, self.classes = np.asarray(means), np.asarray(covs), list(classes)
        self._inv = np.linalg.inv(self.covs)
        self._logdet = np.linalg.slogdet(self.covs)[1]

    @classmethod
    def train(cls, x, y, classes, reg: float = 1e-3, pooling: float = 0.0):
        """Means and covariances of the labelled vectors x (n, d) with labels y.

        pooling: 0 gives each class its own covariance; 1 one covariance pooled over
        the classes (tied: the boundary between two classes is then the hyperplane
        half-way between their means in that metric); in between, each class's
        covariance shrunk toward the pooled one."""
        means, covs = [], []
        d = x.shape[1]
        scale = np.var(x, 0).mean()
        for c in classes:
            xc = x[y == c]
            if len(xc) < d + 2:
                xc = np.concatenate([xc, x]) if len(xc) == 0 else xc
            mu = xc.mean(0)
            cov = np.cov(xc.T) if len(xc) > 1 else np.eye(d) * scale
            covs.append(cov)
            means.append(mu)
        if pooling:
            w = np.array([max(int(np.sum(y == c)) - 1, 0) for c in classes], float)
            pooled = np.tensordot(w / max(w.sum(), 1.0), np.array(covs), 1)
            covs = [(1 - pooling) * c + pooling * pooled for c in covs]
        covs = [c + reg * scale * np.eye(d) for c in covs]
        return cls(means, covs, classes)

    def loglik(self, x):
        diff = x[:, None, :] - self.means[None]
        maha = np.einsum("nci,cij,ncj->nc", diff, self._inv, diff)
        return -0.5 * (maha + self._logdet[None])

    def posterior(self, x):
        ll = self.loglik(x)
        ll -= ll.max(1, keepdims=True)
        p = np.exp(ll)
        return p / p.sum(1, keepdims=True)


def regularize(markers, models=None, frames=None) -> np.ndarray:
    """Markers with the hand reconstructed by the hand model (at `frames`, default all) and the
    face gap-filled: (T, 113, 3) -> (len(frames), 113, 3)."""
    m = np.asarray(markers, float)
    idx = np.arange(len(m)) if frames is None else np.asarray(frames)
    out = fill_gaps(m)[idx]
    if models is not None:
        out[:, :50] = models.hand.reconstruct(m[idx, :50])
    return out


@dataclass
class Recognizer:
    shape: Gaussians
    placement: Gaussians
    head: HeadFrame
    pooling: float = POOLING

    def frame_probabilities(self, markers):
        """P(shape) (n, 9), P(placement) (n, 6), tips (n, 2, 3), and the log-likelihoods, of regularised frames."""
        f = shape_features(markers)
        ps = self.shape.posterior(f)
        tips = tips_in_head(markers, self.head)
        p_index = ps[:, [1, 6]].sum(1, keepdims=True)
        pp = p_index * self.placement.posterior(tips[:, 0]) + (1 - p_index) * self.placement.posterior(tips[:, 1])
        ll_p = p_index * self.placement.loglik(tips[:, 0]) + (1 - p_index) * self.placement.loglik(tips[:, 1])
        return ps, pp, tips, self.shape.loglik(f), ll_p

    def probabilities(self, markers, models=None, stride: int = 2, features: bool = False, regularized=None):
        """Per frame of a recording (T frames): P(shape) (T, 9), P(placement) (T, 6), tips (T, 2, 3)
        (and the shape features (T, 7) with `features`). `regularized`: the output of
        `regularize(markers, models, frames)` for this stride's frames, if already computed."""
        n = len(markers)
        idx = stride_frames(n, stride)
        reg = regularize(markers, models, idx) if regularized is None else regularized
        ps, pp, tips, _, _ = self.frame_probabilities(reg)
        t = np.arange(n)
        lerp = lambda a: np.stack([np.interp(t, idx, a[:, j]) for j in range(a.shape[1])], 1)
        tip_all = np.stack([lerp(tips[:, 0]), lerp(tips[:, 1])], 1)
        out = (lerp(ps), lerp(pp), tip_all)
        return out + (lerp(shape_features(reg)),) if features else out


def stride_frames(n: int, stride: int) -> np.ndarray:
    """The frames at which `Recognizer.probabilities` regularizes a recording of n frames."""
    return np.unique(np.r_[np.arange(0, n, stride), n - 1])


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
    from ..errors import ModelError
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
    from . import corpus
    rec = train(corpus.corpus3(train_idx, key), models, pooling)
    an = analyze(rec, corpus.corpus3(test_idx, key), models=models, stride=stride, progress=progress,
                 competition=competition)
    return rec, an


#: the recognizer trained on the reference cuer, shipped beside the models (``cuecast models train``)
RECOGNIZER_NAME = "recognizer.npz"


def save(rec: Recognizer, path) -> None:
    """The recognizer's Gaussians and head reference as an .npz (a few kB)."""
    np.savez_compressed(path, shape_means=rec.shape.means, shape_covs=rec.shape.covs,
                        placement_means=rec.placement.means, placement_covs=rec.placement.covs,
                        head_ref=rec.head.ref, pooling=np.array(rec.pooling))


def load(path=None) -> Recognizer:
    """The shipped recognizer (or the one at ``path``)."""
    import pathlib
    from ..errors import ModelError
    from .models import default_dir
    p = pathlib.Path(path) if path is not None else default_dir() / RECOGNIZER_NAME
    if not p.is_file():
        raise ModelError(f"{p}: no trained recognizer; run `make models` (or `cuecast models train`)")
    try:
        z = np.load(p, allow_pickle=False)
        return Recognizer(Gaussians(z["shape_means"], z["shape_covs"], range(N_SHAPES)),
                          Gaussians(z["placement_means"], z["placement_covs"], range(N_PLACEMENTS)),
                          HeadFrame(z["head_ref"]), float(z["pooling"]))
    except (OSError, KeyError, ValueError) as e:
        raise ModelError(f"{p}: unreadable recognizer ({e}); run `make models` again") from None


def train_reference(models, key: bytes | None = None, n_train: int = 68, progress=None) -> Recognizer:
    """The recognizer of the reference cuer: trained on the first ``n_train`` sentences of corpus 3
    (the models' own training sentences; the analysis measures on the others)."""
    from .. import rng as crng
    from . import corpus

    def recs():
        for r in corpus.corpus3(range(n_train), key or crng.DEFAULT_KEY):
            if progress:
                progress(1)
            yield r
    return train(recs(), models)
