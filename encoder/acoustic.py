"""A phonetic acoustic model and forced alignment on it: the aligner for voices it was not built from.

input:  the programme's audio at 16 kHz (``features``), one cue's phonemes (chart symbols, with
        their word boundaries) and a window of the programme to look in;
output: ``ForcedAlignment``: each phoneme's start and end (programme ms), and a confidence figure
        (0-1) from how well the phonemes explain the frames compared with the model's own best
        guess of them.

Features: 40 log mel bands (60-7600 Hz, 25 ms Hann windows, every 10 ms), each band normalized by
its mean and standard deviation over the surrounding 3 s (``NORM_FRAMES``): a speaker's, a room's
and a channel's average spectrum go away, whatever the programme.

Model (``data/acoustic_fr.onnx``, trained by ``lab/acoustic``; ``make models`` rebuilds it): a
time-delay network -- a 1-D convolution over 11 frames, then two 1x1 layers -- giving log
posteriors of the 36 chart phonemes and of non-speech (``SIL``: silence, a music bed, noise) every
10 ms. It was trained on espeak-ng voices other than the test voices, with tempo, pitch, formant
(resampling), reverberation, noise, music and telephone-band augmentation; run with onnxruntime on
one thread.

Forced alignment: a left-to-right HMM over the cue's phonemes, two states per phoneme (20 ms at
least), an optional pause between words (any length: a speaker pauses where the text has no
comma, or between two sentences of a cue), free entry and exit inside the window through a filler
state that costs ``FILLER`` per frame whatever the frame holds (the neighbours' speech), or what
non-speech costs when the frame is silence or a bed (so that the cue's last words are not pushed
to the window's end by a pause that would be cheaper than the filler).
Each state's best entry time is found for all frames at once with a cumulative maximum, so a cue
costs a few vector operations per state.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Sequence

import numpy as np

from codec import chart
from codec.errors import ModelError

RATE = 16000
HOP = 160            # 10 ms
WIN = 400            # 25 ms
NFFT = 512
N_MELS = 40
FMIN, FMAX = 60.0, 7600.0
FRAME_MS = 10
NORM_FRAMES = 301    # +-1.5 s
CONTEXT = 5          # frames each side seen by the first layer
SIL = "_"
#: the model's classes: the chart's phonemes, then non-speech
CLASSES: tuple[str, ...] = tuple(chart.inventory()) + (SIL,)
MODEL = "data/acoustic_fr.onnx"

#: log score per frame of the filler (frames before and after the cue's speech), of a pause
#: between words (on top of its non-speech posterior), and the bonus of staying in a state
FILLER = -3.5
PAUSE_ENTRY = -3.0
#: the voice activity detector's share in the speech / non-speech decision
VAD_SHARE = 0.5
#: scale of the log posteriors in the path score
ACOUSTIC_SCALE = 1.0


# --- features -------------------------------------------------------------------

@lru_cache(maxsize=2)
def _mel() -> np.ndarray:
    def mel(f):
        return 2595 * np.log10(1 + f / 700)

    def hz(m):
        return 700 * (10 ** (m / 2595) - 1)
    pts = hz(np.linspace(mel(FMIN), mel(FMAX), N_MELS + 2))
    freqs = np.arange(NFFT // 2 + 1) * RATE / NFFT
    fb = np.zeros((N_MELS, len(freqs)), np.float32)
    for m in range(N_MELS):
        lo, c, hi = pts[m], pts[m + 1], pts[m + 2]
        fb[m] = np.clip(np.minimum((freqs - lo) / (c - lo), (hi - freqs) / (hi - c)), 0, None)
    return fb.T.copy()


def log_mel(x16: np.ndarray) -> np.ndarray:
    """(frames, N_MELS) log mel energies; frame k is centred at k*10 ms."""
    import scipy.fft
    x = np.asarray(x16, np.float32)
    n = len(x) // HOP
    if n == 0:
        return np.zeros((0, N_MELS), np.float32)
    xp = np.pad(x, (WIN // 2, WIN + HOP))
    w = np.hanning(WIN).astype(np.float32)
    fb = _mel()
    out = np.empty((n, N_MELS), np.float32)
    block = 8192
    for b in range(0, n, block):
        nb = min(block, n - b)
        v = np.lib.stride_tricks.sliding_window_view(xp[b * HOP:b * HOP + (nb - 1) * HOP + WIN], WIN)[::HOP]
        spec = scipy.fft.rfft(v * w, NFFT, axis=1, workers=1)
        p = spec.real ** 2 + spec.imag ** 2
        out[b:b + nb] = np.log(p @ fb + 1e-6)
    return out


def normalize(f: np.ndarray, width: int = NORM_FRAMES) -> np.ndarray:
    """Each band minus its mean, over its standard deviation, in a sliding window of ``width`` frames."""
    n = len(f)
    if n == 0:
        return f
    h = width // 2
    c1 = np.vstack([np.zeros((1, f.shape[1])), np.cumsum(f, 0, dtype=np.float64)])
    c2 = np.vstack([np.zeros((1, f.shape[1])), np.cumsum(f.astype(np.float64) ** 2, 0)])
    lo = np.clip(np.arange(n) - h, 0, n)
    hi = np.clip(np.arange(n) + h + 1, 0, n)
    cnt = (hi - lo)[:, None]
    mu = (c1[hi] - c1[lo]) / cnt
    var = np.maximum((c2[hi] - c2[lo]) / cnt - mu ** 2, 0)
    return ((f - mu) / np.sqrt(var + 0.25)).astype(np.float32)


def features(x16: np.ndarray) -> np.ndarray:
    return normalize(log_mel(x16))


# --- the model ----------------------------------------------------------------------

class Model:
    """The ONNX acoustic model: normalized features -> log posteriors (frames, classes)."""

    def __init__(self, path: str | None = None):
        import onnxruntime as ort
        if path is None:
            ref = resources.files("encoder").joinpath(MODEL)
            if not ref.is_file():
                raise ModelError(f"encoder/{MODEL} is missing: run `make models` to train it")
            path = str(ref)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        try:
            self.sess = ort.InferenceSession(path, sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime's own exception types
            raise ModelError(f"{path}: onnxruntime cannot load the acoustic model ({e})") from None
        self.path = path

    def log_posteriors(self, feats: np.ndarray, block: int = 6000) -> np.ndarray:
        n = len(feats)
        out = np.empty((n, len(CLASSES)), np.float32)
        for b in range(0, n, block):
            lo, hi = max(0, b - CONTEXT), min(n, b + block + CONTEXT)
            x = feats[lo:hi].T[None].astype(np.float32)
            y = self.sess.run(None, {"feats": x})[0][0].T  # (frames, classes)
            out[b:min(n, b + block)] = y[b - lo:b - lo + min(block, n - b)]
        return out


_MODEL: Model | None = None


def model() -> Model:
    """The shipped model (loaded once), or the one ``use_model`` named."""
    global _MODEL
    if _MODEL is None:
        _MODEL = Model()
    return _MODEL


def use_model(path: str | None) -> None:
    """Use another model file (a lab's candidate), or the shipped one again with None."""
    global _MODEL
    _MODEL = Model(path) if path else None


def available() -> bool:
    return _MODEL is not None or resources.files("encoder").joinpath(MODEL).is_file()


# --- forced alignment ---------------------------------------------------------------

@dataclass
class ForcedAlignment:
    starts: list[int]        # each phoneme's start, ms from the window's start
    ends: list[int]
    confidence: float        # 0-1
    detail: dict


def _states(symbols: Sequence[str], word_end: Sequence[bool]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The HMM's states: class per state, the phoneme each belongs to (-1: pause), optional flags."""
    index = {c: k for k, c in enumerate(CLASSES)}
    cls, owner, optional = [], [], []
    for k, s in enumerate(symbols):
        c = index[chart.normalize(s)]
        cls += [c, c]
        owner += [k, k]
        optional += [False, False]
        if word_end[k] and k < len(symbols) - 1:
            cls.append(index[SIL])
            owner.append(-1)
            optional.append(True)
    return np.asarray(cls), np.asarray(owner), np.asarray(optional)


def _best_entry(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Running maximum of A and where it was reached (the latest such index)."""
    run = np.maximum.accumulate(A)
    idx = np.arange(len(A))
    tau = np.maximum.accumulate(np.where(A >= run, idx, 0))
    return run, tau


def emissions(logp: np.ndarray, vad: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame scores of each class and of the filler, from the model and the voice activity.

    Speech or not is decided by the voice activity detector (trained on human speech) together
    with the model's non-speech posterior; which phoneme, by the model's posteriors given speech.
    The filler scores a speech frame as a phoneme of probability ``exp(FILLER)`` would, a
    non-speech frame as non-speech.
    """
    sil = CLASSES.index(SIL)
    lp = logp.astype(np.float64)
    p_sil = np.exp(lp[:, sil])
    p_sp = 1.0 - p_sil if vad is None else VAD_SHARE * vad[:len(lp)] + (1 - VAD_SHARE) * (1.0 - p_sil)
    p_sp = np.clip(p_sp, 0.02, 0.98)
    cond = lp - np.log(np.maximum(1.0 - p_sil, 1e-4))[:, None]
    E = cond + np.log(p_sp)[:, None]
    E[:, sil] = np.log(1.0 - p_sp)
    filler = np.maximum(E[:, sil], np.log(p_sp) + FILLER)
    return ACOUSTIC_SCALE * E, ACOUSTIC_SCALE * filler


def force_align(logp: np.ndarray, symbols: Sequence[str], word_end: Sequence[bool],
                vad: np.ndarray | None = None) -> ForcedAlignment:
    """Viterbi alignment of ``symbols`` (word ends marked) to the window's log posteriors (see the doc).

    D[s, t], the best score of a path in state s at frame t, is cum_s[t] + max over entry frames
    tau <= t of (P_s[tau - 1] - cum_s[tau - 1]), with cum_s the state's cumulative emission and P_s
    the best score of being ready to enter s (leaving a predecessor, or the filler for s = 0).
    """
    T = len(logp)
    cls, owner, optional = _states(symbols, word_end)
    S = len(cls)
    scores, fill = emissions(logp, vad)
    E = scores[:, cls].T  # (S, T)
    fill_before = np.r_[0.0, np.cumsum(fill)]           # fill_before[tau]: frames 0..tau-1
    fill_after = np.r_[np.cumsum(fill[::-1])[::-1], 0.0]  # fill_after[t]: frames t..T-1
    D = np.empty((S, T))
    entry = np.empty((S, T), np.int64)
    pred = np.empty((S, T), np.int64)  # the state the path came from, by entry frame
    for s in range(S):
        cum = np.cumsum(E[s])
        cprev = np.r_[0.0, cum[:-1]]           # cum_s[tau - 1]
        if s == 0:
            ready = fill_before[:T].copy()   # tau filler frames before
            frm = np.full(T, -1)
        else:
            ready = np.r_[-np.inf, D[s - 1][:-1]]
            frm = np.full(T, s - 1)
            if s >= 2 and optional[s - 1]:        # the pause before s may be skipped
                alt = np.r_[-np.inf, D[s - 2][:-1]]
                use = alt > ready
                ready = np.where(use, alt, ready)
                frm = np.where(use, s - 2, frm)
            if optional[s]:
                ready = ready + PAUSE_ENTRY
        run, tau = _best_entry(ready - cprev)
        D[s] = cum + run
        entry[s] = tau
        pred[s] = frm
    total = D[S - 1] + fill_after[1:]
    t_end = int(np.argmax(total))
    a = np.zeros(S, np.int64)
    b = np.zeros(S, np.int64)
    used = np.zeros(S, bool)
    s, t = S - 1, t_end
    while s >= 0 and t >= 0:
        tau = int(entry[s, t])
        a[s], b[s], used[s] = tau, t + 1, True
        s, t = int(pred[s, tau]), tau - 1
    n = len(symbols)
    starts, ends = [0] * n, [0] * n
    for k in range(n):
        st = np.flatnonzero((owner == k) & used)
        starts[k] = int(a[st[0]]) * FRAME_MS
        ends[k] = int(b[st[-1]]) * FRAME_MS
    conf, det = _confidence(logp, cls, owner, used, a, b)
    dur = np.asarray(ends) - np.asarray(starts)
    short = float(np.mean(dur <= 2 * FRAME_MS))
    span = max(FRAME_MS, ends[-1] - starts[0] - int((b - a)[used & optional].sum()) * FRAME_MS)
    det["short"] = round(short, 3)
    det["rate"] = round(1000.0 * n / span, 2)  # phonemes per second of speech
    det["posterior"] = round(conf, 3)
    conf = trust(short, conf)
    det["score"] = round(float(total[t_end]), 2)
    det["pauses"] = int((used & optional).sum())
    return ForcedAlignment(starts, ends, conf, det)


#: a cue whose phonemes are this often at the shortest a path allows (20 ms) has been squeezed
#: into speech it does not match; a path this far from the model's own guesses is not the cue
SHORT_OK, SHORT_BAD = 0.25, 0.60
POSTERIOR_OK = 0.20


def trust(short: float, posterior: float) -> float:
    """The confidence figure, 0-1: the worse of how squeezed the phonemes are and how far they are
    from the model's guesses (calibrated on held-out voices: docs/timing.md)."""
    c_short = (SHORT_BAD - short) / (SHORT_BAD - SHORT_OK)
    return float(np.clip(min(c_short, posterior / POSTERIOR_OK), 0.0, 1.0))


def _confidence(logp, cls, owner, used, a, b) -> tuple[float, dict]:
    """Mean over the cue's phoneme frames of the path's log posterior given speech minus the best
    phoneme's (exp of it: 1 when the path's phonemes are the model's own best guesses)."""
    sil = CLASSES.index(SIL)
    lp = np.delete(logp, sil, axis=1)
    cls = np.where(cls > sil, cls - 1, cls)
    gap, n = 0.0, 0
    for s in np.flatnonzero(used & (owner >= 0)):
        seg = lp[a[s]:b[s]]
        if len(seg):
            gap += float((seg[:, cls[s]] - seg.max(1)).sum())
            n += len(seg)
    g = gap / max(1, n)
    return float(np.exp(g)), {"posterior_gap": round(g, 3), "frames": n}
