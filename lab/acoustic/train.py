"""Train the acoustic model (numpy, no deep-learning framework) and write it as ONNX.

A time-delay network: the normalized log mel frames t-5..t+5 (``encoder.acoustic.CONTEXT``) ->
``HIDDEN`` ReLU units -> ``HIDDEN`` ReLU units -> log posteriors of ``encoder.acoustic.CLASSES``;
cross-entropy, Adam, mini-batches of frames drawn across all programmes, SpecAugment-style
frequency masks (``FREQ_MASK`` bands at most) and input noise. Written as ONNX with the
first layer as a 1-D convolution over time (the same arithmetic as the stacked frames), so the
run time feeds whole stretches of frames at once.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from encoder import acoustic

HIDDEN = 256
FREQ_MASK = 8


@dataclass
class Net:
    W: list[np.ndarray]
    b: list[np.ndarray]
    history: list[dict] = field(default_factory=list)


def init(n_in: int, n_out: int, rng: np.random.Generator) -> Net:
    sizes = [n_in, HIDDEN, HIDDEN, n_out]
    W = [(rng.standard_normal((a, b)) * np.sqrt(2.0 / a)).astype(np.float32) for a, b in zip(sizes, sizes[1:])]
    return Net(W, [np.zeros(b, np.float32) for b in sizes[1:]])


def stack(F: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Frames idx-C..idx+C of F (zero beyond its ends), flattened frame-major."""
    C = acoustic.CONTEXT
    Fp = np.pad(F, ((C, C), (0, 0)))
    return Fp[idx[:, None] + np.arange(2 * C + 1)[None, :]].reshape(len(idx), -1)


def forward(net: Net, X: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    acts = [X]
    h = X
    for k, (W, b) in enumerate(zip(net.W, net.b)):
        h = h @ W + b
        if k < len(net.W) - 1:
            h = np.maximum(h, 0)
        acts.append(h)
    z = h - h.max(1, keepdims=True)
    logp = z - np.log(np.exp(z).sum(1, keepdims=True))
    return acts, logp


def _mask_bands(X: np.ndarray, rng: np.random.Generator, width: int) -> np.ndarray:
    """SpecAugment's frequency masking: per example, a random run of up to ``width`` mel bands set
    to their mean (0 after normalization) in every frame of the context, and a little noise."""
    D = acoustic.N_MELS
    K = X.shape[1] // D
    Y = X.reshape(len(X), K, D).copy()
    w = rng.integers(0, width + 1, len(X))
    f0 = rng.integers(0, D, len(X))
    band = np.arange(D)[None, :]
    m = (band >= f0[:, None]) & (band < (f0 + w)[:, None])
    Y[np.broadcast_to(m[:, None, :], Y.shape)] = 0.0
    Y += rng.standard_normal(Y.shape).astype(np.float32) * np.float32(0.1)
    return Y.reshape(len(X), -1)


def train(feats: list[np.ndarray], labels: list[np.ndarray], val: tuple[list, list], epochs: int = 8,
          batch: int = 256, lr: float = 1e-3, seed: int = 0, log=print, freq_mask: int = 0) -> Net:
    rng = np.random.default_rng(seed)
    C = len(acoustic.CLASSES)
    net = init(feats[0].shape[1] * (2 * acoustic.CONTEXT + 1), C, rng)
    F = np.concatenate(feats)
    Y = np.concatenate(labels)
    # frame indices that do not straddle two programmes: stack inside each programme
    bounds = np.cumsum([0] + [len(f) for f in feats])
    Fp = [np.pad(f, ((acoustic.CONTEXT, acoustic.CONTEXT), (0, 0))) for f in feats]
    starts = np.concatenate([np.full(len(f), k) for k, f in enumerate(feats)])
    local = np.concatenate([np.arange(len(f)) for f in feats])
    m = [np.zeros_like(w) for w in net.W + net.b]
    v = [np.zeros_like(w) for w in net.W + net.b]
    step = 0
    n = len(Y)
    offs = np.arange(2 * acoustic.CONTEXT + 1)
    for ep in range(epochs):
        t0 = time.process_time()
        order = rng.permutation(n)
        loss_sum, cnt = 0.0, 0
        rate = lr * (0.5 ** max(0, ep - epochs // 2))
        for i in range(0, n - batch + 1, batch):
            sel = order[i:i + batch]
            X = np.stack([Fp[starts[j]][local[j] + offs].reshape(-1) for j in sel])
            if freq_mask:
                X = _mask_bands(X, rng, freq_mask)
            y = Y[sel]
            acts, logp = forward(net, X)
            loss_sum += -float(logp[np.arange(len(y)), y].sum())
            cnt += len(y)
            g = np.exp(logp)
            g[np.arange(len(y)), y] -= 1
            g /= len(y)
            grads_W, grads_b = [], []
            for k in range(len(net.W) - 1, -1, -1):
                grads_W.insert(0, acts[k].T @ g)
                grads_b.insert(0, g.sum(0))
                if k:
                    g = (g @ net.W[k].T) * (acts[k] > 0)
            step += 1
            params = net.W + net.b
            grads = grads_W + grads_b
            for q, (p, gr) in enumerate(zip(params, grads)):
                m[q] = 0.9 * m[q] + 0.1 * gr
                v[q] = 0.999 * v[q] + 0.001 * gr * gr
                mh = m[q] / (1 - 0.9 ** step)
                vh = v[q] / (1 - 0.999 ** step)
                p -= (rate * mh / (np.sqrt(vh) + 1e-8)).astype(np.float32)
        acc = accuracy(net, *val)
        rec = {"epoch": ep + 1, "loss": round(loss_sum / max(1, cnt), 4), "val_frame_accuracy": round(acc, 4),
               "cpu_s": round(time.process_time() - t0, 1)}
        net.history.append(rec)
        log(f"  epoch {rec['epoch']}: loss {rec['loss']}, validation frames right {acc:.1%} ({rec['cpu_s']} s)")
    del F, bounds
    return net


def accuracy(net: Net, feats: list[np.ndarray], labels: list[np.ndarray]) -> float:
    right = tot = 0
    for f, y in zip(feats, labels):
        _, logp = forward(net, stack(f, np.arange(len(f))))
        right += int((logp.argmax(1) == y).sum())
        tot += len(y)
    return right / max(1, tot)


def to_onnx(net: Net, path: str, meta: dict) -> None:
    """The network as ONNX: feats [1, N_MELS, T] -> log posteriors [1, classes, T]."""
    import json

    import onnx
    from onnx import TensorProto, helper, numpy_helper
    K = 2 * acoustic.CONTEXT + 1
    D = acoustic.N_MELS
    W1 = net.W[0].reshape(K, D, -1).transpose(2, 1, 0)  # (H, D, K)
    inits = [numpy_helper.from_array(W1.astype(np.float32), "W1"), numpy_helper.from_array(net.b[0], "B1")]
    nodes = [helper.make_node("Conv", ["feats", "W1", "B1"], ["h1"], pads=[acoustic.CONTEXT] * 2,
                              kernel_shape=[K]),
             helper.make_node("Relu", ["h1"], ["a1"])]
    prev = "a1"
    for k in range(1, len(net.W)):
        Wk = net.W[k].T[:, :, None].astype(np.float32)
        inits += [numpy_helper.from_array(Wk, f"W{k + 1}"), numpy_helper.from_array(net.b[k], f"B{k + 1}")]
        nodes.append(helper.make_node("Conv", [prev, f"W{k + 1}", f"B{k + 1}"], [f"h{k + 1}"], kernel_shape=[1]))
        if k < len(net.W) - 1:
            nodes.append(helper.make_node("Relu", [f"h{k + 1}"], [f"a{k + 1}"]))
            prev = f"a{k + 1}"
        else:
            prev = f"h{k + 1}"
    nodes.append(helper.make_node("LogSoftmax", [prev], ["logp"], axis=1))
    g = helper.make_graph(nodes, "cuecast_acoustic_fr",
                          [helper.make_tensor_value_info("feats", TensorProto.FLOAT, [1, D, "T"])],
                          [helper.make_tensor_value_info("logp", TensorProto.FLOAT, [1, len(acoustic.CLASSES), "T"])],
                          inits)
    model = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)], producer_name="cuecast lab.acoustic")
    model.ir_version = 8
    for k, v in meta.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v if isinstance(v, str) else json.dumps(v)
    onnx.checker.check_model(model)
    onnx.save(model, path)
