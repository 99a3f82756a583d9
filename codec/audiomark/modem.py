"""The audio modem: bytes in frames of its own, hidden in the programme's sound.

Method: spread-transform dither modulation (STDM) on MDCT coefficients of
0.2-4.3 kHz, each normalised by the local spread energy S (a smoothed
masking-model quantity both sides compute, so gain and loudness changes
cancel), with spreading vectors tilted towards low frequencies; the same
mark is added to every channel (a downmix keeps it), computed on the mid
signal at the modem's internal rate (48 kHz; 44.1 kHz programmes are
resampled for analysis and the mark resampled back).

    embed:  mid -> MCLT -> S, mask M -> v = Re(X)/sqrt(S)
            per bit: p = <v_I, u>, q = nearest point of the bit's lattice,
            v += (q - p) a / <a, u> with a = W u (W: 0 in silence, < 1 before onsets)
            mark = IMDCT((v' - v) sqrt(S)) overlap-added, resampled, added to each channel
    detect: mid -> sync search over every sample shift (4 transforms, phase
            rotation and interpolation for the shifts between) and hop phase
            -> candidate frames -> exact transform -> soft bits weighted by the
            sync pilots -> Viterbi -> keyed CRC-32 -> DetectedFrame

Both sides derive every random choice from one key by named streams
(``codec.rng.generator(key, "audiomark/...")``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from fractions import Fraction
from typing import Iterable, Iterator, Sequence

import numpy as np
from scipy.signal import resample_poly

from .. import fec
from ..errors import WatermarkError
from ..rng import DEFAULT_KEY, generator
from . import mdct
from .convcode import conv_decode_soft, conv_encode
from .params import Params
from .psycho import MarkBudget, ShapingModel


@dataclass(frozen=True)
class DetectedFrame:
    start_sample: int        # where the frame begins, in samples of the analysed audio
    payload: bytes
    sync_score: float        # mean soft value along the sync word (1 = perfect, ~0 = unmarked)
    error_estimate: float    # share of raw coded bits that disagreed with the decoded frame
    mode: int = 0            # frame mode (format 2; 0 = format 1's frame, and every beacon)
    speed: float = 1.0       # playback speed the frame was found at (1.0: none; 25/24: film shown at 25 fps)

    def as_dict(self, sample_rate: int) -> dict:
        return {"start_sample": self.start_sample, "time_ms": self.start_sample * 1000 // sample_rate,
                "payload_hex": self.payload.hex(), "bytes": len(self.payload), "beacon": not self.payload,
                "mode": self.mode, "speed": round(self.speed, 6),
                "sync_score": round(self.sync_score, 4), "error_estimate": round(self.error_estimate, 4)}


@dataclass
class CapacityProfile:
    sample_rate: int
    frame_samples: int                 # frame slot length at sample_rate (may be fractional at 44.1 kHz: rounded starts)
    slot_starts: list[int]             # start sample of every slot
    usable: list[bool]                 # can the slot carry a frame
    payload_bytes: int                 # bytes the fullest slot carries (mode 0)
    duration_samples: int
    per_second_bps: list[float] = field(default_factory=list)
    slot_bytes: list[int] = field(default_factory=list)   # bytes each slot carries (0: none; its mode's size)

    def __post_init__(self):
        if not self.slot_bytes:
            self.slot_bytes = [self.payload_bytes if u else 0 for u in self.usable]

    @property
    def mean_bps(self) -> float:
        dur = self.duration_samples / self.sample_rate
        return 8 * sum(self.slot_bytes) / dur if dur > 0 else 0.0

    def stats_bps(self) -> dict:
        """min, median and mean of the per-second capacity (bit/s)."""
        v = np.asarray(self.per_second_bps or [0.0])
        return {"min_bps": round(float(v.min()), 1), "median_bps": round(float(np.median(v)), 1),
                "mean_bps": round(self.mean_bps, 1)}

    def zero_stretches_ms(self) -> list[tuple[int, int]]:
        """(start, end) ms of runs of slots that carry nothing."""
        out, run = [], None
        for s, u in zip(self.slot_starts, self.usable):
            if not u and run is None:
                run = s
            if u and run is not None:
                out.append((run * 1000 // self.sample_rate, s * 1000 // self.sample_rate))
                run = None
        if run is not None:
            out.append((run * 1000 // self.sample_rate, self.duration_samples * 1000 // self.sample_rate))
        return out

    def as_dict(self) -> dict:
        return {"sample_rate": self.sample_rate, "payload_bytes_per_frame": self.payload_bytes,
                "frame_ms": self.frame_samples * 1000 / self.sample_rate, "frames": len(self.usable),
                "usable_frames": int(sum(self.usable)), **self.stats_bps(),
                "per_second_bps": [round(b, 1) for b in self.per_second_bps],
                "zero_stretches_ms": self.zero_stretches_ms(),
                "slots": [{"start_sample": s, "usable": u, "bytes": b}
                          for s, u, b in zip(self.slot_starts, self.usable, self.slot_bytes)]}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class AudioModem:
    """One modem = (sample rate of the programme, key, Params). Settings here, data to the methods."""

    def __init__(self, sample_rate: int = 48000, key: bytes = DEFAULT_KEY, params: Params | None = None):
        self.params = p = params or Params()
        p.check()
        if sample_rate < 32000:
            raise WatermarkError(f"sample rate {sample_rate} Hz: the audio mark needs at least 32 kHz "
                                 f"(resample the programme to 44.1 or 48 kHz)")
        self.sample_rate = int(sample_rate)
        self.key = bytes(key)
        r = Fraction(p.sample_rate, self.sample_rate)
        self._up, self._down = r.numerator, r.denominator
        self.model = ShapingModel(p.hop, p.sample_rate, p.pre_rise_db, tonal_sfm_db=p.tonal_sfm_db,
                                  n_bins=p.analysis_bins)
        self.budget = MarkBudget(p.hop, p.sample_rate, p.bin_lo + p.n_bins)   # caps for the band's bins
        self._caps_memo = None      # (fingerprint, caps) of the last programme: capacity() then embed()
        self._tables()

    # ---------------------------------------------------------------- tables from the key
    def _tables(self) -> None:
        p, key = self.params, self.key
        F, nb, L = p.frame_hops, p.data_bits_per_hop, p.coefs_per_bit
        band = np.arange(p.bin_lo, p.bin_lo + p.n_bins)
        g = generator(key, "audiomark/sync-bins")
        sub = p.n_bins // p.sync_bins
        sync_rel = np.arange(p.sync_bins) * sub + g.integers(0, sub, p.sync_bins)
        self.sync_bins = band[sync_rel]
        data_pool = np.setdiff1d(band, self.sync_bins)
        # spreading vectors tilted towards low frequencies, where codecs and noise leave more of the mark
        tilt = lambda k: ((k + 0.5) * p.sample_rate / (2 * p.hop) / 1000.0) ** (-p.tilt)
        self.sync_u = _unit(generator(key, "audiomark/sync-u").standard_normal(p.sync_bins) * tilt(self.sync_bins))
        self.delta_sync = float(np.sqrt(12 * p.sync_bins * 10 ** (p.sync_strength_db / 10)))
        self.sync_dither = float(generator(key, "audiomark/sync-dither").uniform(0, self.delta_sync))
        self.sync_word = generator(key, "audiomark/sync-word").integers(0, 2, F).astype(np.int8)
        self.sync_sign = 2.0 * self.sync_word - 1.0
        bins = np.empty((F, nb, L), dtype=np.int64)
        for h in range(F):
            perm = generator(key, "audiomark/data-bins", h).permutation(data_pool)
            bins[h] = perm[:nb * L].reshape(nb, L)
        self.data_bins = bins
        k = np.arange(p.analysis_bins)
        tg = tilt(k) ** 2
        self._tilt_gain = tg / tg[band].mean()    # mean mark energy per bin re strength x S
        self.data_u = _unit(generator(key, "audiomark/data-u").standard_normal((F, nb, L)) * tilt(bins))
        self.delta = float(np.sqrt(12 * L * 10 ** (p.strength_db / 10)))
        self.data_dither = generator(key, "audiomark/data-dither").uniform(0, self.delta, (F, nb))
        self.bit_order = generator(key, "audiomark/bit-order").permutation(p.raw_bits)
        self.scramble = generator(key, "audiomark/scramble").integers(0, 2, p.info_bits).astype(np.uint8)
        self.filler = generator(key, "audiomark/filler").integers(0, 2, p.raw_bits - p.coded_bits).astype(np.uint8)
        self._crc_mask = int.from_bytes(generator(key, "audiomark/crc-mask").bytes(4), "little")
        # format 2's other modes: their own scrambling, CRC mask and repetition order (mode 0 is format 1's)
        self._mode_tables = [(self.scramble, self._crc_mask, None)]
        for m in range(1, p.n_modes):
            self._mode_tables.append((
                generator(key, f"audiomark/scramble/m{m}").integers(0, 2, p.mode_info_bits(m)).astype(np.uint8),
                int.from_bytes(generator(key, f"audiomark/crc-mask/m{m}").bytes(4), "little"),
                generator(key, f"audiomark/bit-order/m{m}").permutation(p.raw_bits)))
        self._beacon_sign = 2.0 * self.frame_bits(b"").astype(np.float64) - 1.0

    # ---------------------------------------------------------------- rates
    def _to_internal(self, x: np.ndarray) -> np.ndarray:
        if self._up == self._down:
            return np.asarray(x, dtype=np.float64)
        return resample_poly(np.asarray(x, dtype=np.float64), self._up, self._down)

    def _from_internal(self, x: np.ndarray, n: int) -> np.ndarray:
        if self._up == self._down:
            y = x
        else:
            y = resample_poly(x, self._down, self._up)
        out = np.zeros(n)
        m = min(n, len(y))
        out[:m] = y[:m]
        return out

    def _ext(self, pos48: int) -> int:
        return int(round(pos48 * self._down / self._up))

    @staticmethod
    def _mid(audio: np.ndarray) -> np.ndarray:
        a = np.asarray(audio)
        if a.ndim == 1:
            return a.astype(np.float64)
        if a.ndim != 2 or a.shape[1] < 1:
            raise WatermarkError(f"audio must be (samples, channels); got shape {a.shape}")
        return a.mean(axis=1, dtype=np.float64)

    # ---------------------------------------------------------------- frame bits
    def mode_for(self, n_bytes: int) -> int:
        """The most robust mode that carries n_bytes (beacons, 0 bytes: mode 0, format 1's beacon)."""
        p = self.params
        fits = [m for m in range(p.n_modes) if p.modes[m] >= n_bytes]
        if not fits:
            raise WatermarkError(f"a frame carries at most {p.payload_bytes} bytes; got {n_bytes}")
        return fits[-1] if n_bytes else 0

    def frame_bits(self, payload: bytes, mode: int | None = None) -> np.ndarray:
        """The raw bits of one frame (in slot order); mode: by default the most robust that fits."""
        p = self.params
        m = self.mode_for(len(payload)) if mode is None else mode
        if len(payload) > p.modes[m]:
            raise WatermarkError(f"a mode-{m} frame carries at most {p.modes[m]} bytes; got {len(payload)}")
        scramble, mask, order = self._mode_tables[m]
        body = bytes([len(payload)]) + payload + bytes(p.modes[m] - len(payload))
        crc = (fec.crc32(body) ^ mask).to_bytes(4, "big")
        bits = np.unpackbits(np.frombuffer(body + crc, dtype=np.uint8))[8 - p.mode_len_bits(m):]
        coded = conv_encode(bits ^ scramble)
        raw = np.empty(p.raw_bits, dtype=np.uint8)
        if order is None:                                       # mode 0: format 1's layout
            raw[self.bit_order] = np.concatenate([coded, self.filler])
        else:                                                   # every coded bit repeated, interleaved
            raw[order] = coded[np.arange(p.raw_bits) % len(coded)]
        return raw

    def _frame_decode(self, soft_raw: np.ndarray) -> tuple[bytes | None, float, int]:
        """(payload or None, error estimate, mode): each mode tried in turn, its keyed CRC decides."""
        err = 0.5
        for m in range(self.params.n_modes):
            data, e = self._mode_decode(soft_raw, m)
            if m == 0:
                err = e
            if data is not None:
                return data, e, m
        return None, err, 0

    def _mode_decode(self, soft_raw: np.ndarray, m: int) -> tuple[bytes | None, float]:
        p = self.params
        scramble, mask, order = self._mode_tables[m]
        if order is None:
            coded_soft = soft_raw[self.bit_order][:p.coded_bits]
        else:                                                   # the copies of each coded bit summed
            n = p.mode_coded_bits(m)
            coded_soft = np.bincount(np.arange(p.raw_bits) % n, weights=soft_raw[order], minlength=n)
        info, err = conv_decode_soft(coded_soft)
        lb = p.mode_len_bits(m)
        bits = np.concatenate([np.zeros(8 - lb, np.uint8), info ^ scramble])
        data = np.packbits(bits).tobytes()
        body, crc = data[:-4], int.from_bytes(data[-4:], "big")
        if (fec.crc32(body) ^ mask) != crc:
            return None, err
        n = body[0]
        if n > p.modes[m] or any(body[1 + n:]):
            return None, err
        return bytes(body[1:1 + n]), err

    # ---------------------------------------------------------------- analysis helpers
    def _analyse(self, x48: np.ndarray, first_hop: int, count: int, mask: bool = False, single: bool = False):
        """MCLT and scale S (and mask M if asked) for hops first_hop..first_hop+count-1 (hop t: window at tN - N).

        Only bins below analysis_bins are computed (the scale at the band's top
        takes no measurable energy from above them).
        """
        p = self.params
        X = mdct.mclt(x48, p.hop, first_hop - 1, count + 2, kmax=p.analysis_bins, single=single)
        P = X.real ** 2 + X.imag ** 2
        if mask:
            S, M = self.model.analyse(P, tonal=self.params.mask_mode == "tonal")
            self._last_power = P                  # for format 2's second pass (_settle)
            return X[1:-1], S, M
        return X[1:-1], self.model.scale(P), None

    def _slot_count(self, n48: int) -> int:
        p = self.params
        # slot n uses hops 1 + nF .. (n+1)F, whose last window ends at ((n+1)F + 1) N
        return max(0, (n48 // p.hop - 1) // p.frame_hops)

    def _slot_weights(self, S: np.ndarray, M: np.ndarray) -> np.ndarray:
        """Amplitude weight of the mark per coefficient: 0 in silence, lowered where the mask is low."""
        p = self.params
        floor = 2.0 * 10 ** (p.silence_db / 10)
        if p.mask_mode == "tonal":      # below Johnston's threshold everywhere (costs capacity)
            m = 10 ** ((p.strength_db + p.mask_margin_db) / 10)
            w = np.sqrt(np.clip(M / (m * S * self._tilt_gain[:S.shape[1]]), 0.0, 1.0))
        else:                           # fixed strength re S, lowered only before onsets (pre-echo)
            w = np.sqrt(np.clip(M / S, 0.0, 1.0))
        w[S < floor] = 0.0
        return w

    # ---------------------------------------------------------------- capacity
    def capacity(self, audio: np.ndarray) -> CapacityProfile:
        x48 = self._to_internal(self._mid(audio))
        n = len(np.asarray(audio))
        caps = self._programme_caps(x48) if self.params.mask_mode == "model2" else None
        nbytes = [self._slot_capacity(x48, s, caps)[0] for s in range(self._slot_count(len(x48)))]
        return self._profile(nbytes, n)

    def _profile(self, nbytes: list[int], n: int) -> CapacityProfile:
        p = self.params
        fs = self.sample_rate
        usable = [b > 0 for b in nbytes]
        starts = [self._ext(s * p.frame_samples) for s in range(len(usable))]
        fl = p.frame_samples * self._down / self._up
        secs = int(np.ceil(n / fs)) if n else 0
        bps = np.zeros(secs)
        for s, nb in zip(starts, nbytes):
            if not nb:
                continue
            bits = 8 * nb
            a, b = s / fs, (s + fl) / fs
            for sec in range(int(a), min(secs, int(np.ceil(b)))):
                ov = min(b, sec + 1) - max(a, sec)
                if ov > 0:
                    bps[sec] += bits * ov / (b - a)
        return CapacityProfile(fs, int(round(fl)), starts, usable, p.payload_bytes, n, bps.tolist(), list(nbytes))

    def _slot_capacity(self, x48: np.ndarray, slot: int, caps: np.ndarray | None = None):
        """(bytes the slot carries, its analysis X, S, W, ok_s, ok_d): format 1's rule, or format 2's
        largest mode whose coded bits the host lets the embedder move (``mode_share``)."""
        p = self.params
        if p.frame_format < 2 or p.mask_mode == "model2":
            ok, an = self._slot_usable(x48, slot, caps)
            return (p.payload_bytes if ok else 0), an
        an = self._slot_analysis(x48, slot)
        ok_s, ok_d = an[3], an[4]
        if float(ok_s.mean()) < 0.5:                       # the receiver must find the frame first
            return 0, an
        flat = ok_d.reshape(-1)
        drop = sum(an[6] >= t for t in p.sparse_share)            # sparse hosts: a more robust mode
        for m in range(p.n_modes):
            if self._mode_share(flat, m) >= p.mode_share:
                return p.modes[min(m + drop, p.n_modes - 1)], an
        return 0, an

    def _mode_share(self, flat_ok: np.ndarray, m: int) -> float:
        """Mean over a mode's coded bits of how far their copies together can be moved (at most 1)."""
        p = self.params
        _, _, order = self._mode_tables[m]
        if order is None:
            return float(flat_ok[self.bit_order[:p.coded_bits]].mean())
        n = p.mode_coded_bits(m)
        got = np.bincount(np.arange(p.raw_bits) % n, weights=flat_ok[order], minlength=n)
        return float(np.minimum(got, 1.0).mean())

    def _slot_analysis(self, x48: np.ndarray, slot: int):
        """Format 2's view of a slot: (X, S, W, ok_s, ok_d, P, sparse). W: the pre-echo shaping, 0 in
        silence and in hops whose band power is under ``hop_floor_db`` (the receiver erases those
        bits); P: the MCLT power with a hop either side (for _settle); sparse: the share of the band's
        coefficients where the nominal mark would be louder than the host's own energy (sparse, tonal
        hosts: there a codec keeps little of the mark, and the mark moves the scale S)."""
        p = self.params
        t0 = 1 + slot * p.frame_hops
        X, S, M = self._analyse(x48, t0, p.frame_hops, mask=True)
        P_all = self._last_power
        W = self._slot_weights(S, M)
        P = X.real ** 2 + X.imag ** 2
        W[self.model.spread(P) < 2.0 * 10 ** (p.silence_db / 10)] = 0.0
        W[self._hop_gate(X) < 1.0] = 0.0
        band = slice(p.bin_lo, p.bin_lo + p.n_bins)
        nominal = 10 ** (p.strength_db / 10) * self._tilt_gain[:S.shape[1]] * S
        sparse = float(np.mean((nominal > self._own_energy(P))[:, band]))
        ok_s, ok_d = self._active(W)
        return X, S, W, ok_s, ok_d, P_all, sparse

    def _own_energy(self, P: np.ndarray) -> np.ndarray:
        """Per bin, the host's own (unspread) energy: its partition's mean, smoothed 1/4-1/2-1/4 over hops."""
        from .psycho import _partition_sum
        pt = self.model.parts
        E = (_partition_sum(P, pt.index, len(pt.width)) / pt.width)[:, pt.index]
        Ep = np.concatenate([E[:1], E, E[-1:]])
        return 0.25 * Ep[:-2] + 0.5 * Ep[1:-1] + 0.25 * Ep[2:]

    def _hop_gate(self, X: np.ndarray) -> np.ndarray:
        """Per hop, 1 where the band power is at least hop_floor_db, falling to 0 6 dB under it."""
        p = self.params
        band = slice(p.bin_lo, p.bin_lo + p.n_bins)
        bp = (X[:, band].real ** 2 + X[:, band].imag ** 2).sum(axis=1) / (2 * p.hop) + 1e-30
        return np.clip((10 * np.log10(bp) - p.hop_floor_db + 6.0) / 6.0, 0.0, 1.0)

    def _slot_usable(self, x48: np.ndarray, slot: int, caps: np.ndarray | None = None):
        p = self.params
        t0 = 1 + slot * p.frame_hops
        if p.mask_mode == "model2":
            X, S, _ = self._analyse(x48, t0, p.frame_hops)
            # nothing added to silence: no mark where the hop's own window (not only its smoothed
            # neighbourhood) holds less than the floor
            floor = 2.0 * 10 ** (p.silence_db / 10)
            own = self.model.spread(X.real ** 2 + X.imag ** 2)
            W = ((S >= floor) & (own >= floor)).astype(np.float64)
        else:
            X, S, M = self._analyse(x48, t0, p.frame_hops, mask=True)
            W = self._slot_weights(S, M)
            W[self.model.spread(X.real ** 2 + X.imag ** 2) < 2.0 * 10 ** (p.silence_db / 10)] = 0.0
        if p.mask_mode == "model2":
            # the largest move of each coefficient (normalised units) the meter's threshold allows
            if caps is None:
                caps = self._programme_caps(x48)
            cap = caps[t0:t0 + p.frame_hops] * 10 ** (p.mask_margin_db / 10)
            W = np.where(W > 0, np.sqrt(cap / S), 0.0)
        ok_s, ok_d = self._active(W)
        share = (ok_s.sum() + ok_d.sum()) / (ok_s.size + ok_d.size)
        return bool(share >= p.usable_share and self._loud_enough(X)), (X, S, W, ok_s, ok_d)

    def _programme_caps(self, x48: np.ndarray) -> np.ndarray:
        """MarkBudget caps for every hop of the programme (row t = hop t), computed once per programme."""
        fp = (len(x48), float(np.sum(x48)), float(np.dot(x48, x48)), hash(x48[::331].tobytes()))
        if self._caps_memo is None or self._caps_memo[0] != fp:
            p = self.params
            hops = self._slot_count(len(x48)) * p.frame_hops
            caps = np.zeros((hops + 1, p.analysis_bins))      # nothing above the band
            if hops:
                caps[1:, :p.bin_lo + p.n_bins] = self.budget.caps(x48, 1, hops)
            self._caps_memo = (fp, caps)
        return self._caps_memo[1]

    def _loud_enough(self, X: np.ndarray) -> bool:
        """Is the quietest fifth of the slot (in ~107 ms blocks) at least quiet_db in the band?

        The band power of a hop is sum |X|^2 / 2N (white noise of variance s^2
        gives s^2 n_bins / N). Below this level, noise a broadcast chain adds
        at 30 dB under the programme buries the mark: such slots carry nothing.
        """
        p = self.params
        band = slice(p.bin_lo, p.bin_lo + p.n_bins)
        bp = (X[:, band].real ** 2 + X[:, band].imag ** 2).sum(axis=1) / (2 * p.hop)
        blocks = np.convolve(bp, np.ones(10) / 10, "valid")
        return bool(np.percentile(blocks, 20) >= 10 ** (p.quiet_db / 10))

    def _completeness(self, e: np.ndarray) -> np.ndarray:
        """How far a bit can be moved to its lattice point (1 = all the way) given its active energy e."""
        return np.minimum(1.0, e / self.params.min_active)

    def _capped(self) -> bool:
        """Is W the largest move of each coefficient (caps), each bit water-filled under them?"""
        return self.params.mask_mode == "model2"

    def _active(self, W: np.ndarray, caps: bool | None = None):
        p = self.params
        h = np.arange(p.frame_hops)[:, None, None]
        if self._capped() if caps is None else caps:
            # W is the largest |move| per coefficient: a bit can be moved by at most sum |u| W;
            # the share of hosts whose distance to the lattice (uniform on [0, delta/2]) it covers
            gs = (W[:, self.sync_bins] * np.abs(self.sync_u)).sum(axis=1)
            gd = (W[h, self.data_bins] * np.abs(self.data_u)).sum(axis=2)
            return np.minimum(1.0, 2 * gs / self.delta_sync), np.minimum(1.0, 2 * gd / self.delta)
        ws = W[:, self.sync_bins]                                   # (F, S)
        es = (ws * self.sync_u ** 2).sum(axis=1)
        wd = W[h, self.data_bins]                                   # (F, nb, L)
        ed = (wd * self.data_u ** 2).sum(axis=2)
        return self._completeness(es), self._completeness(ed)

    # ---------------------------------------------------------------- embedding
    def embed(self, audio: np.ndarray, payload: Sequence[bytes] | bytes) -> np.ndarray:
        """Mark `audio` ((n, ch) or (n,) float) with payload: bytes (split over frames) or a list of frames."""
        p = self.params
        if isinstance(payload, (bytes, bytearray)):
            b = bytes(payload)
            chunks = [b[i:i + p.payload_bytes] for i in range(0, len(b), p.payload_bytes)]
        else:
            chunks = [bytes(c) for c in payload]
        x48 = self._to_internal(self._mid(audio))
        caps = self._programme_caps(x48) if p.mask_mode == "model2" else None
        slots = []
        s = 0
        nslots = self._slot_count(len(x48))
        for c in chunks:
            while s < nslots and self._slot_capacity(x48, s, caps)[0] < len(c):
                s += 1
            if s >= nslots:
                raise WatermarkError(
                    f"the audio ({len(np.asarray(audio)) / self.sample_rate:.1f} s) has room for only "
                    f"{len(slots)} of {len(chunks)} frames ({p.payload_bytes} bytes each); "
                    f"give less payload (see `cuecast mark capacity`)")
            slots.append((s, c))
            s += 1
        return self._embed_slots(audio, x48, slots)

    def embed_frames(self, audio: np.ndarray, frames: Sequence[tuple[int, bytes]]) -> np.ndarray:
        """Mark frames at given slot starts (samples of `audio`, as listed by capacity())."""
        p = self.params
        x48 = self._to_internal(self._mid(audio))
        nslots = self._slot_count(len(x48))
        starts = {self._ext(s * p.frame_samples): s for s in range(nslots)}
        slots = []
        for start, data in frames:
            if start not in starts:
                raise WatermarkError(f"sample {start} ({start / self.sample_rate:.3f} s) is not the start of a "
                                     f"frame slot; slots start every {p.frame_samples / p.sample_rate:.2f} s")
            slots.append((starts[start], bytes(data)))
        return self._embed_slots(audio, x48, slots, check=True)

    def with_beacons(self, profile: CapacityProfile, frames: Sequence[tuple[int, bytes]]) -> list[tuple[int, bytes]]:
        """frames plus a beacon (a frame of zero bytes) in every other slot of the profile, for embed_frames.

        A receiver that tunes in locks on the first frame it reads, beacon or data; the detector
        finds a beacon by its known bits even where the slot is too weak for data (it adds nothing
        to silence: a silent slot's beacon is empty).
        """
        used = {s for s, _ in frames}
        return sorted(list(frames) + [(s, b"") for s in profile.slot_starts if s not in used])

    def _embed_slots(self, audio, x48, slots, check: bool = False) -> np.ndarray:
        p = self.params
        N, F = p.hop, p.frame_hops
        mark48 = np.zeros(len(x48))
        caps = self._programme_caps(x48) if p.mask_mode == "model2" and slots else None
        for s, data in slots:
            self.mode_for(len(data))                                # at most payload_bytes
            room, (X, S, W, ok_s, ok_d, *more) = self._slot_capacity(x48, s, caps)
            if check and len(data) > room:
                raise WatermarkError(f"the frame slot at {s * p.frame_samples / p.sample_rate:.2f} s carries "
                                     f"{room} bytes, not {len(data)}: its sound is too quiet or sparse "
                                     f"(see `cuecast mark capacity`)")
            if not W.any():
                continue                                            # silence: nothing to add
            raw = self.frame_bits(data).reshape(F, p.data_bits_per_hop)
            dC = self._modulate(X.real, S, W, raw)
            if more and more[1] >= p.sparse_share[0]:               # sparse hosts: the mark moves S
                dC = self._settle(X.real, W, raw, more[0], dC)
            t0 = 1 + s * F
            a0, y = mdct.imdct_segment(dC, N, start=t0)
            lo, hi = max(a0, 0), min(a0 + len(y), len(x48))
            if hi > lo:
                mark48[lo:hi] += y[lo - a0:hi - a0]
        mark = self._from_internal(mark48, len(np.asarray(audio))) * _sound_gate(self._mid(audio), self.sample_rate)
        a = np.asarray(audio)
        mark = limit_mark(a, mark, self.sample_rate)
        out = a + (mark[:, None] if a.ndim == 2 else mark)          # float64
        np.clip(out, -1.0, 1.0, out=out)
        dt = a.dtype if a.dtype.kind == "f" else np.float32
        return out if out.dtype == dt else out.astype(dt)

    def _settle(self, C, W, raw, P, dC) -> np.ndarray:
        """Format 2: the move again with the scale S the receiver will measure on the marked sound.

        Where the host is sparse the mark's own energy raises S (by up to several dB above sparse
        tones), which scales every projection and moves it off its lattice point: the receiver then
        reads errors in an unattacked slot. S is re-estimated with the mark's power added (an MDCT
        change dC adds about 2 dC^2 to the MCLT power), and the bits moved again, settle_passes times,
        in the coefficients whose S rises by more than settle_db (elsewhere the change is small and
        the second move would only add energy).
        """
        S0 = self.model.scale(P)
        lim = 10 ** (self.params.settle_db / 10)
        for _ in range(self.params.settle_passes):
            P2 = P.copy()
            P2[1:-1] += 2.0 * dC ** 2
            S2 = self.model.scale(P2)
            dC = self._modulate(C, np.where(S2 > lim * S0, S2, S0), W, raw)
        return dC

    def _modulate(self, C, S, W, raw) -> np.ndarray:
        """dC for one frame: input host MDCT C (F, K), scale S, weights W, raw bits (F, nb); output the change."""
        p = self.params
        F = p.frame_hops
        sc = np.sqrt(S)
        dC = np.zeros_like(C)
        h = np.arange(F)[:, None, None]
        bins = self.data_bins
        sb = self.sync_bins
        if self._capped():
            # informed: each bit moved to its lattice point with the least energy that keeps every
            # coefficient within its cap (water-filling along u), or as far as the caps allow
            v = C[:, sb] / sc[:, sb]
            pr = v @ self.sync_u
            d = _quantize(pr, self.sync_word, self.delta_sync, self.sync_dither) - pr
            dC[:, sb] += _move(self.sync_u[None, :], W[:, sb], d) * sc[:, sb]
            v = C[h, bins] / sc[h, bins]
            pr = (v * self.data_u).sum(axis=2)
            d = _quantize(pr, raw, self.delta, self.data_dither) - pr
            np.add.at(dC, (np.broadcast_to(h, bins.shape), bins), _move(self.data_u, W[h, bins], d) * sc[h, bins])
            return dC
        # sync
        v = C[:, sb] / sc[:, sb]
        a = W[:, sb] * self.sync_u
        e = (a * self.sync_u).sum(axis=1)
        pr = v @ self.sync_u
        q = _quantize(pr, self.sync_word, self.delta_sync, self.sync_dither)
        step = (q - pr) / np.maximum(e, p.min_active)
        dC[:, sb] += step[:, None] * a * sc[:, sb]
        # data
        v = C[h, bins] / sc[h, bins]
        a = W[h, bins] * self.data_u
        e = (a * self.data_u).sum(axis=2)
        pr = (v * self.data_u).sum(axis=2)
        q = _quantize(pr, raw, self.delta, self.data_dither)
        step = (q - pr) / np.maximum(e, p.min_active)
        np.add.at(dC, (np.broadcast_to(h, bins.shape), bins), step[:, :, None] * a * sc[h, bins])
        return dC

    # ---------------------------------------------------------------- detection
    def detect(self, audio: np.ndarray) -> list[DetectedFrame]:
        """Every frame found in `audio` ((n, ch) or (n,)), in time order."""
        return list(self.detect_blocks([np.asarray(audio)]))

    def detect_blocks(self, blocks: Iterable[np.ndarray], chunk_frames: int = 8) -> Iterator[DetectedFrame]:
        """Streaming detection: feed blocks of (n, ch) or (n,) samples; frames come out as they complete."""
        p = self.params
        fs_frame = p.frame_samples
        chunk48 = chunk_frames * fs_frame
        margin48 = fs_frame + 4 * p.hop
        # native-rate bookkeeping (chunk boundaries on whole resampling periods)
        per = self._down  # native samples per resampling period
        chunk_nat = (chunk48 * self._down // self._up) // per * per
        chunk48 = chunk_nat * self._up // self._down
        margin_nat = -(-margin48 * self._down // self._up) + 64
        pad_nat = 64 if self._up != self._down else 0
        buf = np.zeros(0)
        base = 0            # native index of buf[0]
        last = None         # (start48_abs, payload) of the last frame emitted
        speed = [1.0]       # the playback speed frames were last found at
        anchor = None       # (start48_abs of the last frame found, slots missed since): the slot grid
        done = False
        it = iter(blocks)
        while not done:
            try:
                b = next(it)
                buf = np.concatenate([buf, self._mid(b)])
            except StopIteration:
                done = True
            while len(buf) >= chunk_nat + margin_nat + pad_nat or (done and len(buf) > pad_nat):
                seg = buf[:chunk_nat + margin_nat + pad_nat]
                full = len(buf) >= chunk_nat + margin_nat + pad_nat
                base48 = base * self._up // self._down
                x48 = self._to_internal(seg)
                limit = chunk48 if full else max(0, len(x48) - fs_frame - 2 * p.hop)
                expect = self._grid(anchor, base48, limit, speed[0]) if p.frame_format >= 2 else []
                got = self._scan_speeds(x48, limit, speed, expect)
                for f, pos48 in got:
                    abs48 = base48 + pos48
                    if last is not None and abs48 - last[0] < fs_frame // 2 and f.payload == last[1]:
                        continue
                    last = (abs48, f.payload)
                    yield replace(f, start_sample=self._ext(abs48))
                anchor = self._regrid(anchor, got, base48, limit, speed[0])
                if not full:
                    buf = np.zeros(0)
                    break
                buf = buf[chunk_nat:]
                base += chunk_nat

    def _grid(self, anchor, base48: int, limit: int, speed: float) -> list[int]:
        """Starts (chunk samples) of the slots after the last frame found, within [0, limit)."""
        if anchor is None or anchor[1] >= self.params.track_slots:
            return []
        period = self.params.frame_samples / speed
        k0 = int(np.ceil((base48 - anchor[0]) / period))
        out = []
        for k in range(max(1, k0), k0 + int(limit / period) + 2):
            e = int(round(anchor[0] + k * period)) - base48
            if 0 <= e < limit:
                out.append(e)
        return out

    def _regrid(self, anchor, got, base48: int, limit: int, speed: float):
        """The grid after a chunk: anchored on its last frame, or one more chunk of slots missed."""
        if got:
            return (base48 + max(pos for _, pos in got), 0)
        if anchor is None:
            return None
        return (anchor[0], anchor[1] + int(limit * speed / self.params.frame_samples))

    def _scan_speeds(self, x48: np.ndarray, limit: int, speed: list[float],
                     expect: Sequence[int] = ()) -> list[tuple[DetectedFrame, int]]:
        """The frames of one chunk at the speed they were last found at; where that finds none, at the
        other speeds of ``params.speeds`` in turn (the first that finds frames is kept): a programme
        played faster (25/24: film shown at 25 fps) is read without side information. Positions are in
        the chunk's own samples (at 48 kHz)."""
        order = [speed[0]] + [a for a in self.params.speeds if a != speed[0]]
        for a in order:
            found = list(self._scan_at_speed(x48, limit, a, expect if a == speed[0] else ()))
            if found:
                speed[0] = a
                return found
        return []

    def _scan_at_speed(self, x48: np.ndarray, limit: int, a: float,
                       expect: Sequence[int] = ()) -> Iterator[tuple[DetectedFrame, int]]:
        if a == 1.0:
            yield from self._scan(x48, limit, expect)
            return
        r = Fraction(a).limit_denominator(1000)
        xa = resample_poly(x48, r.numerator, r.denominator)      # the programme's own time again
        for f, pos in self._scan(xa, int(limit * a), [int(round(e * a)) for e in expect]):
            yield replace(f, speed=float(a)), int(round(pos / a))

    def sync_scores(self, x48: np.ndarray, limit: int) -> np.ndarray:
        """S[shift, j]: normalised sync score of a frame starting at sample shift + j*N, for starts < limit."""
        p = self.params
        N, F, G = p.hop, p.frame_hops, p.coarse_step
        J = -(-limit // N)            # hop phases to test
        if J <= 0:
            return np.zeros((N, 0))
        H = J + F - 1                 # hops needed
        sb = self.sync_bins
        kk = sb + 0.5
        floor = 2.0 * 10 ** (p.silence_db / 10)
        A = np.empty((N, H), dtype=np.float32)
        if p.frame_format >= 2:
            self._sync_soft_linear(x48, H, A)
        else:
            self._sync_soft_linear(x48, H, A)
        # correlate along hops with the sync word (FFT along the hop axis)
        import scipy.fft
        L = scipy.fft.next_fast_len(H + F)
        R = scipy.fft.irfft(scipy.fft.rfft(A, L, axis=1) * np.conj(scipy.fft.rfft(self.sync_sign, L)), L, axis=1)
        return R[:, :J] / F

    def _shift_rotations(self):
        """For the shifts d = 0..G-1 between two analysis passes G samples apart: the sync bins'
        centres kk, the weight of the later pass (d / G), and the phase turns that carry each pass to
        shift d (from the pass before, and back from the pass after)."""
        p = self.params
        N, G = p.hop, p.coarse_step
        kk = self.sync_bins + 0.5
        d = np.arange(G)
        al = (d / G).astype(np.float32)[:, None, None]
        rot0 = np.exp(1j * np.pi * d[:, None] * kk[None, :] / N).astype(np.complex64)[:, None, :]
        rot1 = np.exp(1j * np.pi * (d[:, None] - G) * kk[None, :] / N).astype(np.complex64)[:, None, :]
        return kk, al, rot0, rot1

    def _sync_soft_linear(self, x48: np.ndarray, H: int, A: np.ndarray) -> None:
        """A[shift, hop] = soft sync bit (format 1): passes every G samples, the shifts between them from
        both neighbours phase-rotated and weighted by distance (errors cancel to first order)."""
        p = self.params
        N, G, sb = p.hop, p.coarse_step, self.sync_bins
        kk, al, rot0, rot1 = self._shift_rotations()
        passes = []
        for s0 in range(0, N, G):
            X, S, _ = self._analyse_at(x48, s0, H + 1, single=True)
            passes.append(X[:, sb] / np.sqrt(S[:, sb]).astype(np.float32))
        passes.append(passes[0][1:])                 # the pass at N is pass 0 one hop later
        for i in range(N // G):
            a0, a1 = passes[i][:H], passes[i + 1][:H]
            V = ((1 - al) * (a0[None] * rot0) + al * (a1[None] * rot1)).real      # (G, H, S)
            A[i * G:(i + 1) * G] = _soft(V @ self.sync_u, self.delta_sync, self.sync_dither)

    def _sync_soft_weighted(self, x48: np.ndarray, H: int, A: np.ndarray, floor: float) -> None:
        """As _sync_soft_linear (format 2), each soft value weighted by how well its shift can be told
        from the two passes around it.

        The phase rule holds for steady sound; a sparse host whose sync bins hold only short
        transients (a hi-hat over pure tones) changes between passes in a way no rotation follows,
        and there the interpolated projections are off by more than the mark (systematically: the
        score at the right shift fell to 0 on such hosts). Where the two passes disagree (pass i+1
        against pass i turned by the bins' centre frequencies, relative to their energy), the
        soft value is weighted down; the exact decoding of a candidate is unchanged. Silent sync
        coefficients are weighted out too (they say nothing).
        """
        p = self.params
        N, G, sb = p.hop, p.coarse_step, self.sync_bins
        kk, al, rot0, rot1 = self._shift_rotations()
        turn = np.exp(1j * np.pi * G * kk / N).astype(np.complex64)
        u2 = (self.sync_u ** 2).astype(np.float32)
        passes, alive = [], []
        for s0 in range(0, N, G):
            X, S, _ = self._analyse_at(x48, s0, H + 1, single=True)
            passes.append(X[:, sb] / np.sqrt(S[:, sb]).astype(np.float32))
            alive.append(np.minimum(1.0, ((S[:, sb] >= floor) @ self.sync_u ** 2) / p.min_active).astype(np.float32))
        passes.append(passes[0][1:])
        alive.append(alive[0][1:])
        for i in range(N // G):
            a0, a1 = passes[i][:H], passes[i + 1][:H]
            V = ((1 - al) * (a0[None] * rot0) + al * (a1[None] * rot1)).real      # (G, H, S)
            c = np.abs(a1 - a0 * turn) ** 2 / (np.abs(a0) ** 2 + np.abs(a1) ** 2 + 1e-12)
            w = np.clip(1.0 - c, 0.0, 1.0) @ u2                                    # (H,)
            A[i * G:(i + 1) * G] = _soft(V @ self.sync_u, self.delta_sync, self.sync_dither) * \
                (w * np.minimum(alive[i][:H], alive[i + 1][:H]))[None, :]

    def _analyse_at(self, x48: np.ndarray, s: int, count: int, single: bool = False):
        """Like _analyse for hops whose windows start at s + j*N, j = 0..count-1 (x read as 0 outside)."""
        N = self.params.hop
        if s >= N:
            seg = x48[s - N:]
        else:
            seg = np.concatenate([np.zeros(N - s), x48])
        # window of hop j starts at seg index N + j*N  -> mdct frame index t = j + 2 (t window at tN - N)
        return self._analyse(seg, 2, count, single=single)

    def _scan(self, x48: np.ndarray, limit: int, expect: Sequence[int] = ()) -> Iterator[tuple[DetectedFrame, int]]:
        """Frames starting before ``limit``: the sync search's peaks decoded, then (format 2) the
        ``expect``ed starts where nothing was found near them decoded exactly (the slot grid of the
        frames found so far: a frame the search misses, on a sparse or tonal host, is still read)."""
        p = self.params
        found = [(f.start_sample, f) for f in self._search(x48, limit)]
        half = p.frame_samples // 4
        if p.frame_format >= 2:                   # and the grid of the frames found here, both ways
            fs = p.frame_samples
            expect = sorted(set(expect) | {q + k * fs for q, _ in found for k in range(-(q // fs), (limit - q) // fs + 1)})
        for e in expect:
            if 0 <= e < limit and e + p.frame_samples + p.hop <= len(x48) and \
                    not any(abs(e - q) < half for q, _ in found):
                f = self._decode_at(x48, e, exact=True)
                if f is not None:
                    found.append((f.start_sample, f))
        for q, f in sorted(found, key=lambda t: t[0]):
            yield f, q

    def _search(self, x48: np.ndarray, limit: int) -> Iterator[DetectedFrame]:
        p = self.params
        N, F = p.hop, p.frame_hops
        if limit <= 0 or len(x48) < p.frame_samples + 2 * N:
            return
        S = self.sync_scores(x48, limit)
        J = S.shape[1]
        cand = np.argwhere(S > p.sync_threshold)
        if len(cand) == 0:
            return
        pos = cand[:, 0] + cand[:, 1] * N
        val = S[cand[:, 0], cand[:, 1]]
        order = np.argsort(-val)
        taken: list[int] = []
        for i in order:
            ps = int(pos[i])
            if ps >= limit or ps + p.frame_samples + N > len(x48):
                continue
            if any(abs(ps - t) < p.frame_samples // 2 for t in taken):
                continue
            taken.append(ps)
        for ps in sorted(taken):
            f = self._decode_at(x48, ps)
            if f is not None:
                yield f

    def _decode_at(self, x48: np.ndarray, pos: int, exact: bool = False) -> DetectedFrame | None:
        """The frame whose sync peak is at pos: the shifts pos-1, pos, pos+1 (format 2: up to pos+-2)
        are decoded in order of their sync score until one passes its CRC; failing that, the best is
        taken for a beacon if its raw bits agree with the beacon's."""
        p = self.params
        reach = 2 if p.frame_format >= 2 else 1
        tries = []
        for q in range(pos - reach, pos + reach + 1):
            if q < 0:
                continue
            X, S, _ = self._analyse_at(x48, q, p.frame_hops)
            v = X.real / np.sqrt(S)
            gs, gd = self._rx_reliability(X, S)
            a = _soft(v[:, self.sync_bins] @ self.sync_u, self.delta_sync, self.sync_dither) * gs
            tries.append((float(a @ self.sync_sign) / p.frame_hops, q, v, a, gd))
        tries.sort(key=lambda t: -t[0])
        if not tries or tries[0][0] < p.sync_threshold or (exact and tries[0][0] < p.track_threshold):
            return None
        # format 1 decodes the best shift only; format 2 the three best (a smeared peak after a codec)
        for score, q, v, a, gd in tries[:3 if p.frame_format >= 2 else 1]:
            if score < p.sync_threshold:
                break
            data, err, mode, raw_soft = self._decode_shift(v, a, gd)
            if data is not None:
                return DetectedFrame(q, data, score, err, mode)
            if (score, q) == tries[0][:2]:
                best_raw = raw_soft
        # a beacon is a frame whose every raw bit is known: all 540 of them act as a long sync word
        # (unmarked audio: mean ~0, sd 0.025), so it is found where the code would fail
        agree = best_raw * self._beacon_sign
        if float(agree.mean()) < p.beacon_threshold:
            return None
        return DetectedFrame(tries[0][1], b"", tries[0][0], float(np.mean(agree < 0)))

    def _decode_shift(self, v: np.ndarray, a: np.ndarray, gd):
        """(payload or None, error estimate, mode, raw soft bits) of the frame at one shift."""
        p = self.params
        h = np.arange(p.frame_hops)[:, None, None]
        pr = (v[h, self.data_bins] * self.data_u).sum(axis=2)
        soft = _soft(pr, self.delta, self.data_dither) * gd
        # the sync bits are pilots: how right they are around a hop says how far to trust its data
        a = a * self.sync_sign
        k = p.pilot_hops
        r = np.convolve(np.r_[a[k - 1::-1], a, a[:-k - 1:-1]], np.ones(2 * k + 1) / (2 * k + 1), "valid")
        raw_soft = soft.reshape(-1)
        data, err, mode = self._frame_decode((soft * np.clip(r, 0.05, 1.0)[:, None]).reshape(-1))
        return data, err, mode, raw_soft

    def _rx_reliability(self, X: np.ndarray, S: np.ndarray):
        """Format 2: how much each sync bit (F,) and data bit (F, nb) of a frame can say, from what the
        receiver hears: 0 in hops under the band floor and in silent coefficients (the embedder put
        nothing there), so that they are erasures for the code, not errors. Format 1: all ones."""
        p = self.params
        if p.frame_format < 2:
            return 1.0, 1.0
        floor = 2.0 * 10 ** (p.silence_db / 10)
        live = (S >= floor) & (self.model.spread(X.real ** 2 + X.imag ** 2) >= floor)
        g = self._hop_gate(X)
        es, ed = self._active(live.astype(np.float64), caps=False)
        return g * es, g[:, None] * ed


#: the largest sample value a 16-bit programme holds (32767 / 32768): the mark never pushes a sample past it
FULL_SCALE = 32767 / 32768


def limit_mark(host: np.ndarray, mark: np.ndarray, sample_rate: int, gains: np.ndarray | None = None,
               edge_ms: float = 2.0) -> np.ndarray:
    """The mark (n,) lowered, smoothly, wherever host + mark (x gains, per channel) would pass full scale.

    No sample of host + mark is then beyond FULL_SCALE unless the host's own is (and there the mark
    does not push it further): the mark adds no clipping. The gain is a running minimum over
    +-edge_ms, smoothed by a raised cosine of the same width, so it never exceeds what each sample
    needs and changes without clicks.
    """
    h = np.asarray(host, dtype=np.float64)
    h = h[:, None] if h.ndim == 1 else h
    m = np.asarray(mark, dtype=np.float64)
    g = np.ones(h.shape[1]) if gains is None else np.asarray(gains, dtype=np.float64)
    mc = m[:, None] * g[None, :]                                              # the mark on each channel
    y = h + mc
    over = (np.abs(y) > FULL_SCALE).any(axis=1)
    if not over.any():
        return m
    room = np.where(mc > 0, FULL_SCALE - h, -FULL_SCALE - h)                 # the mark's limit per channel
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.where(np.abs(y) > FULL_SCALE, np.clip(room / mc, 0.0, 1.0), 1.0).min(axis=1)
    need[~np.isfinite(need)] = 0.0
    w = max(1, int(sample_rate * edge_ms / 1000))
    from scipy.ndimage import minimum_filter1d
    g = minimum_filter1d(need, 2 * w + 1, mode="nearest")
    k = np.hanning(2 * w + 3)[1:-1]
    g = np.convolve(np.pad(g, w, mode="edge"), k / k.sum(), "valid")
    return m * np.minimum(g, need)


def _sound_gate(x: np.ndarray, sample_rate: int) -> np.ndarray:
    """1 where the host sounds, 0 in its digital silence (runs of >= 2 ms of zeros), 2 ms raised-cosine edges.

    The mark of a hop spreads over its whole window; where that window reaches into digital
    silence the gate takes it out (nothing is added to silence), fading it over the last 2 ms.
    """
    n = max(1, sample_rate // 500)
    zero = np.asarray(x) == 0.0
    if not zero.any():
        return np.ones(len(x))
    # runs of zeros of at least n samples
    run = np.convolve(zero.astype(np.float64), np.ones(n), "full")[n - 1:]      # zeros in [i, i + n)
    start = run >= n - 0.5
    silent = np.zeros(len(x), dtype=bool)
    for k in range(n):                      # mark the whole run (every window of n zeros)
        silent[k:] |= start[:len(x) - k]
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, n + 1) / (n + 1))
    g = (~silent).astype(np.float64)
    # fade out before each silence and in after it (inside the sounding side)
    edge = np.convolve(silent.astype(np.float64), np.ones(2 * n + 1), "same") > 0
    if edge.any():
        d = np.full(len(x), n, dtype=np.int64)
        idx = np.flatnonzero(silent)
        pos = np.arange(len(x))
        j = np.searchsorted(idx, pos)
        lo = np.abs(pos - idx[np.clip(j - 1, 0, len(idx) - 1)])
        hi = np.abs(idx[np.clip(j, 0, len(idx) - 1)] - pos)
        d = np.minimum(np.minimum(lo, hi), n)
        g = np.where(silent, 0.0, np.where(d >= n, 1.0, ramp[np.clip(d - 1, 0, n - 1)]))
    return g


def _move(u: np.ndarray, cmax: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The least-energy change x (..., L) with <x, u> = d and |x| <= cmax, or the largest move if none.

    x_k = sign(d) clip(lam |u_k|, 0, cmax_k) sign(u_k): the move along u, water-filled under
    the caps; lam solves g(lam) = sum_k |u_k| min(lam |u_k|, cmax_k) = |d| (g piecewise linear
    with breakpoints cmax_k / |u_k|).
    """
    u = np.broadcast_to(u, cmax.shape)
    au = np.abs(u) + 1e-30
    bp = cmax / au                                        # breakpoints
    order = np.argsort(bp, axis=-1)
    bps = np.take_along_axis(bp, order, -1)
    aus = np.take_along_axis(au, order, -1)
    cms = np.take_along_axis(cmax, order, -1)
    # at lam = bps[m]: saturated k < m contribute |u| cmax, the rest lam u^2
    sat = np.cumsum(aus * cms, -1) - aus * cms            # sum over k < m
    rest = np.cumsum((aus ** 2)[..., ::-1], -1)[..., ::-1]  # sum over k >= m
    g = sat + bps * rest
    ad = np.abs(d)[..., None]
    m = np.minimum((g < ad).sum(-1, keepdims=True), u.shape[-1] - 1)
    s_m = np.take_along_axis(sat, m, -1)
    r_m = np.take_along_axis(rest, m, -1)
    full = (g[..., -1:] < ad)
    lam = np.where(full, np.inf, (ad - s_m) / np.maximum(r_m, 1e-30))
    x = np.minimum(lam * au, cmax)
    return x * np.sign(u) * np.sign(d)[..., None]


def _quantize(pr: np.ndarray, bits: np.ndarray, delta: float, dither) -> np.ndarray:
    """Nearest point to pr of the lattice delta*Z + dither + bit*delta/2."""
    off = dither + bits * (delta / 2)
    return off + delta * np.round((pr - off) / delta)


def _soft(pr: np.ndarray, delta: float, dither) -> np.ndarray:
    """Soft bit in [-1, 1] (+1: surely 1) from a projection: distance to the bit-0 lattice."""
    r = np.mod(pr - dither, delta)
    x = np.minimum(r, delta - r)
    return 4.0 * x / delta - 1.0
