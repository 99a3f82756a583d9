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


def _meter(host: np.ndarray, mark: np.ndarray, sr: int, nfft: int, model: str = "model2"):
    hop = nfft // 4
    win = np.hanning(nfft)
    n = max(0, (len(host) - nfft) // hop + 1)
    if n == 0:
        return np.zeros((0, 25)), np.zeros((0, 25), bool), np.zeros((0, 25), bool)
    idx = np.arange(nfft)[None, :] + hop * np.arange(n)[:, None]
    # power spectra scaled so a full-scale sine peaks at 0 dB re full scale
    norm = (np.sum(win) / 2.0) ** 2
    Ph = np.abs(np.fft.rfft(host[idx] * win, axis=1)) ** 2 / norm
    Pm = np.abs(np.fft.rfft(mark[idx] * win, axis=1)) ** 2 / norm
    f = np.fft.rfftfreq(nfft, 1.0 / sr)
    edges = np.array(ZWICKER_EDGES_HZ, dtype=np.float64)
    band = np.searchsorted(edges, f, side="right") - 1
    valid = (band >= 0) & (band < 25) & (f <= min(sr / 2, edges[-1]))
    B = 25
    Eh = np.zeros((n, B))
    Em = np.zeros((n, B))
    for b in range(B):
        sel = valid & (band == b)
        if sel.any():
            Eh[:, b] = Ph[:, sel].sum(axis=1)
            Em[:, b] = Pm[:, sel].sum(axis=1)
    has_bins = np.array([np.any(valid & (band == b)) for b in range(B)])
    zc = bark((edges[:-1] + edges[1:]) / 2)
    S = 10.0 ** (schroeder_db(zc[:, None] - zc[None, :]) / 10.0)
    S = S / S.sum(axis=1, keepdims=True) * 1.0  # renormalised per maskee
    C = Eh @ S.T
    if model == "johnston":
        # Johnston (1988): tonality from the whole-frame flatness up to 16 kHz, O = a(14.5 + z) + (1 - a)5.5
        sel = (f > 50) & (f < min(16000.0, sr / 2))
        lp = np.log(Ph[:, sel] + 1e-20)
        sfm_db = 10.0 / np.log(10.0) * (lp.mean(axis=1) - np.log(Ph[:, sel].mean(axis=1) + 1e-20))
        a = np.clip(sfm_db / -60.0, 0.0, 1.0)[:, None]
        O = a * (14.5 + zc[None, :]) + (1.0 - a) * 5.5
    else:
        # ISO/IEC 11172-3 psychoacoustic model 2 (and the AAC model): unpredictability of each
        # line from the two previous frames, tonality t = -0.299 - 0.43 ln(c), energy-weighted
        # per band; O = t TMN + (1 - t) NMT with TMN = 18 dB, NMT = 6 dB
        Xc = np.fft.rfft(host[idx] * win, axis=1)
        r, ph = np.abs(Xc), np.angle(Xc)
        rp = np.empty_like(r)
        pp = np.empty_like(ph)
        rp[2:] = 2 * r[1:-1] - r[:-2]
        pp[2:] = 2 * ph[1:-1] - ph[:-2]
        rp[:2], pp[:2] = r[:2], ph[:2]
        num = np.abs(r * np.exp(1j * ph) - np.abs(rp) * np.exp(1j * pp))
        c = num / (r + np.abs(rp) + 1e-20)
        tl = np.clip(-0.299 - 0.43 * np.log(np.maximum(c, 1e-6)), 0.0, 1.0)
        tb = np.zeros((n, B))
        for b in range(B):
            sel = valid & (band == b)
            if sel.any():
                tb[:, b] = (Ph[:, sel] * tl[:, sel]).sum(axis=1) / (Ph[:, sel].sum(axis=1) + 1e-30)
        O = tb * 18.0 + (1.0 - tb) * 6.0
    T = C * 10.0 ** (-O / 10.0)
    # absolute threshold of hearing, per band: its minimum over the band's bins, times bins
    ath = np.zeros(B)
    for b in range(B):
        s_ = valid & (band == b)
        if s_.any():
            ath[b] = np.sum(10.0 ** ((ath_db_spl(f[s_]) - FULL_SCALE_DB_SPL) / 10.0))
    T = np.maximum(T, ath[None, :])
    nmr = 10.0 * np.log10((Em + 1e-30) / (T + 1e-30))
    live = (Eh.sum(axis=1) > 1e-12)[:, None] & has_bins[None, :]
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
