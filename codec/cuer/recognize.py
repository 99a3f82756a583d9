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

from dataclasses import dataclass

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
