"""Embed and detect one carrier packet in one luma plane.

``VideoModem(width, height, fps_num, fps_den, key)`` holds the geometry of one
picture size and the keyed sequences; ``embed_frame(y, payload)`` takes an
8-bit luma plane (``(height, width)`` uint8) and returns it with the top band
replaced by the packet's symbols (every other line, and chroma, untouched);
``detect_frame(y)`` reads the band back and returns a :class:`DetectedPacket`
(payload, counter, confidence) or ``None``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .. import fec, rng
from ..errors import StreamError, WatermarkError
from . import params as P
from .sync import row_levels, runin_pattern


@dataclass(frozen=True)
class DetectedPacket:
    """One packet read from one frame."""

    payload: bytes
    counter: int              # the carrier's 16-bit packet counter
    confidence: float         # 1 = no byte needed correcting, 0 = at the code's limit
    byte_errors: int          # codeword bytes the Reed–Solomon code corrected
    contrast: float           # weakest row's 1-minus-0 level difference (luma steps)
    frame: int | None = None  # frame index in the file (file-level helpers)
    time_ms: int | None = None

    def to_json(self) -> dict:
        return {"frame": self.frame, "time_ms": self.time_ms, "counter": self.counter,
                "length": len(self.payload), "payload_hex": self.payload.hex(),
                "confidence": round(self.confidence, 3), "byte_errors": self.byte_errors,
                "contrast": round(self.contrast, 1)}


@lru_cache(maxsize=16)
def _whitening(key: bytes) -> np.ndarray:
    g = rng.generator(key, P.STREAM_WHITENING)
    w = g.integers(0, 256, P.CODEWORD_BYTES, dtype=np.uint8)
    w.setflags(write=False)
    return w


@lru_cache(maxsize=16)
def _crc_salt(key: bytes) -> bytes:
    return rng.seed_bytes(key, P.STREAM_CRC_SALT, size=16)


def _sample_spans(n: int, parts: int) -> tuple[np.ndarray, np.ndarray]:
    """Per part, the span [start, end) of the pixels whose centre lies in the middle
    SAMPLE_FROM..SAMPLE_TO of that part (at least the part's nearest pixel)."""
    pos = (np.arange(n) + 0.5) * parts / n
    idx = np.floor(pos).astype(np.int64)
    frac = pos - idx
    ok = (frac >= P.SAMPLE_FROM) & (frac <= P.SAMPLE_TO) & (idx < parts)
    start = np.empty(parts, np.int64)
    end = np.empty(parts, np.int64)
    for i in range(parts):
        k = np.nonzero(ok & (idx == i))[0]
        if len(k) == 0:
            k = np.array([min(n - 1, int((i + 0.5) * n / parts))])
        start[i], end[i] = k[0], k[-1] + 1
    return start, end


class VideoModem:
    """The carrier for one picture size and one key.

    Settings in the constructor, data to the methods: ``embed_frame(y, payload)``
    and ``detect_frame(y)``. ``capacity_bytes_per_frame`` payload bytes fit in a
    frame (32); ``bitrate_bps`` is that at this frame rate.
    """

    capacity_bytes_per_frame = P.PAYLOAD_BYTES

    def __init__(self, width: int, height: int, fps_num: int = 25, fps_den: int = 1, key: bytes = rng.DEFAULT_KEY):
        if width < P.SYMBOLS_PER_ROW or height < 90:
            raise WatermarkError(f"a {width}x{height} picture is too small for the video carrier "
                                 f"(it needs at least {P.SYMBOLS_PER_ROW} pixels across and 90 lines)")
        if fps_num <= 0 or fps_den <= 0:
            raise WatermarkError(f"invalid frame rate {fps_num}/{fps_den}")
        self.width, self.height = int(width), int(height)
        self.fps_num, self.fps_den = int(fps_num), int(fps_den)
        self.key = bytes(key)
        self.band_lines = P.band_lines(self.height)
        # embedding: which row each band line belongs to, which symbol each column
        self.embed_lines = P.embed_lines(self.height)
        pos_y = (np.arange(self.embed_lines) + 0.5) * P.NOMINAL_HEIGHT / (P.ROW_LINES * self.height)
        self._line_row = np.minimum(np.floor(pos_y).astype(np.int64), P.N_ROWS - 1)
        self._col_sym = np.minimum(np.floor((np.arange(self.width) + 0.5) * P.SYMBOLS_PER_ROW / self.width)
                                   .astype(np.int64), P.SYMBOLS_PER_ROW - 1)
        # detection: the centre lines of each row, the centre columns of each symbol
        ny = self.band_lines
        rows_pos = (np.arange(ny) + 0.5) * P.NOMINAL_HEIGHT / (P.ROW_LINES * self.height)
        self._row_lines = []
        for r in range(P.N_ROWS):
            frac = rows_pos - r
            sel = np.nonzero((frac >= P.SAMPLE_FROM) & (frac <= P.SAMPLE_TO))[0]
            if len(sel) == 0:
                sel = np.array([min(ny - 1, int((r + 0.5) * P.ROW_LINES * self.height / P.NOMINAL_HEIGHT))])
            self._row_lines.append(sel)
        self._x0, self._x1 = _sample_spans(self.width, P.SYMBOLS_PER_ROW)
        self._xn = (self._x1 - self._x0).astype(np.float32)
        self._runin = runin_pattern(self.key)
        self._white = _whitening(self.key)
        self._salt = _crc_salt(self.key)
        self._levels = np.array([P.LEVEL_0, P.LEVEL_1], np.uint8)
        self._counter = 0

    # -- what the carrier offers -------------------------------------------------
    @property
    def bitrate_bps(self) -> int:
        """Payload bit rate at this frame rate (one packet per frame)."""
        return P.PAYLOAD_BYTES * 8 * self.fps_num // self.fps_den

    def frame_time_ms(self, index: int) -> int:
        return index * 1000 * self.fps_den // self.fps_num

    # -- packets -----------------------------------------------------------------
    def packet_bits(self, payload: bytes, counter: int) -> np.ndarray:
        """The ``(N_ROWS, SYMBOLS_PER_ROW)`` bits of one packet, run-in included."""
        if len(payload) > P.PAYLOAD_BYTES:
            raise WatermarkError(f"{len(payload)} payload bytes do not fit in a frame "
                                 f"(the video carrier takes {P.PAYLOAD_BYTES} per frame)")
        head = bytes([P.VERSION << 4, len(payload)]) + (int(counter) & 0xFFFF).to_bytes(2, "big")
        body = head + bytes(payload) + bytes(P.PAYLOAD_BYTES - len(payload))
        data = body + fec.crc32(self._salt + body).to_bytes(4, "big")
        cw = np.frombuffer(fec.rs_encode(data, P.RS_NSYM), np.uint8) ^ self._white
        bits = np.unpackbits(cw).reshape(P.N_ROWS, P.DATA_SYMBOLS_PER_ROW)
        return np.concatenate([self._runin, bits], axis=1)

    def _check(self, y: np.ndarray) -> None:
        if y.shape != (self.height, self.width) or y.dtype != np.uint8:
            raise WatermarkError(f"expected a {self.width}x{self.height} uint8 luma plane, "
                                 f"got {y.shape} {y.dtype}")

    def embed_frame(self, y: np.ndarray, payload: bytes, counter: int | None = None, *,
                    inplace: bool = False) -> np.ndarray:
        """Luma plane with the packet in its top band (a copy unless ``inplace``).

        ``counter`` is the carrier's 16-bit packet number (default: one more than
        the previous call's)."""
        self._check(y)
        if counter is None:
            counter = self._counter
        self._counter = (int(counter) + 1) & 0xFFFF
        bits = self.packet_bits(payload, counter)
        out = y if inplace else y.copy()
        out[:self.embed_lines] = self._levels[bits[self._line_row][:, self._col_sym]]
        return out

    def symbol_means(self, y: np.ndarray) -> np.ndarray:
        """Mean luma at the centre of every symbol, ``(N_ROWS, SYMBOLS_PER_ROW)`` float32.

        ``y`` may be the whole plane or only its top ``band_lines`` lines."""
        out = np.empty((P.N_ROWS, P.SYMBOLS_PER_ROW), np.float32)
        for r, sel in enumerate(self._row_lines):
            # running sums over the row's centre lines: no BLAS, one pass over 2 × 1920 pixels
            cs = np.zeros(self.width + 1, np.float64)
            np.cumsum(y[sel].sum(axis=0, dtype=np.int64), out=cs[1:])
            out[r] = (cs[self._x1] - cs[self._x0]) / (self._xn * len(sel))
        return out

    def detect_frame(self, y: np.ndarray, frame: int | None = None) -> DetectedPacket | None:
        """The packet in this luma plane (whole, or its top ``band_lines`` lines), or None."""
        if y.ndim != 2 or y.shape[1] != self.width or y.shape[0] < self.band_lines:
            raise WatermarkError(f"expected a luma plane {self.width} wide and at least "
                                 f"{self.band_lines} lines high, got {y.shape}")
        means = self.symbol_means(y)
        bits = np.empty((P.N_ROWS, P.DATA_SYMBOLS_PER_ROW), np.uint8)
        rel = np.empty((P.N_ROWS, P.DATA_SYMBOLS_PER_ROW), np.float32)
        contrast = np.inf
        for r in range(P.N_ROWS):
            lv = row_levels(means[r], self._runin[r])
            if lv is None:
                return None
            d = means[r, P.RUNIN_SYMBOLS:] - lv.threshold
            bits[r] = d >= 0
            rel[r] = np.abs(d) / lv.contrast
            contrast = min(contrast, lv.contrast)
        received = np.packbits(bits.reshape(-1)) ^ self._white
        byte_rel = rel.reshape(P.CODEWORD_BYTES, 8).min(axis=1)
        data = self._decode(received.tobytes(), byte_rel)
        if data is None:
            return None
        body, crc = data[:-P.CRC_BYTES], int.from_bytes(data[-P.CRC_BYTES:], "big")
        if crc != fec.crc32(self._salt + body) or body[0] >> 4 != P.VERSION or body[1] > P.PAYLOAD_BYTES:
            return None
        clean = np.frombuffer(fec.rs_encode(data, P.RS_NSYM), np.uint8)
        errors = int(np.count_nonzero(clean != received))
        payload = bytes(body[P.HEADER_BYTES:P.HEADER_BYTES + body[1]])
        counter = int.from_bytes(body[2:4], "big")
        t = None if frame is None else self.frame_time_ms(frame)
        return DetectedPacket(payload, counter, max(0.0, 1.0 - errors / P.RS_NSYM), errors,
                              float(contrast), frame, t)

    @staticmethod
    def _decode(received: bytes, byte_rel: np.ndarray) -> bytes | None:
        """Reed–Solomon: errors only first, then with the least reliable bytes erased."""
        try:
            return fec.rs_decode(received, P.RS_NSYM)[0]
        except StreamError:
            pass
        order = np.argsort(byte_rel, kind="stable")
        for n_erase in (6, 10, 14, 16):
            try:
                return fec.rs_decode(received, P.RS_NSYM, [int(i) for i in order[:n_erase]])[0]
            except StreamError:
                continue
        return None
