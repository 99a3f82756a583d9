"""The picture carrier: packets hidden in the low-frequency luma of the whole picture.

Format (version 1; every constant is here, once, and ``docs/videomark.md``
specifies it bit-exactly):

- **Cells.** The active picture (the frame less any black bars) is cut into
  ``GX × GY`` = 32 × 18 cells (60 px at 1080p), cell ``(i, j)`` covering the
  fractions ``[i/GX, (i+1)/GX)`` of the width and ``[j/GY, (j+1)/GY)`` of the
  height. A cell's **value** is its mean luma (8-bit, limited range).
- **Symbols.** Each cell carries one coded bit for the whole packet (the
  same bit on every frame of it: the picture is a slowly varying channel, and
  a mark that stands still costs a codec least) by dither modulation (QIM):
  bit ``b`` puts the cell's value on the lattice ``STEP · (Z + b/2) +
  dither``, ``dither`` a keyed uniform value in ``[0, STEP)`` per cell and
  packet parity (``rng.generator(key, "picture-dither")``). The receiver's
  soft value is ``cos(2π (value − dither) / STEP)``: +1 for a 0, −1 for a 1,
  summed over the packet's frames.
- **Perceptual weight.** Only textured cells are moved: a cell's texture is
  the mean absolute difference of its luma between pixels ``TEX_STRIDE``
  apart (horizontally and vertically); the weight ``clip((texture −
  TEX_LO) / (TEX_HI − TEX_LO), 0, 1)`` scales the move, so a flat cell
  (a slate, a sky) gets none; the move is limited to ``MAX_STEP_PER_FRAME``
  luma levels a frame (no flicker), and the receiver weights each soft value
  by the texture it sees.
- **Packets.** One packet spans ``FRAMES_PER_PACKET`` = 25 frames: version (4
  bits) | length (4 bits, payload bytes / 4) | counter (16) | payload
  (``PAYLOAD_BYTES`` = 16) | CRC-32 over a keyed salt and the bytes before it
  (32) = 184 bits, convolutionally coded (``codec.videomark.conv``, K = 7,
  rate 1/2, terminated: 380 coded bits), whitened by a keyed sequence, and
  spread over the 576 cells by a keyed permutation (each coded bit in 1 or 2
  cells, all over the picture). Packet ``k`` occupies frames ``25k .. 25k+24``
  of the programme (above 30 fps each frame is doubled, as the band does:
  50 → 25 fps loses nothing); even and odd packets use two dither sets.
- **Capacity:** 16 bytes per 25 frames = 128 bit/s at 25 fps.
- **Geometry.** The receiver finds black bars (letterbox, pillarbox) by the
  rows and columns at the edges whose mean is black and nearly constant,
  and searches crops of the active picture (up to ``MAX_CROP`` per edge) for
  the one whose cells sit best on the lattices (the mean ``|soft value|``,
  weighted), so a crop or a shift is found without any visible reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .. import fec, rng
from ..errors import WatermarkError
from . import conv

VERSION = 1
GX, GY = 32, 18
N_CELLS = GX * GY
STEP = 6.0                      # QIM lattice step, luma levels (a cell moves at most STEP/2)
DC_ALPHA = 0.8                  # distortion compensation: a cell is moved this share of the way
TEX_STRIDE = 4                  # texture: luma differences between pixels this far apart (1080p)
TEX_LO, TEX_HI = 4.0, 14.0      # texture below TEX_LO: no move; above TEX_HI: the full move
MAX_STEP_PER_FRAME = 1.5        # the most a cell's mark changes from one frame to the next
FRAMES_PER_PACKET = 25
PAYLOAD_BYTES = 16
HEADER_BITS = 24
CRC_BITS = 32
INFO_BITS = HEADER_BITS + 8 * PAYLOAD_BYTES + CRC_BITS              # 184
CODED_BITS = conv.n_coded(INFO_BITS)                                 # 380
SLOTS = N_CELLS                                                      # 576
DITHER_SETS = 2
#: frames a cell's mark takes to move from one packet's lattice point to the next (STEP at
#: MAX_STEP_PER_FRAME a frame): the receiver leaves them out of a packet's sum
RAMP_FRAMES = 4
REPEAT_ABOVE_FPS = 30
MAX_CROP = 0.02
BAR_LUMA = 24.0                 # a bar row/column: mean below this and spread below BAR_SPREAD
BAR_SPREAD = 3.0

STREAM_DITHER = "picture-dither"
STREAM_PERM = "picture-permutation"
STREAM_WHITE = "picture-whitening"
STREAM_SALT = "picture-crc-salt"


@lru_cache(maxsize=8)
def _keyed(key: bytes):
    dither = rng.generator(key, STREAM_DITHER).uniform(0, STEP, (DITHER_SETS, N_CELLS)).astype(np.float32)
    # slot s of the packet carries coded bit slot_bit[s]: every coded bit in 4 or 5 slots, spread by a permutation
    slot_bit = rng.generator(key, STREAM_PERM).permutation(np.arange(SLOTS) % CODED_BITS)
    white = rng.generator(key, STREAM_WHITE).integers(0, 2, CODED_BITS).astype(np.uint8)
    salt = rng.seed_bytes(key, STREAM_SALT, size=16)
    for a in (dither, slot_bit, white):
        a.setflags(write=False)
    return dither, slot_bit, white, salt


def default_repeat(fps_num: int, fps_den: int) -> int:
    return 2 if fps_num > REPEAT_ABOVE_FPS * fps_den else 1


def _edges(n: int, parts: int, a: float = 0.0, b: float = 1.0) -> np.ndarray:
    """Pixel boundaries of ``parts`` equal parts of the span [a, b) of n pixels."""
    e = np.round((a + (b - a) * np.arange(parts + 1) / parts) * n).astype(np.int64)
    return np.clip(e, 0, n)


def integral(y: np.ndarray) -> np.ndarray:
    """The summed-area table of luma ``y``: ``(h + 1, w + 1)`` int64, a zero row and column first."""
    h, w = y.shape
    out = np.zeros((h + 1, w + 1), np.int64)
    np.cumsum(y, axis=0, dtype=np.int64, out=out[1:, 1:])
    np.cumsum(out[1:, 1:], axis=1, out=out[1:, 1:])
    return out


def box_means(table: np.ndarray, box=(0.0, 1.0, 0.0, 1.0)) -> np.ndarray:
    """Cell values ``(GY, GX)``: the mean of every pixel of each cell of ``box`` (x0, x1, y0, y1 as
    fractions of the frame; cells outside the frame are cut to it)."""
    h, w = table.shape[0] - 1, table.shape[1] - 1
    x0, x1, y0, y1 = box
    ex, ey = _edges(w, GX, x0, x1), _edges(h, GY, y0, y1)
    t = table[ey][:, ex].astype(np.float64)
    sums = t[1:, 1:] - t[:-1, 1:] - t[1:, :-1] + t[:-1, :-1]
    cnt = np.outer(np.diff(ey), np.diff(ex)).astype(np.float64)
    return np.where(cnt > 0, sums / np.maximum(cnt, 1), 0.0).astype(np.float32)


def cell_texture(y: np.ndarray, box=(0.0, 1.0, 0.0, 1.0), stride: int = 2) -> np.ndarray:
    """Cell texture ``(GY, GX)``: mean |difference| between pixels TEX_STRIDE apart (at 1080p; scaled
    with the height), horizontally and vertically, from every ``stride``-th pixel."""
    h, w = y.shape
    sub = y[::stride, ::stride]
    sh, sw = sub.shape
    x0, x1, y0, y1 = box
    ex, ey = _edges(sw, GX, x0, x1), _edges(sh, GY, y0, y1)
    region = sub[ey[0]:ey[-1], ex[0]:ex[-1]].astype(np.float32)
    d = max(1, int(round(TEX_STRIDE * h / 1080 / stride)))
    tex = np.zeros_like(region)
    tex[:, :-d] += np.abs(region[:, d:] - region[:, :-d])
    tex[:-d, :] += np.abs(region[d:, :] - region[:-d, :])
    cnt = np.maximum(np.outer(np.diff(ey), np.diff(ex)).astype(np.float32), 1)
    rows = np.add.reduceat(tex, np.minimum(ey[:-1] - ey[0], len(tex) - 1), axis=0)
    t = np.add.reduceat(rows, np.minimum(ex[:-1] - ex[0], rows.shape[1] - 1), axis=1) / cnt / 2
    t[np.outer(np.diff(ey), np.diff(ex)) == 0] = 0
    return t


def cell_stats(y: np.ndarray, box=(0.0, 1.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(cell values, cell texture), ``(GY, GX)`` float32 each, of luma ``y`` over ``box``."""
    return box_means(integral(y), box), cell_texture(y, box)


def weight(tex: np.ndarray) -> np.ndarray:
    return np.clip((tex - TEX_LO) / (TEX_HI - TEX_LO), 0.0, 1.0)


@dataclass(frozen=True)
class PicturePacket:
    payload: bytes
    counter: int
    metric: float              # Viterbi path metric per coded bit (higher: cleaner)
    frame: int | None = None   # the packet's last frame (file helpers)

    def to_json(self) -> dict:
        return {"frame": self.frame, "counter": self.counter, "length": len(self.payload),
                "payload_hex": self.payload.hex(), "metric": round(self.metric, 3)}


class PictureModem:
    """Embed and detect the picture carrier for one picture size, rate and key."""

    capacity_bytes = PAYLOAD_BYTES

    def __init__(self, width: int, height: int, fps_num: int = 25, fps_den: int = 1, key: bytes = rng.DEFAULT_KEY):
        if width < 4 * GX or height < 4 * GY:
            raise WatermarkError(f"a {width}x{height} picture is too small for the picture carrier "
                                 f"(it needs at least {4 * GX}x{4 * GY})")
        self.width, self.height = int(width), int(height)
        self.fps_num, self.fps_den = int(fps_num), int(fps_den)
        self.key = bytes(key)
        self.repeat = default_repeat(fps_num, fps_den)
        self._dither, self._slot_bit, self._white, self._salt = _keyed(self.key)
        self._prev_mark: np.ndarray | None = None
        ex, ey = _edges(width, GX), _edges(height, GY)
        self._cx = (ex[:-1] + ex[1:]) / 2.0 - 0.5          # cell centres, pixels
        self._cy = (ey[:-1] + ey[1:]) / 2.0 - 0.5
        ay, ax = _lerp_matrix(self._cy, height), _lerp_matrix(self._cx, width)
        # the cell means of the interpolated field are a blur of the cell marks: undone beforehand
        ia = [np.linalg.inv(_cell_mean_matrix(e, len(a)) @ a).astype(np.float32) for e, a in ((ey, ay), (ex, ax))]
        self._interp = (ay @ ia[0], ax @ ia[1])

    @property
    def bitrate_bps(self) -> int:
        return PAYLOAD_BYTES * 8 * self.fps_num // (self.fps_den * FRAMES_PER_PACKET * self.repeat)

    # -- packets -------------------------------------------------------------------------
    def coded_bits(self, payload: bytes, counter: int) -> np.ndarray:
        if len(payload) > PAYLOAD_BYTES:
            raise WatermarkError(f"{len(payload)} payload bytes do not fit in a picture packet ({PAYLOAD_BYTES})")
        n4 = -(-len(payload) // 4)
        head = bytes([VERSION << 4 | n4 & 0xF]) + (int(counter) & 0xFFFF).to_bytes(2, "big")
        body = head + bytes(payload) + bytes(PAYLOAD_BYTES - len(payload))
        data = body + fec.crc32(self._salt + body).to_bytes(4, "big")
        return conv.encode(np.unpackbits(np.frombuffer(data, np.uint8))) ^ self._white

    def _unpack(self, bits: np.ndarray) -> tuple[bytes, int] | None:
        data = np.packbits(bits).tobytes()
        body, crc = data[:-4], int.from_bytes(data[-4:], "big")
        if fec.crc32(self._salt + body) != crc or body[0] >> 4 != VERSION:
            return None
        n = (body[0] & 0xF) * 4
        return body[3:3 + PAYLOAD_BYTES][:n] if n else b"", int.from_bytes(body[1:3], "big")

    # -- embedding -------------------------------------------------------------------------
    def embed_frame(self, y: np.ndarray, payload: bytes | None, counter: int) -> np.ndarray:
        """Luma ``y`` (uint8, full frame) marked with packet ``counter`` (every frame of the packet
        gets the same call); ``payload`` None leaves the frame as it is (the mark fades out)."""
        means, tex = cell_stats(y)
        w = weight(tex)
        if payload is None:
            target = np.zeros_like(means)
        else:
            bits = self.coded_bits(payload, counter)[self._slot_bit].reshape(GY, GX)
            d = self._dither[counter % DITHER_SETS].reshape(GY, GX)
            off = d + bits * (STEP / 2)
            q = np.round((means - off) / STEP) * STEP + off
            target = DC_ALPHA * (q - means) * w
        prev = self._prev_mark if self._prev_mark is not None else np.zeros_like(target)
        mark = prev + np.clip(target - prev, -MAX_STEP_PER_FRAME, MAX_STEP_PER_FRAME)
        self._prev_mark = mark
        return self._add(y, mark)

    def _add(self, y: np.ndarray, mark: np.ndarray) -> np.ndarray:
        """y + the cell marks, interpolated bilinearly between cell centres (no block edges)."""
        ay, ax = self._interp
        field = (ay @ mark) @ ax.T                              # (h, w) float32
        out = y.astype(np.float32)
        out += field
        np.clip(out, 0, 255, out=out)
        return np.rint(out).astype(np.uint8)

    # -- detection -------------------------------------------------------------------------
    def soft_cells(self, y: np.ndarray, box=(0.0, 1.0, 0.0, 1.0), table: np.ndarray | None = None,
                   tex: np.ndarray | None = None):
        """(soft values (DITHER_SETS, N_CELLS), one per dither set, and weights (N_CELLS,)) of one frame
        (``table``: its :func:`integral`, ``tex``: its cell texture, when already at hand)."""
        m = box_means(integral(y) if table is None else table, box).reshape(-1)
        t = cell_texture(y, box) if tex is None else tex
        s = np.cos(2 * np.pi * (m[None, :] - self._dither) / STEP)
        return s.astype(np.float32), weight(t.reshape(-1)).astype(np.float32)

    def decode_cells(self, acc: np.ndarray) -> PicturePacket | None:
        """One packet from its cells' weighted soft values summed over its frames ``(N_CELLS,)``."""
        llr = np.zeros(CODED_BITS, np.float32)
        np.add.at(llr, self._slot_bit, acc)
        llr = np.where(self._white == 1, -llr, llr)
        bits, metric = conv.decode(llr)
        got = self._unpack(bits)
        if got is None:
            return None
        scale = float(np.abs(llr).sum()) or 1.0
        return PicturePacket(got[0], got[1], float(metric) / scale)


def _lerp_matrix(centres: np.ndarray, n: int) -> np.ndarray:
    """(n, len(centres)) weights of linear interpolation between cell centres (held at the ends)."""
    x = np.arange(n, dtype=np.float64)
    idx = np.clip(np.searchsorted(centres, x) - 1, 0, len(centres) - 2)
    t = np.clip((x - centres[idx]) / (centres[idx + 1] - centres[idx]), 0.0, 1.0)
    m = np.zeros((n, len(centres)), np.float32)
    m[np.arange(n), idx] = 1 - t
    m[np.arange(n), idx + 1] = t
    return m


def _cell_mean_matrix(edges: np.ndarray, n: int) -> np.ndarray:
    """(cells, n): the mean over each cell's pixels."""
    m = np.zeros((len(edges) - 1, n), np.float64)
    for i in range(len(edges) - 1):
        m[i, edges[i]:edges[i + 1]] = 1.0 / max(1, edges[i + 1] - edges[i])
    return m


def active_box(y: np.ndarray) -> tuple[float, float, float, float]:
    """The picture inside black bars (letterbox, pillarbox): (x0, x1, y0, y1) as fractions."""
    h, w = y.shape
    sub = y[::4, ::4].astype(np.float32)
    rows_m, rows_s = sub.mean(axis=1), sub.std(axis=1)
    cols_m, cols_s = sub.mean(axis=0), sub.std(axis=0)

    def run(m, s):
        bar = (m < BAR_LUMA) & (s < BAR_SPREAD)
        a = 0
        while a < len(bar) // 3 and bar[a]:
            a += 1
        b = len(bar)
        while b > len(bar) * 2 // 3 and bar[b - 1]:
            b -= 1
        return a, b
    r0, r1 = run(rows_m, rows_s)
    c0, c1 = run(cols_m, cols_s)
    sh, sw = sub.shape
    return c0 / sw, c1 / sw, r0 / sh, r1 / sh


#: crops searched per edge (fractions of the active picture), for a crop-and-scale the receiver undoes
CROP_STEPS = (0.0, 0.01, 0.02)


def crop_boxes(active: tuple[float, float, float, float]) -> list[tuple[float, float, float, float]]:
    """Where the marked picture's full grid lies, per crop hypothesis, in this frame's fractions."""
    x0, x1, y0, y1 = active
    out = []
    for cl in CROP_STEPS:
        for cr in CROP_STEPS:
            for ct in CROP_STEPS:
                for cb in CROP_STEPS:
                    sx, sy = (x1 - x0) / (1 - cl - cr), (y1 - y0) / (1 - ct - cb)
                    out.append((x0 - cl * sx, x1 + cr * sx, y0 - ct * sy, y1 + cb * sy))
    return out


#: a window's alignment (the weighted soft values' mean magnitude against their chance level)
#: below this is not decoded (the Viterbi decoder runs only on windows that look marked)
GATE = 2.5


class PictureReceiver:
    """Frames in, packets out: finds the geometry, the packet phase and the dither set by itself.

    ``push(y)`` takes each frame's luma in order and returns a :class:`PicturePacket` when a
    packet ends on that frame and checks."""

    def __init__(self, modem: PictureModem, search_frames: int = FRAMES_PER_PACKET):
        self.m = modem
        self.box = None
        self.search_frames = search_frames
        self._cand: list | None = None
        self._acc: list[np.ndarray] = []          # per frame (DITHER_SETS, N_CELLS) weighted soft values
        self._w2: list[float] = []
        self.frame = -1
        self.phase: int | None = None
        self.decodes = 0

    def _find_geometry(self, y, table, tex) -> None:
        if self._cand is None:
            self._cand = [[b, 0.0] for b in crop_boxes(active_box(y))]
        for c in self._cand:                       # the texture of the uncropped grid ranks them all
            s, w = self.m.soft_cells(y, c[0], table, tex)
            # cells on their lattice have |cos| near 1, cells off it 2/pi on average, whatever the bits
            c[1] += float((np.abs(s) * w[None, :]).sum(axis=1).max() / max(float(w.sum()), 1e-9))
        if len(self._acc) + 1 >= self.search_frames:
            self.box = max(self._cand, key=lambda c: c[1])[0]
            self._cand = None

    def push(self, y: np.ndarray) -> PicturePacket | None:
        self.frame += 1
        table = integral(y)
        if self.box is None:
            box = crop_boxes(active_box(y))[0]
            tex = cell_texture(y, box)
            self._find_geometry(y, table, tex)
        else:
            box, tex = self.box, None
        s, w = self.m.soft_cells(y, box, table, tex)
        self._acc.append(s * w[None, :])
        self._w2.append(float((w * w).sum()))
        rep = self.m.repeat
        n = FRAMES_PER_PACKET * rep
        if len(self._acc) > n:
            self._acc.pop(0)
            self._w2.pop(0)
        if len(self._acc) < n:
            return None
        if self.phase is not None and (self.frame + 1) % n != self.phase:
            return None
        skip = RAMP_FRAMES * rep                   # the mark still moving from the last packet's lattice
        acc = np.sum(self._acc[skip:], axis=0)
        w2 = float(np.sum(self._w2[skip:]))
        for d in np.argsort([-_alignment(acc[k:k + 1], w2) for k in range(DITHER_SETS)]):
            if _alignment(acc[d:d + 1], w2) < GATE:
                continue
            self.decodes += 1
            p = self.m.decode_cells(acc[d])
            if p is not None and p.counter % DITHER_SETS == d:
                self.phase = (self.frame + 1) % n
                return PicturePacket(p.payload, p.counter, p.metric, self.frame)
        return None


def _alignment(acc: np.ndarray, w2: float) -> float:
    """How far the summed soft values stand above chance (≈ 1 unmarked, much larger when marked):
    the sum of squares against its expectation under random lattice phases (E cos² = 1/2)."""
    return float((acc.astype(np.float64) ** 2).sum() / max(0.5 * w2 * acc.shape[0], 1e-9))
