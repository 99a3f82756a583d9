"""Training the paper's statistical hand model from markers alone (§III B); the model itself (its
generative direction and its fit to visible markers) is ``codec.cuer.handmodel``.

input: hand markers (T, 50, 3) mm with NaN, named as ``handskel.MARKERS`` (only the names are
used: which marker is on which phalanx, as one knows when gluing them);
output: a ``codec.cuer.handmodel.HandModel``.

Steps: (1) the 11 back-of-hand markers give a rigid motion per frame
(Kabsch to their Procrustes mean), PCA of its 6 values (rotation vector
scaled by ``ROT_SCALE`` mm/rad, translation mm) to nmH = 5; (2) on frames
where all 50 markers are seen, 23 angles are *measured from the markers*
(between each finger segment and the back of the hand, and between
successive phalanges: they are not the generator's joint angles, which the
model never sees); (3) PCA of the angles to naH = 12; (4) linear regression
from [1, cos, sin] of the PCA-*predicted* angles and of the cumulative
segment angles they imply (each phalanx against the back of the hand) to
the 150 coordinates in the hand frame. Training frames are pruned by vector
quantization (2 mm RMS between kept frames), and frames that the first
model explains badly (mislabelled markers) are dropped before the final fit.
"""

from __future__ import annotations

import numpy as np

from codec.cuer import handskel
from codec.cuer.geometry import frame_from_axes, kabsch, matrix_to_rotvec, mean_rotation, procrustes_mean
from codec.cuer.handmodel import (ANGLE_MARKERS, FINGERS, N_MOTION, N_SHAPE, ROT_SCALE, HandModel, _design,
                                  extension_matrix, measure_angles)
from codec.errors import ModelError


def hand_frame(ref_back):
    """Anatomical hand frame from the back-of-hand mean shape (marker names only)."""
    B = {n: ref_back[i] for i, n in enumerate(handskel.MARKERS[:11])}
    carpal = (B["boh_radial"] + B["boh_center"] + B["boh_ulnar"]) / 3
    heads = np.mean([B[f"{f}_mc_head"] for f in FINGERS], 0)
    r, o = frame_from_axes(carpal, heads - carpal, B["index_mc_head"] - B["little_mc_head"])
    return r, o


MIN_FRAMES_PER_MARKER = 30


def _regress(P, Y, reg):
    """Least squares P @ X ~ Y, one marker at a time on the frames where it is seen."""
    X = np.zeros((P.shape[1], Y.shape[1]))
    seen = np.isfinite(Y)
    for j in range(0, Y.shape[1], 3):
        rows = seen[:, j]
        if rows.sum() < MIN_FRAMES_PER_MARKER:
            raise ModelError(f"hand marker {handskel.MARKERS[j // 3]} is seen in only {int(rows.sum())} usable "
                             f"training frames; record more (at least {MIN_FRAMES_PER_MARKER}) with it visible")
        Pj = P[rows]
        X[:, j:j + 3] = np.linalg.solve(Pj.T @ Pj + reg * len(Pj), Pj.T @ Y[rows, j:j + 3])
    return X


def _prune(local, min_mm: float = 2.0, chunk: int = 2000):
    """Vector quantization: keep frames at least min_mm RMS apart (leader algorithm)."""
    x = local.reshape(len(local), -1)
    n_m = local.shape[1]
    thr = (min_mm ** 2) * n_m
    kept = []
    kx = np.zeros((0, x.shape[1]))
    for s in range(0, len(x), chunk):
        c = x[s:s + chunk]
        if len(kx):
            d = (c * c).sum(1)[:, None] + (kx * kx).sum(1)[None] - 2 * c @ kx.T
            far = d.min(1) > thr
        else:
            far = np.ones(len(c), bool)
        new = []
        for i in np.nonzero(far)[0]:
            if all(np.sum((c[i] - c[j]) ** 2) > thr for j in new):
                new.append(i)
        kept += [s + i for i in new]
        kx = np.concatenate([kx, c[new]])
    return np.array(kept, int)


def train(train_markers, motion_markers=None, n_motion: int = N_MOTION, n_shape: int = N_SHAPE,
          prune_mm: float = 2.0, ridge: float = 1e-3, refine: int = 1, log=None) -> HandModel:
    """Train from hand markers (T, 50, 3) (corpus 1 and the training sentences of corpus 3).

    motion_markers: frames whose back-of-hand motion feeds the motion PCA
    (the paper: corpus 3); default the same frames.
    """
    m = np.asarray(train_markers, float)
    back_ok = np.isfinite(m[:, list(handskel.BACK)]).all((-1, -2))
    ref0 = procrustes_mean(m[back_ok][:: max(1, back_ok.sum() // 3000)][:, list(handskel.BACK)])
    rh, oh = hand_frame(ref0)
    ref_back = (ref0 - oh) @ rh
    # (1) rigid motion of the back of the hand
    mm = m if motion_markers is None else np.asarray(motion_markers, float)
    mb_ok = np.isfinite(mm[:, list(handskel.BACK)]).all((-1, -2))
    r, t = kabsch(ref_back, mm[mb_ok][:, list(handskel.BACK)])
    r_mean = mean_rotation(r)
    rv = matrix_to_rotvec(np.einsum("ji,njk->nik", r_mean, r)) * ROT_SCALE
    mvt = np.concatenate([rv, t], -1)
    mean_mH = mvt.mean(0)
    _, s_m, vt_m = np.linalg.svd(mvt - mean_mH, full_matrices=False)
    eigv_mH = vt_m[:n_motion]
    sd_mH = s_m[:n_motion] / np.sqrt(len(mvt))
    # (2) angles from markers: frames where the back and every marker the angles use are seen
    need = list(handskel.BACK) + [i for i, n in enumerate(handskel.MARKERS) if n in ANGLE_MARKERS]
    usable = np.isfinite(m[:, need]).all((-1, -2))
    mc = m[usable]
    r, t = kabsch(ref_back, mc[:, list(handskel.BACK)])
    local = np.einsum("nji,nkj->nki", r, mc - t[:, None, :])
    if len(local) < 50:
        raise ModelError(f"only {len(local)} training frames show every marker the hand angles need; "
                         "record more hand data (corpus 1: every shape transition, cameras all around)")
    with np.errstate(all="ignore"):
        fill = np.nan_to_num(np.nanmean(local, 0))
    filled = np.where(np.isfinite(local), local, fill)
    keep = _prune(filled, prune_mm)
    local = local[keep]
    ang = measure_angles(local)
    E = extension_matrix()

    def _fit_shape(local, ang):
        mean_A = ang.mean(0)
        _, s_a, vt_a = np.linalg.svd(ang - mean_A, full_matrices=False)
        eigv_A = vt_a[:n_shape]
        pa = (ang - mean_A) @ eigv_A.T
        pred = mean_A + pa @ eigv_A
        P = _design(pred @ E)
        Y = local.reshape(len(local), -1)
        reg = ridge * np.diag(np.r_[0.0, np.ones(P.shape[1] - 1)])
        Xang = np.zeros((P.shape[1], Y.shape[1]))
        Xang = _regress(P, Y, reg)
        return mean_A, eigv_A, s_a, Xang, P, Y

    mean_A, eigv_A, s_a, Xang, P, Y = _fit_shape(local, ang)
    err = np.linalg.norm((P @ Xang - Y).reshape(len(Y), 50, 3), axis=-1)
    emax = np.nanmax(err, 1)
    good = emax < max(6.0, 4 * np.median(emax))   # mislabelled frames out
    mean_A, eigv_A, s_a, Xang, P, Y = _fit_shape(local[good], ang[good])
    sd_A = s_a[:n_shape] / np.sqrt(len(P))
    arrays = dict(ref_back=ref_back, R_mean=r_mean, mean_mH=mean_mH, eigv_mH=eigv_mH, sd_mH=sd_mH,
                  mean_A=mean_A, eigv_A=eigv_A, sd_A=sd_A, E=E, Xang=Xang)
    # joint estimation: fit shape parameters to the training frames with the model, regress again
    ang_good = ang[good]
    local_good = local[good]
    for _ in range(refine):
        hm = HandModel(dict(arrays, var_explained=np.zeros(1)))
        pa = hm.fit_local(local_good, iters=8)
        pred = mean_A + pa @ eigv_A
        P = _design(pred @ E)
        Y = local_good.reshape(len(local_good), -1)
        reg = ridge * np.diag(np.r_[0.0, np.ones(P.shape[1] - 1)])
        Xang = _regress(P, Y, reg)
        ang_good = pred
        arrays["Xang"] = Xang
    # variance of the hand-frame markers explained with the first k shape components
    yc = Y - np.nanmean(Y, 0)
    tot = np.nansum(yc ** 2)
    ve = []
    a_c = ang_good - mean_A
    for k in range(1, n_shape + 1):
        pred = mean_A + (a_c @ eigv_A[:k].T) @ eigv_A[:k]
        res = _design(pred @ E) @ Xang - Y
        ve.append(1 - np.nansum(res ** 2) / tot)
    if log:
        log(f"hand: {len(m)} frames, {usable.sum()} with the angle markers seen, {len(keep)} after 2 mm pruning, "
            f"{int(good.sum())} after dropping mislabelled frames")
    return HandModel(dict(arrays, var_explained=np.array(ve), n_train=np.array(int(good.sum()))))
