"""Align a cue's phonemes to the programme's speech.

input:  the programme's audio (``ProgrammeAudio``: 16 kHz mono, its features
        and its voice activity), one cue's text and phonemes (chart symbols,
        from the text front end) and the time window to search (the cue's
        interval widened by ``PRE_MS``/``POST_MS``, never before the previous
        cue's speech);
output: ``Alignment``: each phoneme's start and end in programme ms, the
        speech span found, a match cost and whether it is trusted; or, when
        it is not, ``phonemes`` None and a note saying why (the timing stage
        then falls back to the duration model inside the speech found).

Method: the cue's text is spoken by espeak-ng with reference voices
(``REFERENCE_VOICES``: a male and a female vocal tract, at
``REFERENCE_RATE``, at espeak's native 22 050 Hz) whose phoneme times are
known from its events; the second voice is warped onto the first one's
timeline phoneme by phoneme, and each frame cost takes the closer voice (a
merged cue often has two speakers). Both signals become 20 ms
frames of MFCCs (c1-c12 + deltas over a 40-band mel filterbank, 100-7000 Hz),
normalized per dimension over their speech frames (cepstral mean and
variance normalization: it removes most of a stationary bed and of the
voices' difference). A subsequence DTW then matches the whole reference to a
stretch of the window, with free start and end:

    D[i, j] = min(D[i-1, j-1] + C[i, j],                    diagonal
                  D[i-2, j-1] + C[i-1, j] + C[i, j],        programme twice as fast
                  D[i-1, j-2] + (C[i, j-1] + C[i, j]) / 2,  programme twice as slow
                  D[i-1, j] + C[i, j] + V[i])               reference frame skipped
    then     D[i, j] = min(D[i, j], D[i, j-1] + C[i, j] + H[i])   programme frame held

Every reference frame weighs one cell whatever the local rate (the
asymmetric pattern), so a match is not cheaper for being compressed or
stretched.

i a reference frame, j a programme frame. In the reference's pauses H and
V are nil (a speaker pauses as long as they like between phrases). Inside
reference speech a held frame is an insertion, priced by the programme alone:
``H_GAP`` over a programme pause (the subtitle lost a full stop), ``H_EXTRA``
over programme speech (condensed subtitles: the programme says words the
reference does not), both relative to the median frame cost; a skipped
reference frame costs ``V_SPEECH`` more than its cell. The frame cost C is the Euclidean distance of the
normalized features over their dimension count, plus ``VAD_WEIGHT`` times
the disagreement of reference speech/pause with the programme's voice
activity; in the reference's pauses (espeak's digital silence says nothing
about a bed) the spectral term is a constant, ``PAUSE_COST`` times the
median speech cost. The held step is computed for a whole row at once with a
cumulative minimum, so each reference frame costs a few vector operations.

A reference phoneme's start maps to the programme frame where the path
enters its row; the front end's phonemes are matched to espeak's by symbol
sequence, and those espeak did not say are spread between their neighbours.

The match is trusted when the path's mean cost over speech is below
``MAX_COST_RATIO`` times the median cost of the cells it could have used
(1.0 is chance) and its overall rate is within ``RATE_RANGE`` of the
reference. Every phoneme ends up inside the span of voice activity the path
covers.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Sequence

import numpy as np

from codec import chart
from codec.score import PhonemeTime

from . import speech as espeech
from . import vad as evad

#: reference voices, tried in turn: a male and a female vocal tract (espeak-ng variants)
REFERENCE_VOICES = ("fr", "fr+Annie")
REFERENCE_VOICE = REFERENCE_VOICES[0]
REFERENCE_RATE = 170
FRAME_MS = 20  # the DTW's frame (features every 20 ms, 23 ms windows)
WINDOW_MS = 23.2
RATE = 16000  # the programme's analysis rate

PRE_MS = 700
POST_MS = 700
VAD_WEIGHT = 0.8
#: penalties of the held (H) and skipped (V) steps, in units of frame cost
H_PAUSE = 0.0
#: a held programme frame inside reference speech, relative to the median cost: over a gap, over words
H_GAP, H_EXTRA = 0.3, 0.3
#: a twice-slower or twice-faster step inside reference speech, relative to the median cost
RATE_STEP = 0.5
V_SPEECH, V_PAUSE = 0.6, 0.0
MAX_COST_RATIO = 0.80
#: the spectral cost of a reference pause frame, relative to the median speech frame cost
PAUSE_COST = 0.5
RATE_RANGE = (0.45, 2.2)

N_MELS = 40
N_CEPS = 12
FMIN, FMAX = 100.0, 7000.0


# --- features -----------------------------------------------------------------

@lru_cache(maxsize=8)
def _filterbank(sr: int, nfft: int) -> np.ndarray:
    def mel(f):
        return 2595 * np.log10(1 + f / 700)

    def hz(m):
        return 700 * (10 ** (m / 2595) - 1)
    pts = hz(np.linspace(mel(FMIN), mel(FMAX), N_MELS + 2))
    freqs = np.arange(nfft // 2 + 1) * sr / nfft
    fb = np.zeros((N_MELS, len(freqs)), np.float32)
    for m in range(N_MELS):
        lo, c, hi = pts[m], pts[m + 1], pts[m + 2]
        fb[m] = np.clip(np.minimum((freqs - lo) / (c - lo), (hi - freqs) / (hi - c)), 0, None)
    return fb


@lru_cache(maxsize=2)
def _dct() -> np.ndarray:
    k = np.arange(1, N_CEPS + 1)[:, None]
    n = np.arange(N_MELS)[None, :]
    return (np.cos(np.pi * k * (n + 0.5) / N_MELS) * np.sqrt(2 / N_MELS)).astype(np.float32)


def features(x: np.ndarray, sr: int) -> np.ndarray:
    """MFCC c1..c12 and their deltas, one row per ``FRAME_MS`` (frame k centred at k*FRAME_MS)."""
    import scipy.fft
    x = np.asarray(x, np.float32)
    win = int(round(sr * WINDOW_MS / 1000))
    nfft = 1 << (win - 1).bit_length()
    n_frames = len(x) * 1000 // (sr * FRAME_MS)
    if n_frames == 0:
        return np.zeros((0, 2 * N_CEPS), np.float32)
    xe = np.empty_like(x)  # pre-emphasis
    xe[0] = x[0]
    xe[1:] = x[1:] - 0.97 * x[:-1]
    xp = np.pad(xe, (win // 2, win + sr // 100))
    w = np.hamming(win).astype(np.float32)
    fbT, dctT = _filterbank(sr, nfft).T.copy(), _dct().T.copy()
    out = np.empty((n_frames, N_CEPS), np.float32)
    hop = sr * FRAME_MS // 1000
    exact = (sr * FRAME_MS) % 1000 == 0
    block = 8192
    for b in range(0, n_frames, block):
        nb = min(block, n_frames - b)
        if exact:
            v = np.lib.stride_tricks.sliding_window_view(xp[b * hop:b * hop + (nb - 1) * hop + win], win)[::hop]
        else:
            starts = ((np.arange(b, b + nb) * sr * FRAME_MS) // 1000)[:, None]
            v = xp[starts + np.arange(win)[None, :]]
        spec = scipy.fft.rfft(v * w, nfft, axis=1, workers=1)
        p = spec.real ** 2 + spec.imag ** 2
        out[b:b + nb] = np.log(p @ fbT + 1e-8) @ dctT
    d = np.zeros_like(out)
    if n_frames > 2:
        d[1:-1] = (out[2:] - out[:-2]) * 0.5
    return np.concatenate([out, d], axis=1)


def _normalize(f: np.ndarray, mask: np.ndarray) -> np.ndarray:
    ref = f[mask] if mask.sum() >= 10 else f
    mu = ref.mean(0)
    sd = ref.std(0) + 1e-3
    return (f - mu) / sd


# --- the programme --------------------------------------------------------------

class ProgrammeAudio:
    """The programme's audio as the aligner needs it: 16 kHz, features, voice activity."""

    def __init__(self, samples: np.ndarray, sample_rate: int, vad_backend: str = evad.DEFAULT):
        self.x16 = evad.to_16k(samples, sample_rate)
        self.duration_ms = len(self.x16) * 1000 // RATE
        self.vad = evad.VadResult(evad.detector(vad_backend).probabilities(self.x16), backend=vad_backend)
        det = evad.detector(vad_backend)
        self.vad.segments = evad.segments(self.vad.probs, det.threshold)
        # the detector's 10 ms frames pooled (mean) to the aligner's frames
        k = FRAME_MS // evad.FRAME_MS
        pr = self.vad.probs
        pr = np.pad(pr, (0, (-len(pr)) % k))
        self.vprobs = pr.reshape(-1, k).mean(1) if len(pr) else pr
        self._feat: np.ndarray | None = None
        self._logpost: np.ndarray | None = None

    @property
    def logpost(self) -> np.ndarray:
        """The acoustic model's log posteriors every 10 ms (``encoder.acoustic``), computed once."""
        if self._logpost is None:
            from . import acoustic
            self._logpost = acoustic.model().log_posteriors(acoustic.features(self.x16))
        return self._logpost

    @property
    def feats(self) -> np.ndarray:
        if self._feat is None:
            self._feat = features(self.x16, RATE)
        return self._feat

    def frames(self, start_ms: int, end_ms: int) -> tuple[np.ndarray, np.ndarray]:
        a, b = max(0, start_ms // FRAME_MS), min(len(self.feats), end_ms // FRAME_MS)
        p = self.vprobs[a:b]
        if len(p) < b - a:
            p = np.pad(p, (0, b - a - len(p)))
        return self.feats[a:b], p


# --- the reference ----------------------------------------------------------------

@dataclass
class Reference:
    feats: np.ndarray  # (voices, frames, dims): every voice on the first voice's timeline
    speech: np.ndarray  # bool per frame: inside a phoneme (not an espeak pause)
    phonemes: list[tuple[str, int, int]]  # chart symbols, ms from the reference's start


def _render(text: str, voice: str) -> tuple[np.ndarray, list[tuple[str, int, int]]]:
    sr = espeech.native_rate()
    sp = espeech.synthesize(text, voice=voice, rate=REFERENCE_RATE, sample_rate=sr)
    ph = sp.spoken()
    if not ph:
        return np.zeros((0, 2 * N_CEPS), np.float32), []
    a0, b0 = ph[0][1], ph[-1][2]
    rel = [(s, (a - a0) * 1000 // sr, (b - a0) * 1000 // sr) for s, a, b in ph]
    return features(sp.samples[a0:b0], sr), rel


def _speech_mask(n: int, ph: list[tuple[str, int, int]]) -> np.ndarray:
    sm = np.zeros(n, bool)
    for _, a, b in ph:
        sm[a // FRAME_MS:(b + FRAME_MS - 1) // FRAME_MS] = True
    return sm


@lru_cache(maxsize=256)
def reference(text: str) -> Reference:
    """espeak-ng's renditions of ``text`` with the reference voices, trimmed to the phonemes.

    The voices speak the same phonemes with slightly different durations: each
    is warped onto the first one's timeline, phoneme by phoneme (linear inside
    a phoneme), so that the frame cost can take the closest vocal tract.
    """
    f0, ph0 = _render(text, REFERENCE_VOICES[0])
    if not ph0:
        return Reference(np.zeros((1, 0, 2 * N_CEPS), np.float32), np.zeros(0, bool), [])
    n = len(f0)
    sm = _speech_mask(n, ph0)
    stack = [_normalize(f0, sm)]
    t = (np.arange(n) * FRAME_MS).astype(np.float64)
    src = np.array([p[1] for p in ph0] + [ph0[-1][2]], np.float64)
    for voice in REFERENCE_VOICES[1:]:
        f, ph = _render(text, voice)
        if [p[0] for p in ph] != [p[0] for p in ph0] or len(f) == 0:
            continue
        dst = np.array([p[1] for p in ph] + [ph[-1][2]], np.float64)
        k = np.clip(np.round(np.interp(t, src, dst) / FRAME_MS).astype(np.int64), 0, len(f) - 1)
        stack.append(_normalize(f, _speech_mask(len(f), ph))[k])
    return Reference(np.stack(stack), sm, ph0)


# --- DTW ---------------------------------------------------------------------------

DIAG, SLOW, FAST, SKIP, HOLD, START = range(6)


def subsequence_dtw(C: np.ndarray, G: np.ndarray, vpen: np.ndarray,
                    spen: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Best path matching every row of C (reference) to a stretch of its columns.

    ``G[i, j]`` is the cost of holding row i over column j (a programme frame
    the reference does not have), ``vpen[i]`` the penalty of skipping row i,
    ``spen[i]`` that of a twice-slower or twice-faster step into row i.

    Returns ``entry`` (for each row, the first column the path visits in it)
    and the path's total cost.
    """
    n, m = C.shape
    C = C.astype(np.float64)
    B = np.empty((n, m), np.int8)
    inf = np.inf
    D2 = np.full(m, inf)
    # row 0: start anywhere
    E = C[0].copy()
    B[0] = START
    D1 = _hold(E, G[0], B[0])
    best = np.empty(m)
    cand = np.empty(m)
    for i in range(1, n):
        c = C[i]
        brow = B[i]
        best[0] = inf
        best[1:] = D1[:-1]                       # DIAG
        brow[:] = DIAG
        cand[:2] = inf
        sp = 0.0 if spen is None else spen[i]
        np.add(D1[:-2], 0.5 * (c[1:-1] - c[2:]) + sp, out=cand[2:])   # SLOW: mean of the two cells
        _take(best, cand, brow, SLOW)
        if i >= 2:
            cand[0] = inf
            np.add(D2[:-1], C[i - 1, 1:] + sp, out=cand[1:])  # FAST
            _take(best, cand, brow, FAST)
        np.add(D1, vpen[i], out=cand)            # SKIP
        _take(best, cand, brow, SKIP)
        E = c + best
        D2, D1 = D1, _hold(E, G[i], brow)
    j = int(np.argmin(D1))
    total = float(D1[j])
    entry = np.zeros(n, np.int64)
    i = n - 1
    while True:
        b = B[i, j]
        if b == HOLD:
            j -= 1
            continue
        entry[i] = j
        if b == START:
            break
        if b == DIAG:
            i, j = i - 1, j - 1
        elif b == SLOW:
            entry[i] = j - 1
            i, j = i - 1, j - 2
        elif b == FAST:
            entry[i - 1] = j
            i, j = i - 2, j - 1
        else:  # SKIP
            i = i - 1
        if i < 0:
            break
    return entry, total


def _take(best: np.ndarray, cand: np.ndarray, brow: np.ndarray, code: int) -> None:
    better = cand < best
    brow[better] = code
    np.minimum(best, cand, out=best)


def _hold(E: np.ndarray, G: np.ndarray, Brow: np.ndarray) -> np.ndarray:
    """D[j] = min(E[j], D[j-1] + G[j]) for the whole row (cumulative minimum)."""
    S = np.cumsum(G)
    D = S + np.minimum.accumulate(E - S)
    held = D < E - 1e-9 * (1 + np.abs(E))
    held[0] = False
    Brow[held] = HOLD
    return np.where(held, D, E)


# --- aligning a cue ------------------------------------------------------------------

@dataclass
class Alignment:
    phonemes: list[PhonemeTime] | None
    speech: tuple[int, int] | None  # the voice-active span the cue's speech is in
    cost_ratio: float = 1.0
    note: str = ""
    window: tuple[int, int] = (0, 0)
    detail: dict = field(default_factory=dict)
    #: how far the phonemes can be trusted, 0-1 (the acoustic aligner's; None for DTW)
    confidence: float | None = None
    method: str = "dtw"


def _map_symbols(ours: Sequence[str], ref: Sequence[tuple[str, int, int]]) -> list[tuple[int, int]]:
    """(start, end) in reference ms for each of ``ours``, matched to espeak's phonemes by sequence."""
    n = len(ours)
    out: list[tuple[int, int] | None] = [None] * n
    sm = difflib.SequenceMatcher(None, list(ours), [r[0] for r in ref], autojunk=False)
    for blk in sm.get_matching_blocks():
        for k in range(blk.size):
            out[blk.a + k] = (ref[blk.b + k][1], ref[blk.b + k][2])
    # spread unmatched runs between their matched neighbours
    i = 0
    total = ref[-1][2] if ref else 0
    while i < n:
        if out[i] is not None:
            i += 1
            continue
        j = i
        while j < n and out[j] is None:
            j += 1
        lo = out[i - 1][1] if i > 0 else 0
        hi = out[j][0] if j < n else total
        hi = max(hi, lo)
        k = j - i
        for t in range(k):
            out[i + t] = (lo + (hi - lo) * t // k, lo + (hi - lo) * (t + 1) // k)
        i = j
    return [o for o in out]  # type: ignore[misc]


def _match(ref: Reference, P: np.ndarray, pp: np.ndarray) -> tuple[np.ndarray, float, float]:
    """DTW of a reference against the window's normalized features: (entry, cost ratio, rate)."""
    n = ref.feats.shape[1]
    pn = (P * P).sum(1)[None, :]
    C = None
    for R in ref.feats:  # Euclidean distance / dimension, closest voice
        d2 = (R * R).sum(1)[:, None] + pn - 2 * R @ P.T
        c = np.sqrt(np.maximum(d2, 0) / R.shape[1])
        C = c if C is None else np.minimum(C, c)
    if (~ref.speech).any() and ref.speech.any():
        # espeak's pauses are digital silence: their spectra say nothing about a bed; only
        # the voice activity tells a pause from speech there
        C[~ref.speech] = PAUSE_COST * float(np.median(C[ref.speech]))
    C += VAD_WEIGHT * np.abs(ref.speech[:, None].astype(np.float32) - pp[None, :])
    # held programme frames: in a reference pause, the pause's own cost; inside reference
    # speech, an insertion, priced by what the programme has there: a gap (the subtitle
    # dropped a full stop) or words (the subtitle dropped words)
    med = float(np.median(C[ref.speech])) if ref.speech.any() else 1.0
    ins = np.where(pp < 0.5, H_GAP, H_EXTRA) * med
    G = np.where(ref.speech[:, None], ins[None, :], C + H_PAUSE)
    vpen = np.where(ref.speech, V_SPEECH, V_PAUSE)
    spen = np.where(ref.speech, RATE_STEP * med, 0.0)
    entry, _ = subsequence_dtw(C, G, vpen, spen)
    rows = np.arange(n)
    on = C[rows, entry]
    path_cost = on[ref.speech].mean() if ref.speech.any() else on.mean()
    lo_j, hi_j = int(entry[0]), int(entry[-1]) + 1
    sub = C[:, lo_j:hi_j][ref.speech] if ref.speech.any() else C[:, lo_j:hi_j]
    baseline = float(np.median(sub)) if sub.size else 1.0
    return entry, float(path_cost / max(baseline, 1e-6)), (hi_j - lo_j) / max(1, n)


def align_cue(prog: ProgrammeAudio, text: str, symbols: Sequence[str], start_ms: int, end_ms: int,
              lo_ms: int = 0, hi_ms: int | None = None, groups: Sequence[int] | None = None) -> Alignment:
    """Align one cue (see the module doc). ``groups[k]`` is the breath group of ``symbols[k]``."""
    hi = prog.duration_ms if hi_ms is None else min(hi_ms, prog.duration_ms)
    w0 = max(lo_ms, start_ms - PRE_MS, 0)
    w1 = min(hi, end_ms + POST_MS)
    w0 -= w0 % FRAME_MS
    if not symbols:
        return Alignment(None, None, note="no phonemes", window=(w0, w1))
    segs = prog.vad.speech_in(w0, w1)
    if not segs:
        return Alignment(None, None, note=f"no speech found between {w0} and {w1} ms", window=(w0, w1))
    pf, pp = prog.frames(w0, w1)
    pmask = pp >= evad.detector(prog.vad.backend).threshold
    P = _normalize(pf, pmask)
    ref = reference(text)
    if not ref.phonemes:
        return Alignment(None, (segs[0][0], segs[-1][1]), note="espeak-ng said nothing for the text",
                         window=(w0, w1))
    n = ref.feats.shape[1]
    if len(P) < max(5, n // 3):
        return Alignment(None, (segs[0][0], segs[-1][1]), note="window shorter than the reference speech",
                         window=(w0, w1))
    entry, ratio, rate = _match(ref, P, pp)
    # reference ms -> programme ms through the path (linear inside a frame)
    ent = np.r_[entry, entry[-1] + 1].astype(np.float64)

    def to_prog(r_ms: int) -> int:
        f = min(r_ms / FRAME_MS, n)
        i = int(f)
        j = ent[i] + (f - i) * (ent[min(i + 1, n)] - ent[i]) if i < n else ent[n]
        return w0 + int(round(j * FRAME_MS))

    spans = _map_symbols([chart.normalize(s) for s in symbols], ref.phonemes)
    times = [(to_prog(a), to_prog(b)) for a, b in spans]
    a_ms, b_ms = times[0][0], times[-1][1]
    # the voice-active span that the path covers
    cover = [s for s in segs if s[1] > a_ms and s[0] < b_ms] or \
        [min(segs, key=lambda s: min(abs(s[0] - a_ms), abs(s[1] - b_ms)))]
    span = (cover[0][0], cover[-1][1])
    detail = {"cost_ratio": round(ratio, 3), "rate": round(rate, 3), "frames": [n, len(P)]}
    if ratio > MAX_COST_RATIO:
        return Alignment(None, span, ratio, f"audio match too weak (cost ratio {ratio:.2f} > {MAX_COST_RATIO})",
                         (w0, w1), detail)
    if not (RATE_RANGE[0] <= rate <= RATE_RANGE[1]):
        return Alignment(None, span, ratio, f"matched speech {rate:.2f}x the reference's length",
                         (w0, w1), detail)
    # never outside the speech: clamp into the covered span, keep order and 1 ms minimum
    out: list[PhonemeTime] = []
    prev = span[0]
    g = list(groups) if groups is not None else [0] * len(symbols)
    for k, ((a, b), s) in enumerate(zip(times, symbols)):
        a = min(max(a, prev, span[0]), span[1])
        b = min(max(b, a), span[1])
        out.append(PhonemeTime(chart.normalize(s), a, b, g[k]))
        prev = a
    return Alignment(out, span, ratio, "", (w0, w1), detail)


# --- the acoustic model's forced alignment ----------------------------------------------

#: the methods ``align_cue`` knows: forced alignment on the acoustic model, or DTW on espeak-ng
METHODS = ("acoustic", "dtw")
DEFAULT_METHOD = "acoustic"
#: below this confidence a cue is not trusted (calibrated on held-out voices: docs/timing.md)
MIN_CONFIDENCE = 0.40
#: the acoustic model's onset bias: its state entries come this much after the phoneme's start
ACOUSTIC_OFFSET_MS = 0


def align_cue_acoustic(prog: ProgrammeAudio, symbols: Sequence[str], word_end: Sequence[bool],
                       start_ms: int, end_ms: int, lo_ms: int = 0, hi_ms: int | None = None,
                       groups: Sequence[int] | None = None) -> Alignment:
    """Align one cue by forced alignment on the acoustic model's posteriors (``encoder.acoustic``)."""
    from . import acoustic
    hi = prog.duration_ms if hi_ms is None else min(hi_ms, prog.duration_ms)
    w0 = max(lo_ms, start_ms - PRE_MS, 0)
    w1 = min(hi, end_ms + POST_MS)
    w0 -= w0 % acoustic.FRAME_MS
    if not symbols:
        return Alignment(None, None, note="no phonemes", window=(w0, w1), method="acoustic")
    segs = prog.vad.speech_in(w0, w1)
    if not segs:
        return Alignment(None, None, note=f"no speech found between {w0} and {w1} ms", window=(w0, w1),
                         method="acoustic")
    span = (segs[0][0], segs[-1][1])
    lp = prog.logpost[w0 // acoustic.FRAME_MS:w1 // acoustic.FRAME_MS]
    if len(lp) < 2 * len(symbols) + 2:
        return Alignment(None, span, note="window shorter than the cue's phonemes at 20 ms each",
                         window=(w0, w1), method="acoustic")
    k0 = w0 // acoustic.FRAME_MS
    vp = prog.vad.probs[k0:k0 + len(lp)]
    vp = np.pad(vp, (0, len(lp) - len(vp)))
    fa = acoustic.force_align(lp, [chart.normalize(x) for x in symbols], word_end, vp)
    detail = dict(fa.detail, confidence=round(fa.confidence, 3))
    times = [(w0 + a + ACOUSTIC_OFFSET_MS, w0 + b + ACOUSTIC_OFFSET_MS) for a, b in zip(fa.starts, fa.ends)]
    cover = [s for s in segs if s[1] > times[0][0] and s[0] < times[-1][1]]
    if cover:
        span = (cover[0][0], cover[-1][1])
    if fa.confidence < MIN_CONFIDENCE:
        return Alignment(None, span, 1.0, f"audio match not trusted (confidence {fa.confidence:.2f} < "
                         f"{MIN_CONFIDENCE})", (w0, w1), detail, fa.confidence, "acoustic")
    g = list(groups) if groups is not None else [0] * len(symbols)
    out = [PhonemeTime(chart.normalize(x), a, max(b, a + 1), g[k]) for k, ((a, b), x) in enumerate(zip(times, symbols))]
    return Alignment(out, span, 1.0, "", (w0, w1), detail, fa.confidence, "acoustic")
