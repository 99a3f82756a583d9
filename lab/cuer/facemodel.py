"""Training the paper's statistical face model from markers alone (§III A); the model itself is
``codec.cuer.facemodel``.

input: face markers (T, 63, 3) mm with NaN, named as ``faceskel.MARKERS`` (names only: which
marker is on the forehead, the lips, the throat...);
output: a ``codec.cuer.facemodel.FaceModel``.

Steps: (1) rigid motion of the forehead and nose markers (Kabsch to their
Procrustes mean) and PCA of its 6 values (rotation vector scaled by
``ROT_SCALE`` mm/rad, translation) to nmF = 5; the motion is relative to the
mean head pose, so that a weight scales a deviation from it; (2) the inverse
motion is taken out of every marker (the throat's only in part, by its
weight) and the articulation is found by *guided* iterative PCA: for each
articulator in turn, the first principal component of a subset of markers
(jaw line and chin for the jaw, lips for rounding, upper/lower lips, inner
lips, throat for the larynx) is taken, every marker regressed on it and
the prediction subtracted; (3) the throat weights wmF are fitted jointly
with the articulation (grid search per throat marker, alternated with (2)).
Training uses frames with every face marker seen, pruned by 2 mm vector
quantization.
"""

from __future__ import annotations

import numpy as np

from codec.cuer import faceskel
from codec.cuer.facemodel import N_ART, N_MOTION, RIGID, ROT_SCALE, THROAT, FaceModel
from codec.cuer.geometry import frame_from_axes, kabsch, matrix_to_rotvec, mean_rotation, procrustes_mean, rotvec_to_matrix

from .handmodel import _prune


def _g(*prefixes):
    return [i for i, n in enumerate(faceskel.MARKERS) if n.startswith(prefixes)]


#: the guided PCA: (articulator, markers whose first component drives it)
GUIDES = (
    ("jaw", _g("jaw_", "chin")),
    ("jaw protrusion", _g("jaw_", "chin")),
    ("lip rounding", _g("lip_", "inner_")),
    ("upper lip", _g("lip_up", "inner_up")),
    ("lower lip", _g("lip_lo", "inner_lo")),
    ("lip closure", _g("inner_")),
    ("larynx", THROAT),
)


def _guided_pca(Y, guides, n):
    """Iterative guided PCA: (N, 189) centred data -> scores (N, n), basis (n, 189)."""
    R = Y.copy()
    scores = []
    for _, idx in guides[:n]:
        cols = np.ravel([[3 * i, 3 * i + 1, 3 * i + 2] for i in idx])
        sub = R[:, cols]
        _, _, vt = np.linalg.svd(sub - sub.mean(0), full_matrices=False)
        s = sub @ vt[0]
        s = (s - s.mean()) / (s.std() + 1e-12)
        c = (s @ R) / (s @ s)
        R = R - s[:, None] * c[None]
        scores.append(s)
    S = np.stack(scores, 1)
    basis = np.linalg.lstsq(S, Y, rcond=None)[0]            # joint refit of all directions
    return S, basis


def train(train_markers, motion_markers=None, n_motion: int = N_MOTION, n_art: int = N_ART,
          prune_mm: float = 2.0, log=None) -> FaceModel:
    """Train from face markers (T, 63, 3) (corpus 2 and the training sentences of corpus 3)."""
    m = np.asarray(train_markers, float)
    rig_ok = np.isfinite(m[:, RIGID]).all((-1, -2))
    ref0 = procrustes_mean(m[rig_ok][:: max(1, rig_ok.sum() // 3000)][:, RIGID])
    # a head frame from the rigid markers: y from right to left forehead, z up from the nose tip
    F = {faceskel.MARKERS[i]: ref0[k] for k, i in enumerate(RIGID)}
    ry_ = F["forehead_l2"] - F["forehead_r2"]
    up = F["forehead_c"] - F["nose_tip"]
    rz_, o = frame_from_axes(ref0.mean(0), up, ry_)
    rframe = np.stack([np.cross(rz_[:, 1], rz_[:, 0]), rz_[:, 1], rz_[:, 0]], -1)   # x fwd, y left, z up
    ref_rigid = (ref0 - o) @ rframe
    # (1) head motion; the reference pose is the mean head pose
    mm = m if motion_markers is None else np.asarray(motion_markers, float)
    ok = np.isfinite(mm[:, RIGID]).all((-1, -2))
    r, t = kabsch(ref_rigid, mm[ok][:, RIGID])
    R_ref = mean_rotation(r)
    t_ref = t.mean(0)
    # motion relative to the mean pose, in the head's own frame
    rel_r = np.einsum("ji,njk->nik", R_ref, r)
    rel_t = (t - t_ref) @ R_ref
    mvt = np.concatenate([matrix_to_rotvec(rel_r) * ROT_SCALE, rel_t], -1)
    mean_mF = mvt.mean(0)
    _, s_m, vt_m = np.linalg.svd(mvt - mean_mF, full_matrices=False)
    eigv_mF = vt_m[:n_motion]
    sd_mF = s_m[:n_motion] / np.sqrt(len(mvt))
    # (2) complete frames, head motion of each (kept at full 6 dof for the training data)
    comp = np.isfinite(m).all((-1, -2))
    mc = (m[comp] - t_ref) @ R_ref
    r, t = kabsch(ref_rigid, mc[:, RIGID])
    mv = np.concatenate([matrix_to_rotvec(r) * ROT_SCALE, t], -1)
    w = np.ones(63)
    w[THROAT] = 0.5

    def unmove(mv, mc, w):
        mm_ = mv[:, None, :] * w[:, None]
        rr = rotvec_to_matrix(mm_[..., :3] / ROT_SCALE)
        return (np.swapaxes(rr, -1, -2) @ (mc - mm_[..., 3:])[..., None])[..., 0]

    local = unmove(mv, mc, w)
    keep = _prune(local, prune_mm)
    mv, mc = mv[keep], mc[keep]
    grid = np.linspace(0.0, 1.0, 21)
    for it in range(3):
        local = unmove(mv, mc, w)
        Y = local.reshape(len(local), -1)
        mean_F = Y.mean(0)
        S, basis = _guided_pca(Y - mean_F, GUIDES, n_art)
        if it == 2:
            break
        # (3) throat weights: the weight that lets the articulation explain each throat marker best
        for i in THROAT:
            best, bw = np.inf, w[i]
            for g in grid:
                wi = w.copy()
                wi[i] = g
                li = unmove(mv, mc[:, [i]], wi[[i]])[:, 0]
                yi = li.reshape(len(li), 3)
                # refit this marker's mean and directions on the current scores
                A = np.c_[np.ones(len(S)), S]
                coef, *_ = np.linalg.lstsq(A, yi, rcond=None)
                e = np.sum((A @ coef - yi) ** 2)
                if e < best:
                    best, bw = e, g
            w[i] = bw
    sd_F = S.std(0)
    tot = np.sum((Y - mean_F) ** 2)
    ve = []
    for k in range(1, n_art + 1):
        b = np.linalg.lstsq(S[:, :k], Y - mean_F, rcond=None)[0]
        ve.append(1 - np.sum((Y - mean_F - S[:, :k] @ b) ** 2) / tot)
    if log:
        log(f"face: {len(m)} frames, {comp.sum()} complete, {len(keep)} after 2 mm pruning; "
            f"throat weights {np.round(w[THROAT], 2).tolist()}")
    return FaceModel(dict(ref_rigid=ref_rigid, R_ref=R_ref, t_ref=t_ref, mean_mF=mean_mF, eigv_mF=eigv_mF,
                          sd_mF=sd_mF, mean_F=mean_F, eigv_F=basis, sd_F=sd_F, wmF=w, var_explained=np.array(ve),
                          n_train=np.array(len(keep))))
