"""The paper's statistical hand model (§III B): its generative direction and its fit to visible
markers. Its training from markers alone is ``lab.cuer.handmodel``.

The generative direction is the paper's

    mvt = mean_mH + pmH * eigv_mH          (rigid motion of the back of the hand)
    ang = mean_A + paH * eigv_A            (23 angles)
    P   = [1 cos(ang') sin(ang')]          (ang' = ang and the segment-to-back angles)
    P3DH = Rigid_Motion(reshape(P * Xang, 3, 50), mvt)
"""

from __future__ import annotations

import numpy as np

from . import handskel
from .fitting import fit as lm_fit
from .geometry import kabsch, matrix_to_rotvec, rotvec_to_matrix

ROT_SCALE = 100.0          # mm per radian in the motion PCA
N_MOTION = 5
N_SHAPE = 12
N_ANGLES = 23
_I = {n: i for i, n in enumerate(handskel.MARKERS)}
FINGERS = handskel.FINGERS


def _u(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


ANGLE_MARKERS = ("wrist_radial", "wrist_ulnar", "thumb_mc_dist", "thumb_mc_prox", "thumb_pp_dist", "thumb_pp_prox",
                 "thumb_tip", "thumb_dp_nail") + tuple(f"{f}_{p}" for f in FINGERS for p in
                                                       ("pp_dist", "pp_prox", "mp_dist", "mp_prox", "tip", "dp_nail"))


def measure_angles(local):
    """23 angles measured from hand markers in the hand frame (..., 50, 3) -> (..., 23).

    wrist 2 (forearm markers), thumb 5, then per finger: segment elevation and
    spread of the proximal phalanx against the back of the hand, and the
    angles between successive phalanges.
    """
    L = lambda n: local[..., _I[n], :]
    out = []
    wr, wu = L("wrist_radial"), L("wrist_ulnar")
    mid, ax = (wr + wu) / 2, wr - wu
    out += [np.arctan2(mid[..., 2], -mid[..., 0]), np.arctan2(ax[..., 0], ax[..., 1])]
    v1 = L("thumb_mc_dist") - L("thumb_mc_prox")
    v2 = L("thumb_pp_dist") - L("thumb_pp_prox")
    v3 = L("thumb_tip") - L("thumb_dp_nail")
    out += [np.arctan2(v1[..., 1], v1[..., 0]), np.arctan2(-v1[..., 2], np.hypot(v1[..., 0], v1[..., 1]))]
    e1 = _u(v1)
    zh = np.broadcast_to(np.array([0.0, 0.0, 1.0]), e1.shape)
    e2 = _u(zh - np.sum(zh * e1, -1, keepdims=True) * e1)
    e3 = np.cross(e1, e2)
    out += [np.arctan2(-np.sum(v2 * e2, -1), np.sum(v2 * e1, -1)), np.arctan2(np.sum(v2 * e3, -1), np.sum(v2 * e1, -1))]
    out += [_between(v2, v3)]
    for f in FINGERS:
        u1 = L(f"{f}_pp_dist") - L(f"{f}_pp_prox")
        u2 = L(f"{f}_mp_dist") - L(f"{f}_mp_prox")
        u3 = L(f"{f}_tip") - L(f"{f}_dp_nail")
        out += [np.arctan2(-u1[..., 2], u1[..., 0]), np.arctan2(u1[..., 1], np.hypot(u1[..., 0], u1[..., 2])),
                _between(u1, u2), _between(u2, u3)]
    return np.stack(out, -1)


def _between(a, b):
    """Signed flexion from a to b about the hand's lateral axis (+ toward the palm)."""
    c = np.cross(a, b)
    s = np.linalg.norm(c, axis=-1) * np.sign(c[..., 1] + 1e-9)
    return np.arctan2(s, np.sum(a * b, -1))


def extension_matrix() -> np.ndarray:
    """(23, 33): measured angles -> those angles plus cumulative segment angles."""
    e = np.zeros((N_ANGLES, 33))
    e[:, :N_ANGLES] = np.eye(N_ANGLES)
    c = N_ANGLES
    for k in range(4):                               # fingers: mcp+pip, mcp+pip+dip
        base = 7 + 4 * k
        e[base, c] = e[base + 2, c] = 1
        e[base, c + 1] = e[base + 2, c + 1] = e[base + 3, c + 1] = 1
        c += 2
    e[4, c] = e[6, c] = 1                            # thumb mcp + ip
    e[3, c + 1] = e[4, c + 1] = e[6, c + 1] = 1      # thumb elevation + mcp + ip
    return e


def _digit_columns():
    """Extended-angle columns of each digit (wrist, thumb, four fingers)."""
    cols = {"wrist": [0, 1], "thumb": [2, 3, 4, 5, 6, 31, 32]}
    for k, f in enumerate(FINGERS):
        base = 7 + 4 * k
        cols[f] = [base, base + 1, base + 2, base + 3, N_ANGLES + 2 * k, N_ANGLES + 2 * k + 1]
    return cols


def product_pairs() -> tuple[np.ndarray, np.ndarray]:
    """Pairs of trig columns multiplied in the design: within a digit, rotations compose.

    Trig column j is cos(ang'_j) for j < 33 and sin(ang'_{j-33}) after. For a
    finger the spread turns the flexion plane, so spread x every flexion; for
    the thumb and the wrist, whose axes are oblique, every pair.
    """
    n = 33
    I, J = [], []
    for name, cols in _digit_columns().items():
        trig = [c for c in cols] + [c + n for c in cols]
        if name in FINGERS:
            sp = [cols[1], cols[1] + n]
            fl = [c for c in cols if c != cols[1]]
            fl = fl + [c + n for c in fl]
            for a in sp:
                for b in fl:
                    I.append(a), J.append(b)
        else:
            for x in range(len(trig)):
                for y in range(x + 1, len(trig)):
                    if trig[y] - trig[x] != n:          # cos*sin of one angle is half a double angle: keep it too
                        pass
                    I.append(trig[x]), J.append(trig[y])
    return np.array(I), np.array(J)


_PI, _PJ = product_pairs()


def _design(ang_ext):
    """[1, cos(ang'), sin(ang'), products of trig terms within a digit]."""
    trig = np.concatenate([np.cos(ang_ext), np.sin(ang_ext)], -1)
    return np.concatenate([np.ones(ang_ext.shape[:-1] + (1,)), trig, trig[..., _PI] * trig[..., _PJ]], -1)


class HandModel:
    """Generative hand model: (pmH (..., 5), paH (..., 12)) -> markers (..., 50, 3)."""

    def __init__(self, arrays: dict):
        self.a = {k: np.asarray(v, float) for k, v in arrays.items()}

    # -- the paper's generative direction ------------------------------------
    def motion(self, pmH):
        mvt = self.a["mean_mH"] + np.asarray(pmH, float) @ self.a["eigv_mH"]
        r = self.a["R_mean"] @ rotvec_to_matrix(mvt[..., :3] / ROT_SCALE)
        return r, mvt[..., 3:]

    def local(self, paH):
        ang = self.a["mean_A"] + np.asarray(paH, float) @ self.a["eigv_A"]
        x = _design(ang @ self.a["E"]) @ self.a["Xang"]
        return x.reshape(x.shape[:-1] + (50, 3))

    def generate(self, pmH, paH):
        r, t = self.motion(pmH)
        loc = self.local(paH)
        return loc @ np.swapaxes(r, -1, -2) + t[..., None, :]

    def _gen_flat(self, x):
        return self.generate(x[:, :N_MOTION], x[:, N_MOTION:])

    def _local_and_jac(self, paH):
        """Hand-frame markers (B, 50, 3) and their derivatives along each shape parameter (B, 12, 50, 3)."""
        W = self.a["eigv_A"] @ self.a["E"]                       # (12, 33)
        ae = (self.a["mean_A"] + paH @ self.a["eigv_A"]) @ self.a["E"]
        c, s = np.cos(ae), np.sin(ae)
        trig = np.concatenate([c, s], -1)
        F = np.concatenate([np.ones(ae.shape[:-1] + (1,)), trig, trig[..., _PI] * trig[..., _PJ]], -1)
        X = self.a["Xang"]
        loc = (F @ X).reshape(len(F), 50, 3)
        dtrig = np.concatenate([-s[:, None, :] * W[None], c[:, None, :] * W[None]], -1)   # (B, 12, 66)
        dprod = dtrig[..., _PI] * trig[:, None, _PJ] + trig[:, None, _PI] * dtrig[..., _PJ]
        dF = np.concatenate([dtrig, dprod], -1)                                          # (B, 12, F-1)
        J = (dF @ X[1:]).reshape(len(F), -1, 50, 3)
        return loc, J

    def _gen_and_jac(self, x, eps: float = 1e-4):
        pm, pa = x[:, :N_MOTION], x[:, N_MOTION:]
        loc, Jl = self._local_and_jac(pa)
        r, t = self.motion(pm)
        rt = np.swapaxes(r, -1, -2)
        pred = loc @ rt + t[:, None, :]
        Js = Jl @ rt[:, None]
        Jm = []
        for k in range(N_MOTION):
            d = np.zeros(N_MOTION)
            d[k] = eps
            r2, t2 = self.motion(pm + d)
            Jm.append((loc @ np.swapaxes(r2, -1, -2) + t2[:, None, :] - pred) / eps)
        return pred, np.concatenate([np.stack(Jm, 1), Js], 1)

    # -- the inverse: fit the model to visible markers ------------------------
    def initial(self, markers):
        m = np.asarray(markers, float)
        back = m[:, list(handskel.BACK)]
        r, t = kabsch(self.a["ref_back"], back)
        bad = ~np.isfinite(r).all((-1, -2))
        if np.any(bad):       # too few back markers: align the mean hand on whatever is visible
            r2, t2 = kabsch(self.local(np.zeros(N_SHAPE)), m[bad])
            r[bad], t[bad] = r2, t2
        still = ~np.isfinite(r).all((-1, -2))
        r[still], t[still] = self.a["R_mean"], self.a["mean_mH"][3:]
        rv = matrix_to_rotvec(np.einsum("ji,njk->nik", self.a["R_mean"], r)) * ROT_SCALE
        mvt = np.concatenate([rv, t], -1)
        pm = (mvt - self.a["mean_mH"]) @ self.a["eigv_mH"].T
        loc = np.einsum("nji,nkj->nki", r, m - t[:, None, :])
        ang = measure_angles(loc)
        ang = np.where(np.isfinite(ang), ang, self.a["mean_A"])
        pa = (ang - self.a["mean_A"]) @ self.a["eigv_A"].T
        return np.concatenate([pm, pa], -1)

    def fit(self, markers, iters: int = 14):
        """Parameters (n, 17) = [pmH | paH] of each frame, from markers (n, 50, 3) with NaN."""
        m = np.asarray(markers, float)
        x0 = self.initial(m)
        sig = np.concatenate([self.a["sd_mH"], self.a["sd_A"]])
        x, w = lm_fit(self._gen_flat, m, x0, sig, iters=iters, jac=self._gen_and_jac)
        return x

    def fit_local(self, local, iters: int = 8):
        """Shape parameters (n, 12) of markers already in the hand frame (no motion)."""
        local = np.asarray(local, float)
        ang = measure_angles(local)
        ang = np.where(np.isfinite(ang), ang, self.a["mean_A"])
        x0 = (ang - self.a["mean_A"]) @ self.a["eigv_A"].T
        x, _ = lm_fit(self.local, local, x0, self.a["sd_A"], iters=iters,
                      jac=lambda p: self._local_and_jac(p))
        return x

    def reconstruct(self, markers):
        x = self.fit(markers)
        return self._gen_flat(x)

    @property
    def variance_explained(self) -> list[float]:
        return [float(v) for v in self.a["var_explained"]]
