"""The paper's statistical face model (§III A): its generative direction and its fit to visible
markers. Its training from markers alone is ``lab.cuer.facemodel``.

The generative direction is the paper's

    mvt = mean_mF + pmF * eigv_mF;                 (head motion, nmF = 5)
    P3D = reshape(mean_F + paF * eigv_F, 3, 63);   (articulation, naF = 7)
    for i: P3DF(:, i) = Rigid_Motion(P3D(:, i), mvt .* wmF(:, i))
"""

from __future__ import annotations

import numpy as np

from . import faceskel
from .fitting import fit as lm_fit
from .geometry import kabsch, matrix_to_rotvec, rotvec_to_matrix

ROT_SCALE = 100.0
N_MOTION = 5
N_ART = 7
_I = {n: i for i, n in enumerate(faceskel.MARKERS)}
RIGID = [i for i, n in enumerate(faceskel.MARKERS) if n.startswith(("forehead", "nose_bridge", "nose_tip"))]
THROAT = [i for i, n in enumerate(faceskel.MARKERS) if n.startswith(("throat", "larynx", "sternal"))]


def _motion_apply(mvt, pts, w=None):
    """Rigid_Motion(pts, mvt .* w): (..., 6) motion, (..., n, 3) points, (n,) weights."""
    if w is None:
        r = rotvec_to_matrix(mvt[..., :3] / ROT_SCALE)
        return pts @ np.swapaxes(r, -1, -2) + mvt[..., None, 3:]
    out = np.empty(np.broadcast_shapes(mvt.shape[:-1] + (1, 1), pts.shape))
    for wv in np.unique(w):                                  # one rotation per distinct weight
        sel = w == wv
        m = mvt * wv
        r = rotvec_to_matrix(m[..., :3] / ROT_SCALE)
        out[..., sel, :] = pts[..., sel, :] @ np.swapaxes(r, -1, -2) + m[..., None, 3:]
    return out


class FaceModel:
    """Generative face model: (pmF (..., 5), paF (..., 7)) -> markers (..., 63, 3)."""

    def __init__(self, arrays: dict):
        self.a = {k: np.asarray(v, float) for k, v in arrays.items()}

    def shape(self, paF):
        x = self.a["mean_F"] + np.asarray(paF, float) @ self.a["eigv_F"]
        return x.reshape(x.shape[:-1] + (63, 3))

    def generate(self, pmF, paF):
        mvt = self.a["mean_mF"] + np.asarray(pmF, float) @ self.a["eigv_mF"]
        p = _motion_apply(mvt, self.shape(paF), self.a["wmF"])
        return p @ self.a["R_ref"].T + self.a["t_ref"]

    def _gen_flat(self, x):
        return self.generate(x[:, :N_MOTION], x[:, N_MOTION:])

    def _gen_and_jac(self, x, eps: float = 1e-4):
        pm = x[:, :N_MOTION]
        pred = self._gen_flat(x)
        J = []
        for k in range(N_MOTION):
            d = np.zeros_like(x)
            d[:, k] = eps
            J.append((self._gen_flat(x + d) - pred) / eps)
        # articulation enters linearly before the (per-marker) rigid motion: rotate the basis
        mvt = self.a["mean_mF"] + pm @ self.a["eigv_mF"]
        basis = self.a["eigv_F"].reshape(N_ART, 63, 3)
        # the motion without its translation, applied to each basis direction
        jb = _motion_apply(np.concatenate([mvt[:, :3], np.zeros_like(mvt[:, 3:])], -1)[:, None, :],
                           np.broadcast_to(basis, (len(x), N_ART, 63, 3)), self.a["wmF"]) @ self.a["R_ref"].T
        return pred, np.concatenate([np.stack(J, 1), jb], 1)

    def initial(self, markers):
        m = np.asarray(markers, float)
        loc_w = (m - self.a["t_ref"]) @ self.a["R_ref"]
        r, t = kabsch(self.a["ref_rigid"], loc_w[:, RIGID])
        bad = ~np.isfinite(r).all((-1, -2))
        r[bad], t[bad] = np.eye(3), 0.0
        mvt = np.concatenate([matrix_to_rotvec(r) * ROT_SCALE, t], -1)
        pm = (mvt - self.a["mean_mF"]) @ self.a["eigv_mF"].T
        return np.concatenate([pm, np.zeros((len(m), N_ART))], -1)

    def fit(self, markers, iters: int = 10):
        """Parameters (n, 12) = [pmF | paF] of each frame, from markers (n, 63, 3) with NaN."""
        m = np.asarray(markers, float)
        x0 = self.initial(m)
        sig = np.concatenate([self.a["sd_mF"], self.a["sd_F"]])
        x, _ = lm_fit(self._gen_flat, m, x0, sig, iters=iters, jac=self._gen_and_jac)
        return x

    def reconstruct(self, markers):
        return self._gen_flat(self.fit(markers))

    @property
    def variance_explained(self) -> list[float]:
        return [float(v) for v in self.a["var_explained"]]
