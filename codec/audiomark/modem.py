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

from dataclasses import dataclass, field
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

    def as_dict(self, sample_rate: int) -> dict:
        return {"start_sample": self.start_sample, "time_ms": self.start_sample * 1000 // sample_rate,
                "payload_hex": self.payload.hex(), "bytes": len(self.payload), "beacon": not self.payload,
                "sync_score": round(self.sync_score, 4), "error_estimate": round(self.error_estimate, 4)}


@dataclass
class CapacityProfile:
    sample_rate: int
    frame_samples: int                 # frame slot length at sample_rate (may be fractional at 44.1 kHz: rounded starts)
    slot_starts: list[int]             # start sample of every slot
    usable: list[bool]                 # can the slot carry a frame
    payload_bytes: int                 # bytes a usable slot carries
    duration_samples: int
    per_second_bps: list[float] = field(default_factory=list)

    @property
    def mean_bps(self) -> float:
        dur = self.duration_samples / self.sample_rate
        return 8 * self.payload_bytes * sum(self.usable) / dur if dur > 0 else 0.0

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
                "usable_frames": int(sum(self.usable)), "mean_bps": round(self.mean_bps, 1),
                "per_second_bps": [round(b, 1) for b in self.per_second_bps],
                "zero_stretches_ms": self.zero_stretches_ms(),
                "slots": [{"start_sample": s, "usable": u} for s, u in zip(self.slot_starts, self.usable)]}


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
    def frame_bits(self, payload: bytes) -> np.ndarray:
        """The raw bits of one frame (in slot order) for a payload of at most payload_bytes."""
        p = self.params
        if len(payload) > p.payload_bytes:
            raise WatermarkError(f"a frame carries at most {p.payload_bytes} bytes; got {len(payload)}")
        body = bytes([len(payload)]) + payload + bytes(p.payload_bytes - len(payload))
        crc = (fec.crc32(body) ^ self._crc_mask).to_bytes(4, "big")
        info = np.unpackbits(np.frombuffer(body + crc, dtype=np.uint8)) ^ self.scramble
        coded = np.concatenate([conv_encode(info), self.filler])
        raw = np.empty(p.raw_bits, dtype=np.uint8)
        raw[self.bit_order] = coded
        return raw

    def _frame_decode(self, soft_raw: np.ndarray) -> tuple[bytes | None, float]:
        p = self.params
        coded_soft = soft_raw[self.bit_order][:p.coded_bits]
        info, err = conv_decode_soft(coded_soft)
        bits = info ^ self.scramble
        data = np.packbits(bits).tobytes()
        body, crc = data[:-4], int.from_bytes(data[-4:], "big")
        if (fec.crc32(body) ^ self._crc_mask) != crc:
            return None, err
        n = body[0]
        if n > p.payload_bytes or any(body[1 + n:]):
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
        usable = [self._slot_usable(x48, s, caps)[0] for s in range(self._slot_count(len(x48)))]
        return self._profile(usable, n)

    def _profile(self, usable: list[bool], n: int) -> CapacityProfile:
        p = self.params
        fs = self.sample_rate
        starts = [self._ext(s * p.frame_samples) for s in range(len(usable))]
        fl = p.frame_samples * self._down / self._up
        secs = int(np.ceil(n / fs)) if n else 0
        bps = np.zeros(secs)
        bits = 8 * p.payload_bytes
        for s, u in zip(starts, usable):
            if not u:
                continue
            a, b = s / fs, (s + fl) / fs
            for sec in range(int(a), min(secs, int(np.ceil(b)))):
                ov = min(b, sec + 1) - max(a, sec)
                if ov > 0:
                    bps[sec] += bits * ov / (b - a)
        return CapacityProfile(fs, int(round(fl)), starts, usable, p.payload_bytes, n, bps.tolist())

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

    def _active(self, W: np.ndarray):
        p = self.params
        h = np.arange(p.frame_hops)[:, None, None]
        if p.mask_mode == "model2":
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
            while s < nslots and not self._slot_usable(x48, s, caps)[0]:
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
            ok, (X, S, W, ok_s, ok_d) = self._slot_usable(x48, s, caps)
            if check and not ok and data:
                raise WatermarkError(f"the frame slot at {s * p.frame_samples / p.sample_rate:.2f} s is too quiet "
                                     f"to carry data (see `cuecast mark capacity`)")
            if not W.any():
                continue                                            # silence: nothing to add
            raw = self.frame_bits(data).reshape(F, p.data_bits_per_hop)
            dC = self._modulate(X.real, S, W, raw)
            t0 = 1 + s * F
            a0, y = mdct.imdct_segment(dC, N, start=t0)
            lo, hi = max(a0, 0), min(a0 + len(y), len(x48))
            if hi > lo:
                mark48[lo:hi] += y[lo - a0:hi - a0]
        mark = self._from_internal(mark48, len(np.asarray(audio))) * _sound_gate(self._mid(audio), self.sample_rate)
        a = np.asarray(audio)
        out = a + (mark[:, None] if a.ndim == 2 else mark)          # float64
        np.clip(out, -1.0, 1.0, out=out)
        dt = a.dtype if a.dtype.kind == "f" else np.float32
        return out if out.dtype == dt else out.astype(dt)

    def _modulate(self, C, S, W, raw) -> np.ndarray:
        """dC for one frame: input host MDCT C (F, K), scale S, weights W, raw bits (F, nb); output the change."""
        p = self.params
        F = p.frame_hops
        sc = np.sqrt(S)
        dC = np.zeros_like(C)
        h = np.arange(F)[:, None, None]
        bins = self.data_bins
        sb = self.sync_bins
        if p.mask_mode == "model2":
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
                for f, pos48 in self._scan(x48, limit):
                    abs48 = base48 + pos48
                    if last is not None and abs48 - last[0] < fs_frame // 2 and f.payload == last[1]:
                        continue
                    last = (abs48, f.payload)
                    yield DetectedFrame(self._ext(abs48), f.payload, f.sync_score, f.error_estimate)
                if not full:
                    buf = np.zeros(0)
                    break
                buf = buf[chunk_nat:]
                base += chunk_nat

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
        d = np.arange(G)
        al = (d / G).astype(np.float32)[:, None, None]
        rot0 = np.exp(1j * np.pi * d[:, None] * kk[None, :] / N).astype(np.complex64)[:, None, :]
        rot1 = np.exp(1j * np.pi * (d[:, None] - G) * kk[None, :] / N).astype(np.complex64)[:, None, :]
        # passes at shifts 0, G, 2G, ... (the pass at N is pass 0 one hop later)
        passes = []
        for s0 in range(0, N, G):
            X, S, _ = self._analyse_at(x48, s0, H + 1, single=True)
            passes.append(X[:, sb] / np.sqrt(S[:, sb]).astype(np.float32))
        passes.append(passes[0][1:])
        A = np.empty((N, H), dtype=np.float32)
        for i in range(N // G):
            a0, a1 = passes[i][:H], passes[i + 1][:H]
            # between two passes: both phase-rotated, weighted by distance (errors cancel to first order)
            V = ((1 - al) * (a0[None] * rot0) + al * (a1[None] * rot1)).real      # (G, H, S)
            A[i * G:(i + 1) * G] = _soft(V @ self.sync_u, self.delta_sync, self.sync_dither)
        # correlate along hops with the sync word (FFT along the hop axis)
        import scipy.fft
        L = scipy.fft.next_fast_len(H + F)
        R = scipy.fft.irfft(scipy.fft.rfft(A, L, axis=1) * np.conj(scipy.fft.rfft(self.sync_sign, L)), L, axis=1)
        return R[:, :J] / F

    def _analyse_at(self, x48: np.ndarray, s: int, count: int, single: bool = False):
        """Like _analyse for hops whose windows start at s + j*N, j = 0..count-1 (x read as 0 outside)."""
        N = self.params.hop
        if s >= N:
            seg = x48[s - N:]
        else:
            seg = np.concatenate([np.zeros(N - s), x48])
        # window of hop j starts at seg index N + j*N  -> mdct frame index t = j + 2 (t window at tN - N)
        return self._analyse(seg, 2, count, single=single)

    def _scan(self, x48: np.ndarray, limit: int) -> Iterator[tuple[DetectedFrame, int]]:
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
                yield f, f.start_sample

    def _decode_at(self, x48: np.ndarray, pos: int) -> DetectedFrame | None:
        p = self.params
        best = None
        for q in (pos - 1, pos, pos + 1):
            if q < 0:
                continue
            X, S, _ = self._analyse_at(x48, q, p.frame_hops)
            v = X.real / np.sqrt(S)
            a = _soft(v[:, self.sync_bins] @ self.sync_u, self.delta_sync, self.sync_dither)
            score = float(a @ self.sync_sign) / p.frame_hops
            if best is None or score > best[0]:
                best = (score, q, v)
        score, q, v = best
        if score < p.sync_threshold:
            return None
        h = np.arange(p.frame_hops)[:, None, None]
        pr = (v[h, self.data_bins] * self.data_u).sum(axis=2)
        soft = _soft(pr, self.delta, self.data_dither)
        # the sync bits are pilots: how right they are around a hop says how far to trust its data
        a = _soft(v[:, self.sync_bins] @ self.sync_u, self.delta_sync, self.sync_dither) * self.sync_sign
        k = p.pilot_hops
        r = np.convolve(np.r_[a[k - 1::-1], a, a[:-k - 1:-1]], np.ones(2 * k + 1) / (2 * k + 1), "valid")
        raw_soft = soft.reshape(-1)
        soft = (soft * np.clip(r, 0.05, 1.0)[:, None]).reshape(-1)
        data, err = self._frame_decode(soft)
        if data is None:
            # a beacon is a frame whose every raw bit is known: all 540 of them act as a long sync word
            # (unmarked audio: mean ~0, sd 0.025), so it is found where the code would fail
            agree = raw_soft * self._beacon_sign
            if float(agree.mean()) < p.beacon_threshold:
                return None
            return DetectedFrame(q, b"", score, float(np.mean(agree < 0)))
        return DetectedFrame(q, data, score, err)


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
