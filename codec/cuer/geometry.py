"""Rotations and rigid fits, batched over leading axes (numpy only).

input: angles in radians, points in mm, arrays shaped (..., 3) or (..., 3, 3);
output: the same leading shape. Rotation vectors (axis * angle) are the
rigid-motion parameters the models and the stream carry.
"""

from __future__ import annotations

import numpy as np


def rx(a):
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def ry(a):
    """Rotation about y; a positive angle turns +x toward -z (finger flexion)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rz(a):
    """Rotation about z; a positive angle turns +x toward +y."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def rotvec_to_matrix(r):
    """Rodrigues: (..., 3) rotation vectors -> (..., 3, 3)."""
    r = np.asarray(r, dtype=float)
    th = np.sqrt(np.sum(r * r, -1) + 1e-300)[..., None, None]
    k = np.zeros(r.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = -r[..., 2], r[..., 1]
    k[..., 1, 0], k[..., 1, 2] = r[..., 2], -r[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -r[..., 1], r[..., 0]
    small = th < 1e-8
    a = np.where(small, 1.0, np.sin(th) / th)
    b = np.where(small, 0.5, (1 - np.cos(th)) / (th * th))
    return np.eye(3) + a * k + b * (k @ k)


def matrix_to_rotvec(m):
    """(..., 3, 3) rotation matrices -> (..., 3) rotation vectors (angle < pi)."""
    m = np.asarray(m, dtype=float)
    tr = np.clip((np.trace(m, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    th = np.arccos(tr)
    v = np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1)
    s = np.sin(th)
    f = np.where(th < 1e-6, 0.5 + th * th / 12, th / (2 * np.where(s < 1e-12, 1.0, s)))
    out = v * f[..., None]
    # near pi: take the axis from the symmetric part
    near = th > np.pi - 1e-3
    if np.any(near):
        mm = m[near]
        b = (mm + np.swapaxes(mm, -1, -2)) / 2 - np.eye(3) * np.cos(th[near])[..., None, None]
        idx = np.argmax(np.diagonal(b, axis1=-2, axis2=-1), -1)
        ax = b[np.arange(len(idx)), idx]
        ax /= np.linalg.norm(ax, axis=-1, keepdims=True)
        sign = np.sign(np.sum(ax * v[near], -1) + 1e-30)
        out[near] = ax * (th[near] * sign)[..., None]
    return out


def pose(rot, trans):
    """(..., 3, 3) and (..., 3) -> (..., 4, 4) homogeneous transforms."""
    rot = np.asarray(rot, dtype=float)
    trans = np.asarray(trans, dtype=float)
    shape = np.broadcast_shapes(rot.shape[:-2], trans.shape[:-1])
    out = np.zeros(shape + (4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = trans
    out[..., 3, 3] = 1.0
    return out


def apply(t, points):
    """Apply (..., 4, 4) transforms to (..., N, 3) points."""
    t = np.asarray(t)
    return np.einsum("...ij,...nj->...ni", t[..., :3, :3], points) + t[..., None, :3, 3]


def kabsch(ref, pts, weights=None):
    """Best rigid motion (R, t) with pts ~ R @ ref + t, per frame.

    ref: (N, 3) or (..., N, 3); pts: (..., N, 3) with NaN for missing markers
    (weights 0 there). Frames with fewer than 3 valid markers give NaN.
    """
    pts = np.asarray(pts, dtype=float)
    ref = np.broadcast_to(np.asarray(ref, dtype=float), pts.shape)
    w = np.isfinite(pts).all(-1).astype(float)
    if weights is not None:
        w = w * weights
    p = np.where(w[..., None] > 0, pts, 0.0)
    sw = w.sum(-1, keepdims=True)
    ok = (w > 0).sum(-1) >= 3
    sw = np.where(sw > 0, sw, 1.0)
    cp = (w[..., None] * p).sum(-2) / sw
    cr = (w[..., None] * ref).sum(-2) / sw
    h = np.einsum("...n,...ni,...nj->...ij", w, ref - cr[..., None, :], p - cp[..., None, :])
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.swapaxes(vt, -1, -2) @ np.swapaxes(u, -1, -2)))
    dm = np.ones(d.shape + (3,))
    dm[..., 2] = d
    r = np.swapaxes(vt, -1, -2) @ (dm[..., :, None] * np.swapaxes(u, -1, -2))
    t = cp - np.einsum("...ij,...j->...i", r, cr)
    r[~ok] = np.nan
    t[~ok] = np.nan
    return r, t


def minimum_jerk(s):
    """0 -> 1 smooth step with zero velocity and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


def mean_rotation(r):
    """Chordal L2 mean of (n, 3, 3) rotations."""
    u, _, vt = np.linalg.svd(np.nansum(r, 0))
    m = u @ vt
    if np.linalg.det(m) < 0:
        u[:, -1] *= -1
        m = u @ vt
    return m


def procrustes_mean(pts, iters: int = 4):
    """Generalised Procrustes mean shape of (n, k, 3) configurations (complete frames)."""
    ref = pts[0] - pts[0].mean(0)
    for _ in range(iters):
        r, t = kabsch(ref, pts)
        local = np.einsum("nji,nkj->nki", r, pts - t[:, None, :])
        ref = local.mean(0)
        ref = ref - ref.mean(0)
    return ref


def frame_from_axes(origin, x_dir, y_hint):
    """A right-handed frame (R columns x, y, z) with x along x_dir and y near y_hint."""
    x = x_dir / np.linalg.norm(x_dir)
    y = y_hint - (y_hint @ x) * x
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    return np.stack([x, y, z], -1), origin
