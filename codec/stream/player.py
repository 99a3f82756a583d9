"""P layer: tracks of model parameters <-> arithmetic-coded payloads, one per window.

input (encoder): a track ``x`` of shape (frames, 29) -- hand motion 5, hand
shape 12, head 5, face 7 (``GROUPS``) -- at ``fps`` frames a second, from the
synthesizer or fitted to a human interpreter's motion capture; the settings
(``PConfig``: window, key-frame spacing D, quality). output: one payload per
window of N frames; the decoder returns the window's N frames.

Coding, per window and parameter j (``docs/stream.md`` has every bit):
- key frames every D frames from the window's first, plus one at the
  window's end (the next window's first frame, or the track's last frame);
- each key value quantized to an integer index ``round(x / step_j)``,
  ``step_j = base_j * 2^((quality - 16) / 4)`` (``base_j`` per model version,
  ``codec/data/stream_p_steps.tsv``);
- the first index coded as a signed integer, the next by its residual
  against the previous key (order 1) or the linear extrapolation of the two
  before (order 2: ``2 i[k-1] - i[k-2]``; ``i[k-1]`` for the second), the
  order chosen per window and group by the encoder, in adaptive contexts per
  parameter group;
- the decoder interpolates the frames between key frames with a cubic
  Hermite spline (Catmull-Rom slopes, one-sided at the ends).
The distortion is whatever function the caller measures with
(``measure``): mean marker error in mm through the cuer models, or
parameter error while they are not there.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Callable, Sequence

import numpy as np

from ..errors import ModelError, StreamError
from .arith import BitContext, Decoder, Encoder

GROUPS = (("hand_motion", 5), ("hand_shape", 12), ("head", 5), ("face", 7))
N_PARAMS = sum(n for _, n in GROUPS)
GROUP_OF = np.repeat(np.arange(len(GROUPS)), [n for _, n in GROUPS])
FPS_CODES = (25, 30, 50, 60, 100, 120, 24, 48)
MAX_WINDOW_FRAMES = 255
MAX_D = 32
FRAME_MOD = 1 << 16
N_QUALITY = 32


@dataclass(frozen=True)
class PConfig:
    fps: int = 120              #: the synthesizer's and the corpora's rate
    window_frames: int = 96     #: frames per window (packet): 800 ms at 120 Hz
    #: key-frame spacing in frames, one for all groups or one per group
    #: (hand motion, hand shape, head, face)
    d: int | tuple[int, int, int, int] = (4, 4, 8, 3)
    quality: int = 17           #: step multiplier 2^((quality - 16) / 4); lower is finer
    #: 1: the shipped cuer models (codec/data/models/cuer.npz); 0: generic unit-scale parameters
    model_version: int = 1
    source: int = 0             #: 0 synthesized, 1 human motion


@lru_cache(maxsize=8)
def base_steps(model_version: int = 0) -> np.ndarray:
    """Per-parameter quantizer steps of a model version (codec/data/stream_p_steps.tsv)."""
    text = resources.files("codec").joinpath("data/stream_p_steps.tsv").read_text("utf-8")
    for ln in text.splitlines():
        if ln.startswith("#") or not ln.strip():
            continue
        f = ln.split("\t")
        if int(f[0]) == model_version:
            v = np.array([float(x) for x in f[1:]], float)
            if len(v) != N_PARAMS or np.any(v <= 0):
                raise ModelError(f"stream_p_steps.tsv: model {model_version} needs {N_PARAMS} positive steps")
            return v
    raise ModelError(f"stream_p_steps.tsv has no steps for model version {model_version}; "
                     f"the decoder is older than the stream's model (update cuecast)")


def steps(cfg_quality: int, model_version: int = 0) -> np.ndarray:
    return base_steps(model_version) * 2.0 ** ((cfg_quality - 16) / 4.0)


def key_frames(n: int, d: int, has_next: bool) -> list[int]:
    """Key frame positions of a window of n frames (n: the next window's first frame)."""
    ks = list(range(0, n, d))
    end = n if has_next else n - 1
    if end > ks[-1]:
        ks.append(end)
    return ks


def interpolate(kf: Sequence[int], vals: np.ndarray, n: int) -> np.ndarray:
    """Cubic Hermite through (kf, vals[k]) at frames 0..n-1; vals (keys, params)."""
    t = np.asarray(kf, float)
    v = np.asarray(vals, float)
    if len(t) == 1:
        return np.repeat(v[:1], n, axis=0)
    m = np.empty_like(v)
    m[0] = (v[1] - v[0]) / (t[1] - t[0])
    m[-1] = (v[-1] - v[-2]) / (t[-1] - t[-2])
    if len(t) > 2:
        m[1:-1] = (v[2:] - v[:-2]) / (t[2:] - t[:-2])[:, None]
    f = np.arange(n, dtype=float)
    seg = np.clip(np.searchsorted(t, f, side="right") - 1, 0, len(t) - 2)
    h = t[seg + 1] - t[seg]
    s = (f - t[seg]) / h
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    return (h00[:, None] * v[seg] + (h10 * h)[:, None] * m[seg] + h01[:, None] * v[seg + 1]
            + (h11 * h)[:, None] * m[seg + 1])


def _contexts() -> dict[str, list[BitContext]]:
    c = {}
    for g in range(len(GROUPS)):
        c[f"z{g}"] = [BitContext(2048)]
        c[f"s{g}"] = [BitContext(2048)]
        c[f"m{g}"] = [BitContext(2048) for _ in range(8)]
    c["az"], c["as"], c["am"] = [BitContext(400)], [BitContext(2048)], [BitContext(3000) for _ in range(16)]
    c["n"] = [BitContext(2048) for _ in range(8)]
    return c


def fit_keys(x: np.ndarray, kf: Sequence[int], first: np.ndarray | None = None) -> np.ndarray:
    """Key values whose spline fits frames x (the encoder's choice; least squares, so that
    noise and the samples between keys count): x has kf[-1] + 1 frames; ``first`` fixes key 0."""
    K = len(kf)
    m = kf[-1] + 1
    B = interpolate(kf, np.eye(K), m)
    if kf[-1] >= m - 1 and len(x) > m - 1:
        B[-1] = 0.0
        B[-1, -1] = 1.0
    y = np.asarray(x[:m], float)
    if first is not None:
        y = y - B[:, :1] * first[None, :]
        B = B[:, 1:]
    sol = np.linalg.lstsq(B, y, rcond=None)[0]
    return np.vstack([first[None, :], sol]) if first is not None else sol


def _ds(cfg: "PConfig") -> tuple[int, ...]:
    d = cfg.d if isinstance(cfg.d, tuple) else (cfg.d,) * len(GROUPS)
    if len(d) != len(GROUPS) or not all(1 <= v <= MAX_D for v in d):
        raise StreamError(f"P key-frame spacing {cfg.d} cannot be carried (1..{MAX_D} per group)")
    return tuple(int(v) for v in d)


def encode_window(x: np.ndarray, cfg: PConfig, nxt: np.ndarray | None, frame0: int = 0,
                  first_index: np.ndarray | None = None, out_last: list | None = None) -> bytes:
    """Frames x (n, 29) of one window starting at frame ``frame0`` (and the next window's first frame).

    ``first_index``: the quantized first keys the previous window ended on (keeps the track
    continuous); ``out_last`` receives this window's last key indices."""
    n = len(x)
    if not (1 <= n <= MAX_WINDOW_FRAMES) or x.shape[1] != N_PARAMS:
        raise StreamError(f"P window of shape {x.shape}: need 1..{MAX_WINDOW_FRAMES} frames of {N_PARAMS}")
    if cfg.fps not in FPS_CODES or not (0 <= cfg.quality < N_QUALITY) or not (0 <= cfg.model_version < 256):
        raise StreamError(f"P settings fps={cfg.fps} quality={cfg.quality} cannot be carried")
    ds = _ds(cfg)
    st = steps(cfg.quality, cfg.model_version)
    full = np.vstack([x, nxt[None, :]]) if nxt is not None else x
    e = Encoder()
    c = _contexts()
    e.uniform(cfg.model_version, 256)
    e.uniform(FPS_CODES.index(cfg.fps), len(FPS_CODES))
    for d in ds:
        e.uniform(d - 1, MAX_D)
    e.uniform(cfg.quality, N_QUALITY)
    e.uniform(frame0 % FRAME_MOD, FRAME_MOD)
    e.uint(n - 1, c["n"])
    e.raw(1 if nxt is not None else 0)
    last = np.zeros(N_PARAMS, np.int64)
    for g, cols in enumerate(_GROUP_COLS):
        kf = key_frames(n, ds[g], nxt is not None)
        sub = full[:, cols]
        f_idx = first_index[cols] if first_index is not None else None
        if len(kf) > 1:
            vals = fit_keys(sub, kf, f_idx * st[cols] if f_idx is not None else None)
        else:
            vals = sub[kf]
        idx = np.rint(vals / st[cols]).astype(np.int64)
        if f_idx is not None:
            idx[0] = f_idx
        last[cols] = idx[-1]
        order = _best_order(idx, g)
        e.raw(order - 1)
        _code_indices(e, idx, c, g, order)
    if out_last is not None:
        out_last.append(last)
    return e.finish()


_GROUP_COLS: list[np.ndarray] = []
_a = 0
for _name, _n in GROUPS:
    _GROUP_COLS.append(np.arange(_a, _a + _n))
    _a += _n


def _pred(idx: np.ndarray, k: int, j: int, order: int) -> int:
    """Prediction of key k of parameter j: the previous key (order 1) or the line through the
    two before (order 2; order 1 for the second key)."""
    if order == 1 or k == 1:
        return int(idx[k - 1, j])
    return int(2 * idx[k - 1, j] - idx[k - 2, j])


def _best_order(idx: np.ndarray, g: int) -> int:
    """The encoder's choice of predictor for a group (the cheaper on its own contexts)."""
    if len(idx) < 3:
        return 1
    sizes = []
    for order in (1, 2):
        e = Encoder()
        _code_indices(e, idx, _contexts(), g, order)
        sizes.append(e.w.bit_length)
    return 1 if sizes[0] <= sizes[1] else 2


def _code_indices(e, idx: np.ndarray, c, g: int, order: int = 2) -> None:
    K, P = idx.shape
    z, s, m = c[f"z{g}"][0], c[f"s{g}"][0], c[f"m{g}"]
    for j in range(P):
        e.sint(int(idx[0, j]), c["az"][0], c["as"][0], c["am"])
        for k in range(1, K):
            e.sint(int(idx[k, j]) - _pred(idx, k, j, order), z, s, m)


def decode_window(payload: bytes, model_version_expected: int | None = None) -> tuple[PConfig, int, np.ndarray]:
    """Payload -> (settings, first frame mod 2^16, frames (n, 29)); StreamError on anything inconsistent."""
    d = Decoder(bytes(payload))
    c = _contexts()
    mv = d.uniform(256)
    if model_version_expected is not None and mv != model_version_expected:
        raise StreamError(f"P packet for model version {mv}, this decoder has {model_version_expected}")
    fps = FPS_CODES[d.uniform(len(FPS_CODES))]
    ds = tuple(d.uniform(MAX_D) + 1 for _ in GROUPS)
    q = d.uniform(N_QUALITY)
    f0 = d.uniform(FRAME_MOD)
    n = d.uint(c["n"]) + 1
    if n > MAX_WINDOW_FRAMES:
        raise StreamError(f"P packet with {n} frames (max {MAX_WINDOW_FRAMES})")
    has_next = bool(d.raw())
    try:
        st = steps(q, mv)
    except ModelError as e:
        raise StreamError(str(e)) from None
    out = np.zeros((n, N_PARAMS))
    limit = 1 << 40
    for g, cols in enumerate(_GROUP_COLS):
        kf = key_frames(n, ds[g], has_next)
        K = len(kf)
        idx = np.zeros((K, len(cols)), np.int64)
        order = d.raw() + 1
        z, s, m = c[f"z{g}"][0], c[f"s{g}"][0], c[f"m{g}"]
        for j in range(len(cols)):
            idx[0, j] = d.sint(c["az"][0], c["as"][0], c["am"])
            for k in range(1, K):
                v = _pred(idx, k, j, order) + d.sint(z, s, m)
                if abs(v) > limit:
                    raise StreamError("P packet: parameter out of range")
                idx[k, j] = v
        out[:, cols] = interpolate(kf, idx.astype(float) * st[cols], n)
    return PConfig(fps, n, ds, q, mv), f0, out


def encode_track(x: np.ndarray, cfg: PConfig, max_payload: int = 255) -> list[tuple[int, bytes]]:
    """A whole track -> [(first frame, payload)] for windows of cfg.window_frames (halved until they fit)."""
    x = np.asarray(x, float)
    if x.ndim != 2 or x.shape[1] != N_PARAMS:
        raise StreamError(f"a P track has {N_PARAMS} parameters per frame, not shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise StreamError("the P track has NaN or infinite values")
    out = []
    prev: list = [None]

    def window(a: int, b: int) -> None:
        nxt = x[b] if b < len(x) else None
        last: list = []
        pl = encode_window(x[a:b], cfg, nxt, a, prev[0], last)
        if len(pl) > max_payload and b - a > 1:
            mid = a + (b - a) // 2
            window(a, mid)
            window(mid, b)
        elif len(pl) > max_payload:
            raise StreamError("a single P frame does not fit a packet; raise the quality number")
        else:
            out.append((a, pl))
            prev[0] = last[0] if nxt is not None else None

    for a in range(0, len(x), cfg.window_frames):
        window(a, min(a + cfg.window_frames, len(x)))
    return out


def unwrap_frame(f0_field: int, approx_frame: int) -> int:
    d = (f0_field - approx_frame) % FRAME_MOD
    return approx_frame + (d - FRAME_MOD if d >= FRAME_MOD // 2 else d)


def decode_track(windows: Sequence[tuple[int, bytes | None]], n_frames: int | None = None) -> np.ndarray:
    """[(approximate first frame, payload or None)] -> track; frames of lost windows hold the
    last frame decoded (NaN before the first)."""
    parts = []
    for a, pl in windows:
        if pl is None:
            continue
        _, f0, y = decode_window(pl)
        parts.append((unwrap_frame(f0, a), y))
    end = max(a + len(y) for a, y in parts) if parts else 0
    n = n_frames or end
    out = np.full((n, N_PARAMS), np.nan)
    for a, y in parts:
        if 0 <= a < n:
            out[a:a + len(y)] = y[:n - a]
    # hold through lost windows
    for i in range(1, n):
        if np.isnan(out[i, 0]) and not np.isnan(out[i - 1, 0]):
            out[i] = out[i - 1]
    return out


def rate_bps(payloads: Sequence[bytes], n_frames: int, fps: int, overhead_bytes: int = 0) -> float:
    return 8.0 * sum(len(p) + overhead_bytes for p in payloads) * fps / max(1, n_frames)


def parameter_error(ref: np.ndarray, dec: np.ndarray) -> float:
    """Mean absolute parameter error (the default measure while no cuer model is given)."""
    return float(np.nanmean(np.abs(np.asarray(ref) - np.asarray(dec))))


def default_distortion() -> tuple[Callable[[np.ndarray, np.ndarray], float], str]:
    """Mean marker error (mm) through the shipped cuer models, else the parameter error."""
    try:
        from ..cuer import models
        from .pmeasure import marker_error_fn
        return marker_error_fn(models.load()), "mm"
    except Exception:  # no trained models installed
        return parameter_error, "parameter units"


def measure(ref: np.ndarray, cfg: PConfig, distortion: Callable[[np.ndarray, np.ndarray], float]
            = parameter_error) -> tuple[float, float]:
    """(bit/s of payload + packet overhead, distortion) of coding ``ref`` with ``cfg``."""
    from .packet import OVERHEAD
    enc = encode_track(ref, cfg)
    dec = decode_track(enc, len(ref))
    return rate_bps([p for _, p in enc], len(ref), cfg.fps, OVERHEAD), distortion(ref, dec)
