"""P layer (payload format 2): tracks of model parameters <-> arithmetic-coded payloads, one per window.

input (encoder): a track ``x`` of shape (frames, 29) -- hand motion 5, hand
shape 12, head 5, face 7 (``GROUPS``) -- at ``fps`` frames a second, from the
synthesizer or fitted to a human interpreter's motion capture; the settings
(``PConfig``: window, quality). output: one payload per window of n frames;
the decoder returns the window's n frames. Windows are independent: a lost
payload costs its own frames only.

Coding, per window (``docs/stream.md`` has every bit):

1. rotation: ``c = A (x - mu)``. ``A`` whitens the cuer models' marker metric
   (``G = mean J^T J / 113``, J the Jacobian of the 113 markers against the
   29 parameters, averaged over poses) and then decorrelates (principal
   axes of the whitened parameters), so that one unit of any component moves
   the markers by 1 mm RMS and the components come in decreasing variance
   (``codec/data/stream_p_transform.tsv``, one table per model version;
   ``python -m lab.stream.pmeasure --train`` builds it);
2. time: the orthonormal DCT-II of each component over the window's frames;
3. quantization: one uniform step for every coefficient (``STEP_NUM[quality]
   / 256`` mm; the squared marker error is the squared coefficient error, so
   one step is the rate-distortion optimum), the encoder's rounding with a
   dead zone;
4. entropy coding: per component an "empty" flag, then for each coefficient up
   to the last non-zero one a significance flag (context: the previous
   coefficient's magnitude), magnitude (greater-than-one flag, Exp-Golomb),
   sign and a last flag, each in adaptive contexts per component and frequency
   band, starting from trained probabilities (``stream_p_contexts.tsv``).

The decoder inverts 3-1 in integers (a DCT basis rounded to 2^-15, the step,
the inverse rotation rounded per parameter row), then scales once and adds
the mean in float64: bit-exact on any IEEE-754 machine.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Callable, Sequence

import numpy as np

from ..errors import ModelError, StreamError
from .arith import PROB_MAX, PROB_MIN, BitContext, Decoder, Encoder

GROUPS = (("hand_motion", 5), ("hand_shape", 12), ("head", 5), ("face", 7))
N_PARAMS = sum(n for _, n in GROUPS)
GROUP_OF = np.repeat(np.arange(len(GROUPS)), [n for _, n in GROUPS])
FPS_CODES = (25, 30, 50, 60, 100, 120, 24, 48)
PAYLOAD_FORMAT = 2          #: the P syntax of this module (format 1: key frames and splines)
#: the payload's first field is the model version plus this: format 1 sent 0 and 1 there, so
#: either decoder refuses the other's packets with a message (the packet header's version is
#: the whole stream's)
MODEL_FIELD_OFFSET = 2
MAX_WINDOW_FRAMES = 255
FRAME_MOD = 1 << 8            #: the window's first frame is sent mod 256 (the packet time places it)
N_QUALITY = 64
#: quantizer step of quality q, in 1/256 mm of RMS marker motion: round(256 * 2^((q - 40) / 8))
STEP_NUM = tuple(int(np.floor(256 * 2.0 ** ((q - 40) / 8) + 0.5)) for q in range(N_QUALITY))
STEP_BITS = 8
DCT_BITS = 20               #: the integer DCT basis: round(2^20 * orthonormal DCT-II)
VAL_BITS = 12               #: component values inside the decoder: 1/4096 mm
INV_BITS = 20               #: the inverse rotation's rows: largest entry in [2^20, 2^21)
MAX_COEF = 1 << 18          #: |quantized coefficient| a decoder accepts
MAX_VAL = 1 << 28           #: |component value| (1/4096 mm, about 65 m) a decoder accepts
N_BANDS = 7                 #: frequency bands of the contexts (``band``)
N_MAG_CTX = 12
#: contexts per (component, band): significance after a 0 / 1 / larger coefficient, last,
#: greater than one, greater than two, sign, then the Exp-Golomb prefix of |v| - 3
SIG, LAST, GT1, GT2, SIGN, MAG = 0, 3, 4, 5, 6, 7
CTX_PER_BAND = MAG + N_MAG_CTX
EMPTY_BAND = N_BANDS        #: the (component, N_BANDS) row holds the component's empty flag (slot 0)
DEFAULT_QUALITY = 44
DEFAULT_DEADZONE = 0.34     #: the encoder's rounding offset (0.5 = plain rounding); not part of the format
DEFAULT_LAMBDA = 0.34       #: the encoder's rate-distortion search (``rdo_quantize``); not part of the format


@dataclass(frozen=True)
class PConfig:
    fps: int = 120              #: the synthesizer's and the corpora's rate
    window_frames: int = 96     #: frames per window (packet): 800 ms at 120 Hz
    #: quantizer: step = STEP_NUM[quality] / 256 mm of RMS marker motion (2^(1/8) apart); lower is finer
    quality: int = DEFAULT_QUALITY
    #: 1: the shipped cuer models (codec/data/models/cuer.npz); 0: generic unit-scale parameters (a unit = 10 mm)
    model_version: int = 1
    source: int = 0             #: 0 synthesized, 1 human motion
    #: encoder only: the rate-distortion trade-off of the quantizer's search (squared steps per bit);
    #: 0 = plain dead-zone rounding (``deadzone``)
    rdo_lambda: float = DEFAULT_LAMBDA
    deadzone: float = DEFAULT_DEADZONE  #: encoder only: rounding offset without the search


# --- tables -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Transform:
    """A model version's rotation: ``c = fwd (x - mu)`` (encoder, float); the decoder's
    ``x = mu + (inv_int v) * 2^-(VAL_BITS + shift)`` with v in 1/4096 mm."""
    version: int
    mu: np.ndarray          #: (29,) float64
    fwd: np.ndarray         #: (29, 29) float64, component rows
    inv_int: np.ndarray     #: (29, 29) int64, parameter rows
    shift: np.ndarray       #: (29,) int: row j of inv_int is the inverse's row times 2^shift[j]

    @property
    def scale(self) -> np.ndarray:
        return np.ldexp(1.0, -(VAL_BITS + self.shift.astype(int)))


def _read(name: str) -> list[list[str]]:
    text = resources.files("codec").joinpath(f"data/{name}").read_text("utf-8")
    return [ln.split("\t") for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]


def integer_inverse(inv: np.ndarray, bits: int = INV_BITS) -> tuple[np.ndarray, np.ndarray]:
    """Rows of a float inverse rotation -> (integers below 2^(bits+1), shifts): row j times 2^shift[j]."""
    inv = np.asarray(inv, float)
    out = np.zeros(inv.shape, np.int64)
    sh = np.zeros(len(inv), np.int64)
    for j, row in enumerate(inv):
        big = float(np.abs(row).max())
        s = bits - int(np.floor(np.log2(big))) if big > 0 else 0
        sh[j] = s
        out[j] = np.floor(np.ldexp(row, s) + 0.5).astype(np.int64)
    return out, sh


@lru_cache(maxsize=8)
def transform(model_version: int) -> Transform:
    """The rotation of a model version: 0 is generic unit-scale parameters (a unit = 10 mm),
    others come from ``codec/data/stream_p_transform.tsv``."""
    if model_version == 0:
        inv_int, sh = integer_inverse(np.eye(N_PARAMS) / 10.0)
        return Transform(0, np.zeros(N_PARAMS), np.eye(N_PARAMS) * 10.0, inv_int, sh)
    mu = fwd = inv = sh = None
    fwd_rows: dict[int, list[float]] = {}
    inv_rows: dict[int, list[int]] = {}
    sh_rows: dict[int, int] = {}
    try:
        for f in _read("stream_p_transform.tsv"):
            if int(f[0]) != model_version:
                continue
            if f[1] == "mu":
                mu = np.array([float(v) for v in f[3:]], float)
            elif f[1] == "fwd":
                fwd_rows[int(f[2])] = [float(v) for v in f[3:]]
            elif f[1] == "inv":
                sh_rows[int(f[2])] = int(f[3])
                inv_rows[int(f[2])] = [int(v) for v in f[4:]]
    except (ValueError, IndexError) as e:
        raise ModelError(f"stream_p_transform.tsv is damaged ({e}); reinstall cuecast") from None
    if mu is None:
        raise ModelError(f"stream_p_transform.tsv has no rotation for model version {model_version}; "
                         f"the decoder is older than the stream's model (update cuecast)")
    try:
        fwd = np.array([fwd_rows[c] for c in range(N_PARAMS)], float)
        inv = np.array([inv_rows[j] for j in range(N_PARAMS)], np.int64)
        sh = np.array([sh_rows[j] for j in range(N_PARAMS)], np.int64)
    except KeyError as e:
        raise ModelError(f"stream_p_transform.tsv: model {model_version} lacks row {e}") from None
    if mu.shape != (N_PARAMS,) or fwd.shape != (N_PARAMS, N_PARAMS) or inv.shape != (N_PARAMS, N_PARAMS) \
            or np.abs(inv).max() >= 1 << (INV_BITS + 2) or sh.min() < -40 or sh.max() > 60:
        raise ModelError(f"stream_p_transform.tsv: model {model_version} has a malformed rotation")
    return Transform(model_version, mu, fwd, inv, sh)


@lru_cache(maxsize=1)
def initial_contexts() -> tuple[int, ...]:
    """Trained starting P(1) (1/4096) of every context, flat: ((c * (N_BANDS + 1)) + band) * CTX_PER_BAND + slot."""
    p = [2048] * (N_PARAMS * (N_BANDS + 1) * CTX_PER_BAND)
    try:
        for f in _read("stream_p_contexts.tsv"):
            c, b = int(f[0]), int(f[1])
            vals = [int(v) for v in f[2:]]
            if not (0 <= c < N_PARAMS and 0 <= b <= N_BANDS) or len(vals) != CTX_PER_BAND:
                raise ValueError(f"row {c} {b}")
            base = (c * (N_BANDS + 1) + b) * CTX_PER_BAND
            p[base:base + CTX_PER_BAND] = [min(PROB_MAX, max(PROB_MIN, v)) for v in vals]
    except (ValueError, IndexError) as e:
        raise ModelError(f"stream_p_contexts.tsv is damaged ({e}); reinstall cuecast") from None
    return tuple(p)


def _contexts() -> list[BitContext]:
    new = BitContext.__new__
    out = []
    for p in initial_contexts():        # already clamped: skip the constructor's checks
        c = new(BitContext)
        c.p = p
        out.append(c)
    return out


class _LazyContexts(dict):
    """The contexts of ``_contexts()``, each made when the decoder first reads it (a window reads a
    few hundred of the 4408: a third of the decoder's time was spent making the others)."""
    __slots__ = ()

    def __missing__(self, i: int) -> BitContext:
        c = BitContext.__new__(BitContext)
        c.p = initial_contexts()[i]
        self[i] = c
        return c


def _ctx_base(c: int, b: int) -> int:
    return (c * (N_BANDS + 1) + b) * CTX_PER_BAND


@lru_cache(maxsize=64)
def bands(n: int) -> tuple[int, ...]:
    """Context band of each DCT coefficient k of an n-frame window: 0 for k = 0, then the bit
    length of k * 96 // n (at least 1), at most N_BANDS - 1."""
    out = []
    for k in range(n):
        kk = k * 96 // n
        out.append(0 if k == 0 else min(N_BANDS - 1, max(1, kk.bit_length())))
    return tuple(out)


@lru_cache(maxsize=64)
def dct_basis(n: int) -> np.ndarray:
    """(n, n) int64: B[k, i] = round(2^20 s_k cos(pi (2i + 1) k / 2n)), s_0 = sqrt(1/n), s_k = sqrt(2/n).
    (No entry lies within 3 10^-6 of a rounding tie for n <= 255: every libm gives these integers.)"""
    k = np.arange(n)[:, None]
    i = np.arange(n)[None, :]
    s = np.where(k == 0, np.sqrt(1.0 / n), np.sqrt(2.0 / n))
    v = np.ldexp(s * np.cos(np.pi * (2 * i + 1) * k / (2 * n)), DCT_BITS)
    b = np.floor(v + 0.5).astype(np.int64)
    b.flags.writeable = False
    return b


def step_mm(quality: int) -> float:
    """The quantizer step of a quality, in mm of RMS marker motion (a component unit)."""
    return STEP_NUM[quality] / float(1 << STEP_BITS)


# --- the transform ------------------------------------------------------------------------

def analyse(x: np.ndarray, tf: Transform) -> np.ndarray:
    """Frames (n, 29) -> DCT coefficients (n, 29) of the components, in mm (encoder, float)."""
    c = (np.asarray(x, float) - tf.mu) @ tf.fwd.T
    return (dct_basis(len(c)) / float(1 << DCT_BITS)) @ c


def quantize(coef: np.ndarray, quality: int, deadzone: float = DEFAULT_DEADZONE) -> np.ndarray:
    """Coefficients (mm) -> indices: sign(c) floor(|c| / step + deadzone)."""
    a = np.abs(coef) / step_mm(quality)
    return (np.sign(coef) * np.floor(a + deadzone)).astype(np.int64)


@lru_cache(maxsize=1)
def _bit_costs() -> tuple[list[float], list[float]]:
    """Bits a 0 and a 1 cost in each context at its starting probability (the encoder's rate model)."""
    p = np.asarray(initial_contexts(), float) / 4096.0
    return list(-np.log2(1.0 - p)), list(-np.log2(p))


def _level_bits(c0: list[float], c1: list[float], base: int, a: int) -> float:
    """Bits of magnitude a >= 1 and its sign in the contexts at ``base`` (starting probabilities)."""
    if a == 1:
        return c0[base + GT1] + 1.0
    if a == 2:
        return c1[base + GT1] + c0[base + GT2] + 1.0
    x = a - 2
    n = x.bit_length() - 1
    m = base + MAG
    bits = c1[base + GT1] + c1[base + GT2] + 1.0 + n
    for i in range(n):
        bits += c1[m + min(i, N_MAG_CTX - 1)]
    return bits + c0[m + min(n, N_MAG_CTX - 1)]


def rdo_quantize(coef: np.ndarray, quality: int, lam: float) -> np.ndarray:
    """Coefficients (n, 29) in mm -> the indices minimising (error / step)^2 + lam * bits per
    component (encoder only): a Viterbi search over each coefficient's candidate levels (0, the
    rounded value and the one below) and the last position, the rate from the starting context
    probabilities, the state the significance context (previous magnitude 0, 1, larger)."""
    c0, c1 = _bit_costs()
    n = len(coef)
    bd = bands(n)
    X = np.abs(np.asarray(coef, float)) / step_mm(quality)
    R = np.floor(X + 0.5).astype(np.int64)
    q = np.zeros(X.shape, np.int64)
    inf = float("inf")
    for c in range(X.shape[1]):
        nzr = np.flatnonzero(R[:, c])
        if len(nzr) == 0:
            continue
        x = X[:, c].tolist()
        K = int(nzr[-1]) + 1
        e2 = X[:, c] ** 2
        tail = np.concatenate([np.cumsum(e2[::-1])[::-1], [0.0]]).tolist()
        eb = _ctx_base(c, EMPTY_BAND)
        best, best_k, best_sa = lam * c1[eb] + tail[0], -1, (0, 0)
        V = [0.0, inf, inf]
        back: list[list[tuple[int, int]]] = []
        for k in range(K):
            base = _ctx_base(c, bd[k])
            xk = x[k]
            r = int(R[k, c])
            cands = [r] if r == 0 else ([r, r - 1] if r > 1 else [1])
            lc0 = lam * c0[base + LAST] if k < n - 1 else 0.0
            lc1 = lam * c1[base + LAST] if k < n - 1 else 0.0
            NV = [inf, inf, inf]
            NB: list[tuple[int, int]] = [(0, 0), (0, 0), (0, 0)]
            for s in range(3):
                vs = V[s]
                if vs == inf:
                    continue
                cz = vs + xk * xk + lam * c0[base + SIG + s]
                if cz < NV[0]:
                    NV[0], NB[0] = cz, (s, 0)
                for a in cands:
                    if a == 0:
                        continue
                    cst = vs + (xk - a) ** 2 + lam * (c1[base + SIG + s] + _level_bits(c0, c1, base, a))
                    ns = a if a < 2 else 2
                    if cst + lc0 < NV[ns] and k < n - 1:
                        NV[ns], NB[ns] = cst + lc0, (s, a)
                    ce = cst + lc1 + tail[k + 1] + lam * c0[eb]
                    if ce < best:
                        best, best_k, best_sa = ce, k, (s, a)
            back.append(NB)
            V = NV
        if best_k < 0:
            continue
        k = best_k
        s, a = best_sa
        q[k, c] = a
        while k > 0:
            k -= 1
            s, a = back[k][s]
            q[k, c] = a
    return q * np.sign(coef).astype(np.int64)


def synthesize(q: np.ndarray, quality: int, tf: Transform) -> np.ndarray:
    """Quantized indices (n, 29) -> frames (n, 29): the decoder's integer inverse."""
    q = np.asarray(q, np.int64)
    if np.abs(q).max(initial=0) > MAX_COEF:
        raise StreamError("P packet: coefficient out of range")
    u = dct_basis(len(q)).T @ q                              # 2^-20 steps, |u| < 255 * 2^38 < 2^46
    r = DCT_BITS + STEP_BITS - VAL_BITS
    v = (u * STEP_NUM[quality] + (1 << (r - 1))) >> r        # 1/4096 mm; |u * STEP_NUM| < 2^57
    if np.abs(v).max(initial=0) > MAX_VAL:
        raise StreamError("P packet: parameter out of range")
    p = v @ tf.inv_int.T                                     # |.| < 29 * 2^22 * 2^28 < 2^55
    return p.astype(np.float64) * tf.scale + tf.mu


# --- entropy coding -----------------------------------------------------------------------

def _code_coefficients(e: Encoder, q: np.ndarray, ctx: list[BitContext]) -> None:
    n = len(q)
    bd = bands(n)
    for c in range(q.shape[1]):
        col = q[:, c]
        nz = np.flatnonzero(col)
        e.bit(ctx[_ctx_base(c, EMPTY_BAND)], 1 if len(nz) == 0 else 0)
        if len(nz) == 0:
            continue
        last = int(nz[-1])
        prev = 0
        for k in range(last + 1):
            base = _ctx_base(c, bd[k])
            v = int(col[k])
            a = -v if v < 0 else v
            e.bit(ctx[base + SIG + (prev if prev < 2 else 2)], 1 if a else 0)
            prev = a
            if not a:
                continue
            e.bit(ctx[base + GT1], 1 if a > 1 else 0)
            if a > 1:
                e.bit(ctx[base + GT2], 1 if a > 2 else 0)
                if a > 2:
                    e.uint(a - 3, ctx[base + MAG:base + MAG + N_MAG_CTX])
            e.bit(ctx[base + SIGN], 1 if v < 0 else 0)
            if k < n - 1:
                e.bit(ctx[base + LAST], 1 if k == last else 0)


def _decode_coefficients(d: Decoder, n: int, ctx: list[BitContext]) -> np.ndarray:
    q = np.zeros((n, N_PARAMS), np.int64)
    bd = bands(n)
    for c in range(N_PARAMS):
        if d.bit(ctx[_ctx_base(c, EMPTY_BAND)]):
            continue
        prev = 0
        for k in range(n):
            base = _ctx_base(c, bd[k])
            if not d.bit(ctx[base + SIG + (prev if prev < 2 else 2)]):
                prev = 0
                continue
            a = 1
            if d.bit(ctx[base + GT1]):
                a = 2
                if d.bit(ctx[base + GT2]):
                    a = d.uint([ctx[i] for i in range(base + MAG, base + MAG + N_MAG_CTX)]) + 3
                    if a > MAX_COEF:
                        raise StreamError("P packet: coefficient out of range")
            prev = a
            q[k, c] = -a if d.bit(ctx[base + SIGN]) else a
            if k == n - 1 or d.bit(ctx[base + LAST]):
                break
        if d.overrun > 64:
            raise StreamError("P packet: truncated payload")
    return q


def _check(cfg: PConfig, n: int) -> None:
    if not (1 <= n <= MAX_WINDOW_FRAMES):
        raise StreamError(f"P window of {n} frames: need 1..{MAX_WINDOW_FRAMES}")
    if cfg.fps not in FPS_CODES or not (0 <= cfg.quality < N_QUALITY) \
            or not (0 <= cfg.model_version < 256 - MODEL_FIELD_OFFSET):
        raise StreamError(f"P settings fps={cfg.fps} quality={cfg.quality} model={cfg.model_version} "
                          f"cannot be carried (fps one of {FPS_CODES}, quality 0..{N_QUALITY - 1})")


def _transform_or_stream_error(mv: int) -> Transform:
    try:
        return transform(mv)
    except ModelError as e:
        raise StreamError(str(e)) from None


def encode_indices(q: np.ndarray, cfg: PConfig, frame0: int = 0) -> bytes:
    """Quantized coefficients (n, 29) of one window starting at frame ``frame0`` -> payload."""
    n = len(q)
    _check(cfg, n)
    e = Encoder()
    e.uniform(cfg.model_version + MODEL_FIELD_OFFSET, 256)
    e.uniform(FPS_CODES.index(cfg.fps), len(FPS_CODES))
    e.uniform(cfg.quality, N_QUALITY)
    e.uniform(frame0 % FRAME_MOD, FRAME_MOD)
    e.uniform(n - 1, MAX_WINDOW_FRAMES)
    _code_coefficients(e, q, _contexts())
    return e.finish()


def encode_window(x: np.ndarray, cfg: PConfig, frame0: int = 0) -> bytes:
    """Frames x (n, 29) of one window starting at frame ``frame0`` -> payload."""
    x = np.asarray(x, float)
    if x.ndim != 2 or x.shape[1] != N_PARAMS:
        raise StreamError(f"P window of shape {x.shape}: need frames of {N_PARAMS} parameters")
    _check(cfg, len(x))
    tf = _transform_or_stream_error(cfg.model_version)
    return encode_indices(quantize_window(x, cfg, tf), cfg, frame0)


def quantize_window(x: np.ndarray, cfg: PConfig, tf: Transform | None = None) -> np.ndarray:
    """The encoder's indices (n, 29) for frames x: the rate-distortion search, or dead-zone rounding."""
    coef = analyse(x, tf or _transform_or_stream_error(cfg.model_version))
    if cfg.rdo_lambda > 0:
        return rdo_quantize(coef, cfg.quality, cfg.rdo_lambda)
    return quantize(coef, cfg.quality, cfg.deadzone)


def decode_header(d: Decoder) -> tuple[int, int, int, int, int]:
    mv = d.uniform(256) - MODEL_FIELD_OFFSET
    if mv < 0:
        raise StreamError("P packet of payload format 1 (an older cuecast); this decoder reads format "
                          f"{PAYLOAD_FORMAT}: pack the stream again with this version")
    fps = FPS_CODES[d.uniform(len(FPS_CODES))]
    q = d.uniform(N_QUALITY)
    f0 = d.uniform(FRAME_MOD)
    n = d.uniform(MAX_WINDOW_FRAMES) + 1
    return mv, fps, q, f0, n


def decode_indices(payload: bytes) -> tuple[PConfig, int, np.ndarray]:
    """Payload -> (settings, first frame mod 2^8, quantized coefficients (n, 29))."""
    d = Decoder(bytes(payload))
    mv, fps, quality, f0, n = decode_header(d)
    q = _decode_coefficients(d, n, _LazyContexts())
    return PConfig(fps, n, quality, mv), f0, q


def decode_window(payload: bytes, model_version_expected: int | None = None) -> tuple[PConfig, int, np.ndarray]:
    """Payload -> (settings, first frame mod 2^8, frames (n, 29)); StreamError on anything inconsistent."""
    d = Decoder(bytes(payload))
    mv, fps, quality, f0, n = decode_header(d)
    if model_version_expected is not None and mv != model_version_expected:
        raise StreamError(f"P packet for model version {mv}, this decoder has {model_version_expected}")
    tf = _transform_or_stream_error(mv)
    q = _decode_coefficients(d, n, _LazyContexts())
    return PConfig(fps, n, quality, mv), f0, synthesize(q, quality, tf)


# --- tracks -------------------------------------------------------------------------------

def encode_track(x: np.ndarray, cfg: PConfig, max_payload: int = 255) -> list[tuple[int, bytes]]:
    """A whole track -> [(first frame, payload)]: windows of cfg.window_frames, a window whose
    payload exceeds ``max_payload`` shortened to 3/4 until it fits (the next starts after it)."""
    x = np.asarray(x, float)
    if x.ndim != 2 or x.shape[1] != N_PARAMS:
        raise StreamError(f"a P track has {N_PARAMS} parameters per frame, not shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise StreamError("the P track has NaN or infinite values")
    if not 1 <= cfg.window_frames <= MAX_WINDOW_FRAMES:
        raise StreamError(f"P window of {cfg.window_frames} frames: need 1..{MAX_WINDOW_FRAMES}")
    _check(cfg, cfg.window_frames)
    tf = _transform_or_stream_error(cfg.model_version)
    out: list[tuple[int, bytes]] = []
    a = 0
    while a < len(x):
        n = min(cfg.window_frames, len(x) - a)
        while True:
            pl = encode_indices(quantize_window(x[a:a + n], cfg, tf), cfg, a)
            if len(pl) <= max_payload:
                break
            if n == 1:
                raise StreamError(f"the P frame at {a * 1000 // cfg.fps} ms does not fit a packet even alone; raise "
                                  f"the quality number", at_ms=a * 1000 // cfg.fps)
            n = max(1, n * 3 // 4)
        out.append((a, pl))
        a += n
    return out


def unwrap_frame(f0_field: int, approx_frame: int) -> int:
    d = (f0_field - approx_frame) % FRAME_MOD
    return approx_frame + (d - FRAME_MOD if d >= FRAME_MOD // 2 else d)


def decode_track(windows: Sequence[tuple[int, bytes | None]], n_frames: int | None = None) -> np.ndarray:
    """[(approximate first frame, payload or None)] -> track; frames of lost windows hold the
    last frame decoded (NaN before the first). StreamError (field "P first frame") for a window
    placed before frame 0; the stream's decoder, with every bound, is ``Reassembler.p_track``."""
    parts = []
    for a, pl in windows:
        if pl is None:
            continue
        _, f0, y = decode_window(pl)
        first = unwrap_frame(f0, a)
        if first < 0:
            raise StreamError(f"P window at frame {first}: before the programme's first frame",
                              field="P first frame")
        parts.append((first, y))
    end = max(a + len(y) for a, y in parts) if parts else 0
    return place_windows(parts, n_frames or end)


def place_windows(parts: Sequence[tuple[int, np.ndarray]], n: int) -> np.ndarray:
    """Windows [(first frame >= 0, frames (k, 29))] -> (n, 29) track: each window's frames at its
    place (cut at n), frames no window covers holding the last one before (NaN before the first)."""
    out = np.full((max(0, n), N_PARAMS), np.nan)
    for a, y in parts:
        if 0 <= a < n:
            out[a:a + len(y)] = y[:n - a]
    # hold through lost windows
    held = np.isnan(out[:, 0])
    if held.any() and not held.all():
        idx = np.where(~held, np.arange(len(out)), 0)
        np.maximum.accumulate(idx, out=idx)
        first = int(np.argmax(~held))
        out[first:] = out[idx[first:]]
    return out


def rate_bps(payloads: Sequence[bytes], n_frames: int, fps: int, overhead_bytes: int = 0) -> float:
    return 8.0 * sum(len(p) + overhead_bytes for p in payloads) * fps / max(1, n_frames)


_SL = {name: slice(sum(n for _, n in GROUPS[:i]), sum(n for _, n in GROUPS[:i + 1]))
       for i, (name, _) in enumerate(GROUPS)}


def markers(models, x: np.ndarray) -> np.ndarray:
    """(frames, 29) parameters -> (frames, 113, 3) markers (mm) through the cuer models."""
    x = np.asarray(x, float)
    if hasattr(models, "generate"):
        return np.asarray(models.generate(x), float).reshape(len(x), -1, 3)
    h = np.asarray(models.hand.generate(x[:, _SL["hand_motion"]], x[:, _SL["hand_shape"]]), float)
    f = np.asarray(models.face.generate(x[:, _SL["head"]], x[:, _SL["face"]]), float)
    return np.concatenate([h.reshape(len(x), -1, 3), f.reshape(len(x), -1, 3)], axis=1)


def marker_error_fn(models) -> Callable[[np.ndarray, np.ndarray], float]:
    """The P layer's distortion: mean Euclidean distance (mm) between the markers two parameter
    tracks give through the models, over frames and markers (hand and face together)."""
    def err(ref: np.ndarray, dec: np.ndarray) -> float:
        ok = ~np.isnan(dec).any(axis=1)
        a, b = markers(models, ref[ok]), markers(models, dec[ok])
        return float(np.linalg.norm(a - b, axis=2).mean())
    return err


def parameter_error(ref: np.ndarray, dec: np.ndarray) -> float:
    """Mean absolute parameter error (the default measure while no cuer model is given)."""
    return float(np.nanmean(np.abs(np.asarray(ref) - np.asarray(dec))))


def default_distortion() -> tuple[Callable[[np.ndarray, np.ndarray], float], str]:
    """Mean marker error (mm) through the shipped cuer models, else the parameter error."""
    try:
        from ..cuer import models
        return marker_error_fn(models.load()), "mm"
    except Exception:  # no trained models installed
        return parameter_error, "parameter units"


def measure(ref: np.ndarray, cfg: PConfig, distortion: Callable[[np.ndarray, np.ndarray], float]
            = parameter_error) -> tuple[float, float]:
    """(bit/s of payload + packet overhead, distortion) of coding ``ref`` with ``cfg``, payloads
    limited as the scheduler limits them (a parity row with a MAC tag)."""
    from .packet import OVERHEAD
    from .scheduler import MAX_P_PAYLOAD
    enc = encode_track(ref, cfg, MAX_P_PAYLOAD)
    dec = decode_track(enc, len(ref))
    return rate_bps([p for _, p in enc], len(ref), cfg.fps, OVERHEAD), distortion(ref, dec)
