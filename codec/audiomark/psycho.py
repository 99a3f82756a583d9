"""Masking models: one that shapes the mark, one (independent) that judges it.

Two models on purpose, so that the quality figure is not measured with the
embedder's own shortcuts:

- :class:`ShapingModel` works on the modem's own MCLT frames (sine window 2N,
  hop N). Bins are grouped into partitions of at most half a Bark; partition
  energies are spread with Schroeder's spreading function; the offset below
  the spread energy follows Johnston (1988), ``O = a (14.5 + z) + (1 - a) 5.5``
  dB, with the tonality ``a`` from a *local* spectral flatness (±1 Bark); a
  threshold may rise by at most ``pre_rise_db`` from one frame to the next
  (little backward masking). It is relative (scales with the signal), so the
  receiver recomputes the same normalisation after any gain.
- :func:`nmr` is a noise-to-mask meter: Hann-windowed FFT at two resolutions
  (1024 and 256 points at 48 kHz, hop a quarter), the 25 critical bands of
  Zwicker, Schroeder spreading between band centres, tonality either by MPEG
  psychoacoustic model 2 (unpredictability of each line from the two previous
  frames; offsets TMN = 18 dB, NMT = 6 dB) or by Johnston (whole-frame
  spectral flatness, SFMmax = -60 dB, offsets 14.5 + z / 5.5 dB), the absolute
  threshold of hearing (Terhardt) with full scale = 96 dB SPL, and no
  temporal-masking credit at all.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


def bark(f: np.ndarray | float) -> np.ndarray:
    """Zwicker & Terhardt's critical-band rate (Bark) of frequency f in Hz."""
    f = np.asarray(f, dtype=np.float64)
    return 13.0 * np.arctan(0.00076 * f) + 3.5 * np.arctan((f / 7500.0) ** 2)


def schroeder_db(dz: np.ndarray) -> np.ndarray:
    """Schroeder's spreading function (dB) at dz = z_maskee - z_masker (Bark)."""
    y = dz + 0.474
    return 15.81 + 7.5 * y - 17.5 * np.sqrt(1.0 + y * y)


def ath_db_spl(f: np.ndarray) -> np.ndarray:
    """Terhardt's absolute threshold of hearing (dB SPL), f in Hz (clamped to 20 Hz..20 kHz)."""
    k = np.clip(np.asarray(f, dtype=np.float64), 20.0, 20000.0) / 1000.0
    return 3.64 * k ** -0.8 - 6.5 * np.exp(-0.6 * (k - 3.3) ** 2) + 1e-3 * k ** 4


# ---------------------------------------------------------------- shaping model

@dataclass(frozen=True)
class _Partitions:
    index: np.ndarray      # partition of each bin
    width: np.ndarray      # bins per partition
    spread: np.ndarray     # (P, P) linear spreading weights, maskee x masker, renormalised
    z: np.ndarray          # Bark of each partition centre
    lo: np.ndarray         # per-bin tonality window [lo, hi)
    hi: np.ndarray


@lru_cache(maxsize=8)
def _partitions(N: int, sample_rate: int, max_width_bark: float = 0.5, n_bins: int | None = None) -> _Partitions:
    K = n_bins or N
    f = (np.arange(K) + 0.5) * sample_rate / (2 * N)
    z = bark(f)
    index = np.zeros(K, dtype=np.int64)
    p, z0 = 0, z[0]
    for k in range(1, K):
        if z[k] - z0 > max_width_bark:
            p += 1
            z0 = z[k]
        index[k] = p
    P = p + 1
    width = np.bincount(index, minlength=P).astype(np.float64)
    zc = np.bincount(index, weights=z, minlength=P) / width
    S = 10.0 ** (schroeder_db(zc[:, None] - zc[None, :]) / 10.0)
    S[S < 1e-6] = 0.0
    # renormalise: a flat spectrum (equal energy per bin) spreads to itself
    flat = S @ width
    S = S * (width / flat)[:, None]
    lo = np.searchsorted(z, z - 1.0)
    hi = np.searchsorted(z, z + 1.0, side="right")
    return _Partitions(index, width, S, zc, lo, np.maximum(hi, lo + 1))


class ShapingModel:
    """The modem's scale and mask, per MCLT bin, from MCLT power frames.

    input: P[t, k] = |X[t, k]|^2 for consecutive frames (hop N), one extra
    frame before and after those wanted.
    output: (S, M) for the inner frames: S, the spread energy per bin smoothed
    over three frames (1/4, 1/2, 1/4) — robust to the mark and to codec noise,
    it is the scale both sides normalise by; M, the masking threshold per bin
    (S lowered by Johnston's tonality offset, rising at most pre_rise_db from
    the previous frame), which only the embedder uses, to weight the mark.
    Both are relative: they scale with the signal.
    """

    def __init__(self, N: int, sample_rate: int, pre_rise_db: float = 6.0, tonal_sfm_db: float = -30.0,
                 next_rise_db: float = 20.0, post_decay_db: float = 3.0,
                 n_bins: int | None = None):
        self.N, self.sample_rate = N, sample_rate
        self.parts = _partitions(N, sample_rate, n_bins=n_bins or N)
        self.pre_rise = 10.0 ** (pre_rise_db / 10.0)
        self.next_rise = 10.0 ** (next_rise_db / 10.0)
        self.post_decay = 10.0 ** (-post_decay_db / 10.0)
        self.tonal_sfm_db = tonal_sfm_db
        self.zb = bark((np.arange(n_bins or N) + 0.5) * sample_rate / (2 * N))

    def spread(self, P: np.ndarray) -> np.ndarray:
        """Spread energy per bin, frame by frame (no time smoothing)."""
        pt = self.parts
        E = _partition_sum(np.asarray(P, dtype=np.float64), pt.index, len(pt.width))
        return ((E @ pt.spread.T) / pt.width)[:, pt.index]

    def scale(self, P: np.ndarray) -> np.ndarray:
        """S for frames 1..T-2 of P (see the class docstring)."""
        C = self.spread(P)
        return 0.25 * C[:-2] + 0.5 * C[1:-1] + 0.25 * C[2:] + 1e-30

    def analyse(self, P: np.ndarray, tonal: bool = True) -> tuple[np.ndarray, np.ndarray]:
        pt = self.parts
        Pn = np.asarray(P, dtype=np.float64) + 1e-30
        C = self.spread(Pn)
        S = 0.25 * C[:-2] + 0.5 * C[1:-1] + 0.25 * C[2:]
        if tonal:
            # local tonality from the flatness over +-1 Bark, per bin (Johnston's offset)
            T = Pn.shape[0]
            cl = np.concatenate([np.zeros((T, 1)), np.cumsum(np.log(Pn), axis=1)], axis=1)
            cp = np.concatenate([np.zeros((T, 1)), np.cumsum(Pn, axis=1)], axis=1)
            n = (pt.hi - pt.lo).astype(np.float64)
            geo = (cl[:, pt.hi] - cl[:, pt.lo]) / n
            ari = np.log((cp[:, pt.hi] - cp[:, pt.lo]) / n)
            sfm_db = 10.0 / np.log(10.0) * (geo - ari)
            a = np.clip(sfm_db / self.tonal_sfm_db, 0.0, 1.0)
            offset_db = a * (14.5 + self.zb) + (1.0 - a) * 5.5
            Mraw = C * 10.0 ** (-offset_db / 10.0)
        else:
            Mraw = C
        # forward masking: a frame is masked by the previous one decaying post_decay dB per frame
        M = np.maximum(Mraw[1:-1], Mraw[:-2] * self.post_decay)
        # limited backward masking: no more than pre_rise above the previous frame's
        M = np.minimum(M, Mraw[:-2] * self.pre_rise)
        # and the mark's window reaches into the next frame: no more than its threshold + pre_rise either
        M = np.minimum(M, Mraw[2:] * self.next_rise)
        return S, M


def _partition_sum(P: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    # index is non-decreasing: reduceat over partition starts
    starts = np.flatnonzero(np.r_[True, index[1:] != index[:-1]])
    return np.add.reduceat(P, starts, axis=1)[:, :n]


# ---------------------------------------------------------------- NMR meter

ZWICKER_EDGES_HZ = (0, 100, 200, 300, 400, 510, 630, 770, 920, 1080, 1270, 1480, 1720, 2000, 2320,
                    2700, 3150, 3700, 4400, 5300, 6400, 7700, 9500, 12000, 15500, 20500)
FULL_SCALE_DB_SPL = 96.0


@dataclass(frozen=True)
class NMRResult:
    nmr_db: np.ndarray            # (frames, bands) for the long blocks
    nmr_short_db: np.ndarray      # (frames, bands) for the short blocks
    masked_share: float           # share of long band-frames with NMR <= 0 dB (host not silent)
    masked_share_short: float
    masked_share_active: float    # same, counting only band-frames where the mark has energy
    worst_db: float               # 99th percentile of NMR over long band-frames with mark energy
    mean_db: float                # energy mean NMR over active band-frames (long)

    def as_dict(self) -> dict:
        return {"masked_share": self.masked_share, "masked_share_short": self.masked_share_short,
                "masked_share_active": self.masked_share_active, "p99_nmr_db": self.worst_db,
                "mean_nmr_db": self.mean_db}


def _frames_fft(x: np.ndarray, nfft: int):
    import scipy.fft
    hop = nfft // 4
    win = _hann(nfft)
    if len(x) < nfft:
        return np.zeros((0, nfft // 2 + 1), complex), win
    fr = np.lib.stride_tricks.sliding_window_view(x, nfft)[::hop]
    return scipy.fft.rfft(fr * win.astype(x.dtype), axis=1), win


@lru_cache(maxsize=8)
def _hann(n: int) -> np.ndarray:
    return np.hanning(n)


@lru_cache(maxsize=8)
def _bands(nfft: int, sr: int):
    """Band of each FFT line (-1 outside), whether a band has lines, the spreading and ATH per band."""
    f = np.fft.rfftfreq(nfft, 1.0 / sr)
    edges = np.array(ZWICKER_EDGES_HZ, dtype=np.float64)
    band = np.searchsorted(edges, f, side="right") - 1
    valid = (band >= 0) & (band < 25) & (f <= min(sr / 2, edges[-1]))
    band = np.where(valid, band, -1)
    B = 25
    has_bins = np.array([np.any(band == b) for b in range(B)])
    zc = bark((edges[:-1] + edges[1:]) / 2)
    S = 10.0 ** (schroeder_db(zc[:, None] - zc[None, :]) / 10.0)
    S = S / S.sum(axis=1, keepdims=True)   # renormalised per maskee (model 2's rnorm)
    # absolute threshold of hearing per band: the sum of its lines' thresholds
    ath = np.zeros(B)
    for b in range(B):
        s_ = band == b
        if s_.any():
            ath[b] = np.sum(10.0 ** ((ath_db_spl(f[s_]) - FULL_SCALE_DB_SPL) / 10.0))
    return f, band, has_bins, S, ath, zc


def _band_sum(P: np.ndarray, band: np.ndarray, B: int = 25) -> np.ndarray:
    """(frames, lines) -> (frames, B): sum over each band's lines (bands are runs of lines)."""
    out = np.zeros((P.shape[0], B), dtype=P.dtype)
    sel = np.flatnonzero(band >= 0)
    if len(sel) == 0:
        return out
    b = band[sel]
    starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
    out[:, b[starts]] = np.add.reduceat(P[:, sel], starts, axis=1)
    return out


def masking_threshold(host: np.ndarray, sr: int, nfft: int, model: str = "model2", fmax: float | None = None):
    """The host's masking threshold per critical band and frame.

    input: mono host, rate, FFT length (Hann window, hop nfft/4).
    output: (T, Eh, live): T (frames, 25) the threshold as band power (a
    full-scale sine peaks at 0 dB in one line), Eh the host's band power,
    live (frames, 25) the band-frames that count (host not silent, band has
    lines). Frame j covers samples [j nfft/4, j nfft/4 + nfft).
    fmax: lines above it are left out (the embedder's shortcut for the bands
    it marks: maskers more than 2 Bark above a band add < 0.1 dB to its
    threshold; the meter never sets it). With it, T is valid only for bands
    well below fmax.
    """
    host = np.asarray(host)
    Xc, win = _frames_fft(host if host.dtype == np.float32 else host.astype(np.float64), nfft)
    f, band, has_bins, S, ath, zc = _bands(nfft, sr)
    if fmax is not None:
        nl = int(np.searchsorted(f, fmax, side="right"))
        Xc, f, band = Xc[:, :nl], f[:nl], band[:nl]
    n = Xc.shape[0]
    B = 25
    if n == 0:
        z = np.zeros((0, B))
        return z, z, z.astype(bool)
    norm = (np.sum(win) / 2.0) ** 2
    Ph = (Xc.real ** 2 + Xc.imag ** 2) / norm
    Eh = _band_sum(Ph, band)
    S = S.astype(Eh.dtype)
    C = Eh @ S.T
    if model == "johnston":
        # Johnston (1988): tonality from the whole-frame flatness up to 16 kHz, O = a(14.5 + z) + (1 - a)5.5
        sel = (f > 50) & (f < min(16000.0, sr / 2))
        lp = np.log(Ph[:, sel] + 1e-20)
        sfm_db = 10.0 / np.log(10.0) * (lp.mean(axis=1) - np.log(Ph[:, sel].mean(axis=1) + 1e-20))
        a = np.clip(sfm_db / -60.0, 0.0, 1.0)[:, None]
        O = a * (14.5 + zc[None, :]) + (1.0 - a) * 5.5
    else:
        # ISO/IEC 11172-3 psychoacoustic model 2: the unpredictability c of each line, predicted
        # from the two previous blocks (half a block and a whole block earlier, as the standard's
        # granules are), energy-weighted and spread like the energy (ct / ecb), then the tonality
        # tb = -0.299 - 0.43 ln(cb) and the offset O = tb TMN + (1 - tb) NMT, TMN = 18 dB, NMT = 6 dB
        r = np.sqrt(Xc.real ** 2 + Xc.imag ** 2)
        e = Xc / np.maximum(r, 1e-30)                 # unit phasors
        k = 2                                   # frames are nfft/4 apart: previous blocks at -2, -4
        c = np.ones_like(r)                     # no history: taken as noise
        rp = np.abs(2 * r[k:-k] - r[:-2 * k])
        pred = rp * e[k:-k] ** 2 * np.conj(e[:-2 * k])   # |r| at 2 r1 - r0, phase 2 phi1 - phi0
        c[2 * k:] = np.abs(Xc[2 * k:] - pred) / (r[2 * k:] + rp + 1e-20)
        ct = _band_sum(Ph * c, band) @ S.T
        cb = ct / (C + 1e-30)
        tb = np.clip(-0.299 - 0.43 * np.log(np.maximum(cb, 1e-6)), 0.0, 1.0)
        O = tb * 18.0 + (1.0 - tb) * 6.0
    T = np.maximum(C * np.exp(O * (-np.log(10.0) / 10.0)), ath[None, :])
    live = (Eh.sum(axis=1) > 1e-12)[:, None] & has_bins[None, :]
    return T, Eh, live


def _meter(host: np.ndarray, mark: np.ndarray, sr: int, nfft: int, model: str = "model2"):
    T, _, live = masking_threshold(host, sr, nfft, model)
    if len(T) == 0:
        return np.zeros((0, 25)), live, live
    Xm, win = _frames_fft(np.asarray(mark, dtype=np.float64), nfft)
    norm = (np.sum(win) / 2.0) ** 2
    _, band, *_ = _bands(nfft, sr)
    Em = _band_sum((Xm.real ** 2 + Xm.imag ** 2) / norm, band)
    nmr = 10.0 * np.log10((Em + 1e-30) / (T + 1e-30))
    active = live & (Em > 1e-14)
    return nmr, live, active


def nmr(host: np.ndarray, mark: np.ndarray, sample_rate: int, model: str = "model2") -> NMRResult:
    """Noise-to-mask ratio of `mark` (marked - original, mono) under the masking of `host`.

    model: "model2" (MPEG psychoacoustic model 2 tonality and offsets) or
    "johnston" (Johnston 1988, whole-frame flatness: much stricter on
    spectra that fall steeply with frequency, which it takes for tonal).
    """
    if model not in ("model2", "johnston"):
        raise ValueError(f"unknown masking model {model!r}")
    host = np.asarray(host, dtype=np.float64)
    mark = np.asarray(mark, dtype=np.float64)
    scale = sample_rate / 48000.0
    long_n = int(2 ** round(np.log2(1024 * scale)))
    short_n = int(2 ** round(np.log2(256 * scale)))
    nl, live_l, act_l = _meter(host, mark, sample_rate, long_n, model)
    ns, live_s, _ = _meter(host, mark, sample_rate, short_n, model)
    share = float(np.mean(nl[live_l] <= 0.0)) if live_l.any() else 1.0
    share_s = float(np.mean(ns[live_s] <= 0.0)) if live_s.any() else 1.0
    share_a = float(np.mean(nl[act_l] <= 0.0)) if act_l.any() else 1.0
    worst = float(np.percentile(nl[act_l], 99)) if act_l.any() else -np.inf
    mean = float(10 * np.log10(np.mean(10 ** (nl[act_l] / 10)))) if act_l.any() else -np.inf
    return NMRResult(nl, ns, share, share_s, share_a, worst, mean)


def segmental_snr(host: np.ndarray, marked: np.ndarray, sample_rate: int, frame_ms: int = 20,
                  silence_dbfs: float = -60.0) -> tuple[float, float]:
    """(mean of per-frame SNR clipped to [-10, 35] dB, median unclipped) over non-silent 20 ms frames."""
    host = np.asarray(host, dtype=np.float64)
    err = np.asarray(marked, dtype=np.float64) - host
    n = sample_rate * frame_ms // 1000
    m = len(host) // n
    if m == 0:
        return float("nan"), float("nan")
    h = (host[:m * n].reshape(m, n) ** 2).mean(axis=1)
    e = (err[:m * n].reshape(m, n) ** 2).mean(axis=1)
    live = h > 10 ** (silence_dbfs / 10)
    if not live.any():
        return float("nan"), float("nan")
    snr = 10 * np.log10(h[live] / (e[live] + 1e-30))
    return float(np.mean(np.clip(snr, -10, 35))), float(np.median(snr))


# ---------------------------------------------------------------- the mark's budget (embedder)

@lru_cache(maxsize=8)
def _overlap(N: int, n: int):
    """How much of a meter block (Hann n, hop n/4) each MCLT hop (sine window 2N, hop N) fills.

    output: (offsets, gamma) for the blocks that overlap a hop: block i starts
    at offsets[i] samples after the hop's window start; gamma[i] is the share
    of that block's budget the hop may take: alpha^-1/2 / sum alpha'^1/2 over
    the hops overlapping the block, where alpha is the block's (Hann^2-weighted)
    share of the hop's window^2 (the alphas of a block sum to 1, so a block's
    mark power stays within its threshold when every hop keeps to its share).
    """
    q = n // 4
    h2 = np.hanning(n) ** 2
    w2 = np.sin(np.pi * (np.arange(2 * N) + 0.5) / (2 * N)) ** 2

    def alpha(o):   # block starting o samples after a hop window's start
        a, b = max(o, 0), min(o + n, 2 * N)
        return 0.0 if b <= a else float(np.dot(h2[a - o:b - o], w2[a:b]) / h2.sum())

    offs = np.arange(-(n // q) + 1, (2 * N) // q) * q
    al = np.array([alpha(int(o)) for o in offs])
    keep = al > 1e-4
    offs, al = offs[keep], al[keep]
    # the hops overlapping the block at offset o sit at offsets o + m N (m integer)
    gam = np.empty_like(al)
    for i, o in enumerate(offs):
        same = np.array([alpha(int(o + m * N)) for m in range(-(n // N) - 3, 4)])
        gam[i] = al[i] ** -0.5 / np.sum(np.sqrt(same[same > 1e-4]))
    return offs, gam


class MarkBudget:
    """The largest mark power per MCLT coefficient that the meter's threshold allows.

    input: the host (mono, the modem's rate) and hops first..first+count-1 of
    the modem's MCLT grid (hop t: window at tN - N).
    output: cap[t, k], the mark energy coefficient k of hop t may carry, so
    that in every block of the meter (model 2, Hann 1024 and 256, hop a
    quarter, 25 critical bands) the mark stays under the host's threshold:
    each band's threshold is shared equally among its FFT lines (a line's
    power is about 6/n of the mark's energy per coefficient, the Hann window's
    equivalent bandwidth), a coefficient takes the smallest allowance of the
    lines within the window's main lobe, and a hop the smallest over the
    blocks it overlaps, weighted by its share of each (see _overlap). Only
    the embedder uses it (the receiver never needs the caps).
    """

    def __init__(self, N: int, sample_rate: int, n_bins: int,
                 blocks: tuple[tuple[int, float], ...] = ((1024, 0.0), (256, 4.0))):
        self.N, self.sample_rate, self.n_bins = N, sample_rate, n_bins
        self.blocks = blocks        # (block length, allowance in dB over the block's share)

    def caps(self, x: np.ndarray, first: int, count: int, model: str = "model2") -> np.ndarray:
        """cap[t - first, k] for hops first..first+count-1 (in chunks of 360 hops)."""
        step = 360
        return np.concatenate([self._caps(x, t, min(step, first + count - t), model)
                               for t in range(first, first + count, step)])

    def _caps(self, x: np.ndarray, first: int, count: int, model: str) -> np.ndarray:
        from scipy.ndimage import minimum_filter1d
        N, sr, K = self.N, self.sample_rate, self.n_bins
        x = np.asarray(x, dtype=np.float64)
        fk = (np.arange(K) + 0.5) * sr / (2 * N)
        out = np.full((count, K), np.inf)
        for n, extra_db in self.blocks:
            q = n // 4
            # blocks from n + q (history of the unpredictability) before the first window to after the last
            a = (first - 1) * N - 2 * n
            b = (first + count) * N + N + n
            seg = np.zeros(b - a, dtype=np.float32)   # single precision: the embedder's budget only
            lo, hi = max(a, 0), min(b, len(x))
            if hi > lo:
                seg[lo - a:hi - a] = x[lo:hi]
            fmax = (K + 0.5) * sr / (2 * N) + 2000.0
            T, _, _ = masking_threshold(seg, sr, n, model, fmax=fmax)
            f, band, *_ = _bands(n, sr)
            nl = int(np.searchsorted(f, fmax, side="right"))
            f, band = f[:nl], band[:nl]
            lines = np.bincount(band[band >= 0], minlength=25).astype(np.float64)
            per_line = np.full((T.shape[0], len(f)), np.inf)
            sel = band >= 0
            per_line[:, sel] = T[:, band[sel]] / (np.maximum(lines[band[sel]], 1) * 6.0 / n)
            per_line = minimum_filter1d(per_line, 5, axis=1, mode="nearest")
            nearest = np.clip(np.round(fk / (sr / n)).astype(np.int64), 0, len(f) - 1)
            cap_j = per_line[:, nearest]                             # (blocks, K)
            # blocks that are not wholly inside the programme are not judged
            pos = a + q * np.arange(T.shape[0])
            cap_j[(pos < 0) | (pos + n > len(x))] = np.inf
            offs, gam = _overlap(N, n)
            # the block at offset o from hop first + t's window start is block 2n/q + t N/q + o/q
            # of the segment (always inside it: the segment reaches n + q before and n after)
            r = N // q
            g = 10 ** (extra_db / 10)
            for o, gm in zip(offs, gam):
                j0 = (2 * n + o) // q
                out = np.minimum(out, cap_j[j0:j0 + r * (count - 1) + 1:r] * (gm * g))
        return out
