"""Fitting a generative marker model to observed markers, many frames at once.

input:  a model function params (B, p) -> markers (B, m, 3), observed markers
        (B, m, 3) with NaN for the markers not seen, a starting point and the
        parameters' spreads (for a weak prior that keeps a frame with few
        visible markers well posed);
output: the parameters (B, p) and the per-marker weights used (0 where a
        marker was rejected as mislabelled or missing).

Levenberg-Marquardt with forward-difference Jacobians, one damping factor per
frame. Mislabelled markers (swapped labels) are rejected once the fit has
settled: a marker whose residual is far above the frame's median residual no
longer counts.
"""

from __future__ import annotations

import contextlib

import numpy as np


def single_thread():
    """BLAS on one thread: these are many small products, and threads only fight over shared cores."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


def fit(fun, obs, x0, sigma, iters: int = 14, robust_after: int = 6, reject_mm: float = 5.0,
        reject_ratio: float = 5.0, prior: float = 0.05, eps: float = 1e-3, batch: int = 2048, jac=None):
    """jac(x) -> (pred (B, m, 3), J (B, p, m, 3)) when the model has a faster Jacobian."""
    obs = np.asarray(obs, float)
    x0 = np.asarray(x0, float)
    out = np.empty_like(x0)
    wout = np.empty(obs.shape[:2])
    with single_thread():
        for s in range(0, len(obs), batch):
            sl = slice(s, s + batch)
            out[sl], wout[sl] = _fit_batch(fun, obs[sl], x0[sl], np.asarray(sigma, float), iters, robust_after,
                                           reject_mm, reject_ratio, prior, eps, jac)
    return out, wout


def _cost(pred, obs, w, x, sigma, prior):
    r = np.where(w[..., None] > 0, pred - obs, 0.0)
    return (w * np.sum(r * r, -1)).sum(-1) + prior * np.sum((x / sigma) ** 2, -1)


def _fit_batch(fun, obs, x, sigma, iters, robust_after, reject_mm, reject_ratio, prior, eps, jac=None):
    b, m, _ = obs.shape
    p = x.shape[1]
    w = np.isfinite(obs).all(-1).astype(float)
    obs0 = np.where(w[..., None] > 0, obs, 0.0)
    lam = np.full(b, 1e-2)
    pred = fun(x)
    cost = _cost(pred, obs0, w, x, sigma, prior)
    eye = np.eye(p)
    for it in range(iters):
        if it == robust_after:
            e = np.linalg.norm(pred - obs0, axis=-1)
            med = np.array([np.median(ei[wi > 0]) if np.any(wi > 0) else 0.0 for ei, wi in zip(e, w)])
            bad = (e > np.maximum(reject_mm, reject_ratio * med[:, None])) & (w > 0)
            w = np.where(bad, 0.0, w)
            cost = _cost(pred, obs0, w, x, sigma, prior)
        if jac is not None:
            _, J = jac(x)
            J = J.reshape(b, p, m * 3)
        else:
            xs = x[:, None, :] + eps * eye[None]                     # (b, p, p)
            pj = fun(xs.reshape(b * p, p)).reshape(b, p, m, 3)
            J = ((pj - pred[:, None]) / eps).reshape(b, p, m * 3)     # (b, p, m*3)
        wc = np.repeat(w, 3, axis=1)
        r = (pred - obs0).reshape(b, m * 3) * wc
        jtj = (J * wc[:, None, :]) @ np.swapaxes(J, -1, -2)
        jtr = (J @ r[..., None])[..., 0]
        jtj = jtj + prior * np.diag(1.0 / sigma ** 2)[None]
        jtr = jtr + prior * x / sigma ** 2
        diag = np.einsum("bii->bi", jtj)
        a = jtj + lam[:, None, None] * (diag[:, :, None] * eye[None] + 1e-9 * eye[None])
        step = -np.linalg.solve(a, jtr[..., None])[..., 0]
        xn = x + step
        pn = fun(xn)
        cn = _cost(pn, obs0, w, xn, sigma, prior)
        good = cn < cost
        x = np.where(good[:, None], xn, x)
        pred = np.where(good[:, None, None], pn, pred)
        cost = np.where(good, cn, cost)
        lam = np.where(good, lam * 0.3, lam * 10.0)
        lam = np.clip(lam, 1e-7, 1e7)
    return x, w
