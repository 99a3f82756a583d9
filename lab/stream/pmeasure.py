"""The P tables' training, for the P-layer distortion through the cuer models (mean marker error
in mm: ``codec.stream.player.marker_error_fn``).

Training (``python -m lab.stream.pmeasure --train``): the rotation of a model
version (``stream_p_transform.tsv``) from the models' marker metric (weighted so
that squared error follows the mean marker error, ``mae_metric``) and the
principal axes of training tracks, then the coder's starting context
probabilities (``stream_p_contexts.tsv``) from coding those tracks. Training
tracks: the synthesizer on the "train" split of ``lab.stream.corpus``, and
corpus-3 sentences 100-129 of the reference cuer (markers with noise and
occlusions) fitted by the models -- disjoint from what the benchmark measures
(the "test" split, sentences 200 and up).
"""

from __future__ import annotations

import argparse
import pathlib
from typing import Iterable, Sequence

import numpy as np

from codec.stream.player import markers

N_MARKERS = 113
TRAIN_SENTENCES = range(100, 130)
TRAIN_SCORE_SEEDS = (101, 102, 103, 104)
TRAIN_QUALITIES = (38, 42, 46, 50)
#: context training passes: dead-zone rounding first, then the rate-distortion search on the last pass's rates
TRAIN_LAMBDAS = (0.0, 0.3)
MAE_ITERATIONS = 4


def jacobians(models, poses: np.ndarray, rel_step: float = 1e-3) -> np.ndarray:
    """(poses, 3 * markers, 29): d marker coordinate (mm) / d parameter, central differences."""
    p0 = np.asarray(poses, float)
    sd = np.maximum(p0.std(axis=0), 1e-3) if len(p0) > 1 else np.ones(p0.shape[1])
    out = np.zeros((len(p0), 3 * markers(models, p0[:1]).shape[1], p0.shape[1]))
    for j in range(p0.shape[1]):
        d = rel_step * sd[j]
        hi, lo = p0.copy(), p0.copy()
        hi[:, j] += d
        lo[:, j] -= d
        out[:, :, j] = (markers(models, hi) - markers(models, lo)).reshape(len(p0), -1) / (2 * d)
    return out


def marker_metrics(models, poses: np.ndarray) -> np.ndarray:
    """(markers, 29, 29): G_m = mean over poses of J_m^T J_m, J_m the (3, 29) Jacobian of marker m;
    dp^T G_m dp is marker m's mean squared motion for a parameter change dp."""
    J = jacobians(models, poses)
    J = J.reshape(len(J), -1, 3, J.shape[2])
    return np.einsum("pmij,pmik->mjk", J, J) / len(J)


def marker_metric(models, poses: np.ndarray) -> np.ndarray:
    """G (29, 29) = mean over markers of G_m: dp^T G dp is the mean squared marker motion."""
    return marker_metrics(models, poses).mean(axis=0)


def _whitener(G: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh((G + G.T) / 2)
    return (V * np.sqrt(np.maximum(w, 1e-12 * w.max()))) @ V.T


def mae_metric(Gm: np.ndarray, iterations: int = MAE_ITERATIONS) -> np.ndarray:
    """The metric whose squared error tracks the *mean* marker error (not the RMS): the markers'
    metrics weighted by 1 / (each marker's RMS error under noise that is white in the metric),
    iterated to a fixed point. (d/dS of sum_m sqrt(tr(G_m S)) is sum_m G_m / (2 sqrt(tr(G_m S))):
    markers that move a lot per unit already dominate their error; the weights even them.)
    Scaled to the trace of the plain mean metric."""
    G0 = Gm.mean(axis=0)
    G = G0
    for _ in range(iterations):
        Wi = np.linalg.inv(_whitener(G))
        r = np.sqrt(np.maximum(np.einsum("mjk,kj->m", Gm, Wi @ Wi.T), 1e-30))
        G = np.einsum("m,mjk->jk", r.mean() / r, Gm) / len(Gm)
        G *= np.trace(G0) / np.trace(G)
    return G


# --- training -----------------------------------------------------------------------------

def train_transform(models, tracks: Sequence[np.ndarray], every: int = 12,
                    iterations: int = MAE_ITERATIONS) -> tuple[np.ndarray, np.ndarray]:
    """(mu, fwd): the rotation whitening the models' marker metric (``mae_metric`` of the poses of
    every ``every``-th frame; ``iterations=0``: the plain mean squared metric), then onto the
    principal axes of the whitened tracks (decreasing variance; each axis' sign: its largest
    entry positive)."""
    x = np.vstack([np.asarray(t, float) for t in tracks])
    W = _whitener(mae_metric(marker_metrics(models, x[::every]), iterations))
    mu = x.mean(axis=0)
    y = (x - mu) @ W.T
    ev, U = np.linalg.eigh(np.cov(y.T))
    U = U[:, np.argsort(ev)[::-1]]
    U *= np.sign(U[np.abs(U).argmax(axis=0), np.arange(U.shape[1])])
    return mu, U.T @ W


def transform_rows(version: int, mu: np.ndarray, fwd: np.ndarray) -> list[str]:
    from codec.stream.player import N_PARAMS, integer_inverse
    inv_int, sh = integer_inverse(np.linalg.inv(fwd))
    rows = ["\t".join([str(version), "mu", "-"] + [repr(float(v)) for v in mu])]
    rows += ["\t".join([str(version), "fwd", str(c)] + [repr(float(v)) for v in fwd[c]]) for c in range(N_PARAMS)]
    rows += ["\t".join([str(version), "inv", str(j), str(int(sh[j]))] + [str(int(v)) for v in inv_int[j]])
             for j in range(N_PARAMS)]
    return rows


def context_counts(tracks: Iterable[np.ndarray], cfgs, tf=None) -> np.ndarray:
    """(contexts, 2) counts of zeros and ones each context sees coding ``tracks`` with each config
    (and the rotation ``tf``, by default the configs' model version's)."""
    from codec.stream import player
    from codec.stream.arith import Encoder

    class Counting(Encoder):
        def __init__(self, ids):
            super().__init__()
            self.ids, self.n = ids, np.zeros((len(ids), 2), np.int64)

        def bit(self, ctx, b):
            i = self.ids.get(id(ctx))
            if i is not None:
                self.n[i, b] += 1
            super().bit(ctx, b)

    total = np.zeros((len(player.initial_contexts()), 2), np.int64)
    for x in tracks:
        for cfg in cfgs:
            t = tf or player.transform(cfg.model_version)
            for a in range(0, len(x), cfg.window_frames):
                q = player.quantize_window(x[a:a + cfg.window_frames], cfg, t)
                ctx = player._contexts()
                e = Counting({id(c): i for i, c in enumerate(ctx)})
                player._code_coefficients(e, q, ctx)
                total += e.n
    return total


def context_rows(counts: np.ndarray) -> list[str]:
    from codec.stream.arith import PROB_MAX, PROB_MIN, PROB_ONE
    from codec.stream.player import CTX_PER_BAND, N_BANDS, N_PARAMS
    p = np.clip(np.floor(PROB_ONE * (counts[:, 1] + 0.5) / (counts.sum(axis=1) + 1.0) + 0.5), PROB_MIN, PROB_MAX)
    p = p.astype(int).reshape(N_PARAMS, N_BANDS + 1, CTX_PER_BAND)
    return ["\t".join([str(c), str(b)] + [str(v) for v in p[c, b]])
            for c in range(N_PARAMS) for b in range(N_BANDS + 1)]


def training_tracks(models, log=lambda *a: None) -> list[np.ndarray]:
    """The synthesizer on generated French of the train split, and fitted corpus-3 recordings."""
    from lab.cuer import corpus as ccorpus
    from codec.synth import Synthesizer
    from lab.stream import corpus
    syn = Synthesizer(models)
    out = []
    for s in TRAIN_SCORE_SEEDS:
        out.append(syn.synthesize(corpus.french_score(40, seed=s, split="train"), fps=120).params)
        log(f"synthesized train score {s}: {len(out[-1])} frames")
    for i in TRAIN_SENTENCES:
        out.append(models.fit(ccorpus.corpus3_sentence(i).markers))
        log(f"fitted corpus-3 sentence {i}: {len(out[-1])} frames")
    return out


def main(argv=None) -> int:
    from codec.stream import player
    from codec.cuer import models as cmodels
    ap = argparse.ArgumentParser(description="Train the P layer's tables for the shipped cuer models.")
    ap.add_argument("--train", action="store_true", help="build stream_p_transform.tsv and stream_p_contexts.tsv")
    ap.add_argument("--contexts-only", action="store_true", help="keep the rotation, retrain the contexts")
    ap.add_argument("--version", type=int, default=1, help="model version of the rotation (default 1)")
    a = ap.parse_args(argv)
    out = pathlib.Path(__file__).resolve().parent.parent / "data"   # the tables the coder reads
    if not (a.train or a.contexts_only):
        ap.print_help()
        return 0
    m = cmodels.load()
    tracks = training_tracks(m, log=print)
    path = out / "stream_p_transform.tsv"
    tf = player.transform(a.version)
    if not a.contexts_only:
        mu, fwd = train_transform(m, tracks)
        head = ["# P layer rotation per model version: mu (29 means), fwd (component c: 29 weights, encoder only),",
                "# inv (parameter j: shift S_j, 29 integers = the inverse's row times 2^S_j). Built by",
                "# python -m lab.stream.pmeasure --train (marker metric of codec/data/models/cuer.npz)."]
        path.write_text("\n".join(head + transform_rows(a.version, mu, fwd)) + "\n", encoding="utf-8")
        inv_int, sh = player.integer_inverse(np.linalg.inv(fwd))
        tf = player.Transform(a.version, mu, fwd, inv_int, sh)
        player.transform.cache_clear()
        print(f"wrote {path}")
    cpath = out / "stream_p_contexts.tsv"
    head = ["# P layer: starting P(1) (1/4096) of the coder's contexts: component, band (7 = the empty flag),",
            f"# then {player.CTX_PER_BAND} slots: sig after 0/1/more, last, gt1, gt2, sign, {player.N_MAG_CTX} magnitude prefix.",
            "# Built by python -m lab.stream.pmeasure --train."]
    for lam in TRAIN_LAMBDAS:
        cfgs = [player.PConfig(quality=q, model_version=a.version, rdo_lambda=lam) for q in TRAIN_QUALITIES]
        counts = context_counts(tracks, cfgs, tf)
        cpath.write_text("\n".join(head + context_rows(counts)) + "\n", encoding="utf-8")
        player.initial_contexts.cache_clear()
        player._bit_costs.cache_clear()
        print(f"wrote {cpath} (pass with lambda {lam})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
