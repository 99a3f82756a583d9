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
  (a slate, a sky) gets none, and the receiver weights each soft value by
  the texture it sees.
- **A mark that stands still.** Each cell gets one offset for the whole
  packet, chosen so that the cell's value *averaged over the packet's frames*
  (after the ramp) lands on its bit's lattice: the picture moves, the mark
  does not (a codec keeps what stands still in its skipped and predicted
  blocks), and it changes only between packets, ramping over
  ``RAMP_FRAMES`` frames.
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
FRAMES_PER_PACKET = 25
PAYLOAD_BYTES = 16
HEADER_BITS = 24
CRC_BITS = 32
INFO_BITS = HEADER_BITS + 8 * PAYLOAD_BYTES + CRC_BITS              # 184
CODED_BITS = conv.n_coded(INFO_BITS)                                 # 380
SLOTS = N_CELLS                                                      # 576
DITHER_SETS = 2
#: frames over which a cell's offset moves from one packet's to the next (linearly): the receiver
#: leaves them out of a packet's average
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


def box_means(y: np.ndarray, box=(0.0, 1.0, 0.0, 1.0)) -> np.ndarray:
    """Cell values ``(GY, GX)``: the mean of every pixel of each cell of ``box`` (x0, x1, y0, y1 as
    fractions of the frame; cells outside the frame are cut to it, an empty cell is 0)."""
    h, w = y.shape
    x0, x1, y0, y1 = box
    ex, ey = _edges(w, GX, x0, x1), _edges(h, GY, y0, y1)
    return _sums(y, ex, ey) / np.maximum(np.outer(np.diff(ey), np.diff(ex)), 1).astype(np.float32)


def _sums(y: np.ndarray, ex: np.ndarray, ey: np.ndarray) -> np.ndarray:
    """Sums of y over the cells between edges ``ex`` (columns) and ``ey`` (rows), float32."""
    rows = np.add.reduceat(y, np.minimum(ey[:-1], y.shape[0] - 1), axis=0, dtype=np.uint32)
    rows[np.diff(ey) == 0] = 0
    out = np.add.reduceat(rows, np.minimum(ex[:-1], y.shape[1] - 1), axis=1)
    out[:, np.diff(ex) == 0] = 0
    return out.astype(np.float32)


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
    h, w = y.shape
    if box == (0.0, 1.0, 0.0, 1.0) and h % GY == 0 and w % GX == 0:     # whole cells: one reshape
        means = y.reshape(GY, h // GY, GX, w // GX).mean(axis=(1, 3), dtype=np.float64).astype(np.float32)
        return means, cell_texture(y, box)
    return box_means(y, box), cell_texture(y, box)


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
        # the field is smooth (cells of 60 px at 1080p): made on a grid of q x q pixel blocks, in whole
        # luma levels with a 4x4 ordered dither (the cell means stay right on average)
        self._q = next(q for q in (4, 2, 1) if width % q == 0 and height % q == 0)
        gh, gw = height // self._q, width // self._q
        ey, ex = _edges(gh, GY), _edges(gw, GX)
        self._lerp = (_lerp_matrix((ey[:-1] + ey[1:]) / 2.0 - 0.5, gh), _lerp_matrix((ex[:-1] + ex[1:]) / 2.0 - 0.5, gw))
        self._cmean = (_cell_mean_matrix(ey, gh).astype(np.float32), _cell_mean_matrix(ex, gw).astype(np.float32))
        bayer = np.array([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]], np.float32) / 16
        self._bayer = np.tile(bayer, (gh // 4 + 1, gw // 4 + 1))[:gh, :gw]
        self._prev_field = np.zeros((gh, gw), np.float32)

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
    def packet_frames(self) -> int:
        """Frames one packet spans at this frame rate."""
        return FRAMES_PER_PACKET * self.repeat

    def embed_packet(self, ys: list[np.ndarray], payload: bytes | None, counter: int) -> list[np.ndarray]:
        """The frames of packet ``counter`` (luma planes, uint8, ``packet_frames()`` of them, fewer at
        the end of a programme), marked. Each cell gets one offset for the whole packet, chosen so
        that the cell's value averaged over the packet's frames after the ramp lands on its bit's
        lattice; the offset ramps from the last packet's over RAMP_FRAMES (× repeat) frames.
        ``payload`` None (or a packet cut short) ramps the mark out."""
        ramp = RAMP_FRAMES * self.repeat
        field = np.zeros_like(self._prev_field)
        if payload is not None and len(ys) == self.packet_frames():
            stats = [cell_stats(y) for y in ys[ramp:]]
            means = np.mean([m for m, _ in stats], axis=0)
            w = weight(np.mean([t for _, t in stats], axis=0))
            bits = self.coded_bits(payload, counter)[self._slot_bit].reshape(GY, GX)
            off = self._dither[counter % DITHER_SETS].reshape(GY, GX) + bits * (STEP / 2)
            q = np.round((means - off) / STEP) * STEP + off
            field = self._field((DC_ALPHA * (q - means) * w).astype(np.float32), w)
        out = []
        for j, y in enumerate(ys):
            a = min(1.0, (j + 1) / ramp)
            out.append(self._add(y, self._prev_field * (1 - a) + field * a))
        self._prev_field = field
        return out

    def _field(self, target: np.ndarray, w: np.ndarray, rounds: int = 4) -> np.ndarray:
        """The mark on the block grid whose cell means are ``target``: cell offsets interpolated
        bilinearly between cell centres and faded by the interpolated weight (exactly 0 in flat
        areas and nearly so at their edges), the offsets refined so each cell's mean is its target."""
        (ly, lx), (cy, cx) = self._lerp, self._cmean
        fade = ly @ w.astype(np.float32) @ lx.T
        on = w > 0
        d = target.copy()
        for _ in range(rounds):
            f = (ly @ d @ lx.T) * fade
            d = np.clip(d + np.where(on, target - cy @ f @ cx.T, 0.0), -STEP, STEP).astype(np.float32)
        return (ly @ d @ lx.T) * fade

    def _add(self, y: np.ndarray, field: np.ndarray) -> np.ndarray:
        """y + the field (on the block grid), in whole luma levels by the ordered dither."""
        if not field.any():
            return y.copy()
        q = self._q
        f = np.floor(field + self._bayer).astype(np.int16)
        out = y.astype(np.int16)
        out += np.repeat(np.repeat(f, q, axis=0), q, axis=1) if q > 1 else f
        np.clip(out, 0, 255, out=out)
        return out.astype(np.uint8)

    # -- detection -------------------------------------------------------------------------
    def soft_cells(self, y: np.ndarray, box=(0.0, 1.0, 0.0, 1.0), tex: np.ndarray | None = None):
        """(soft values (DITHER_SETS, N_CELLS), one per dither set, and weights (N_CELLS,)) of one frame
        (``tex``: its cell texture, when already at hand)."""
        m = box_means(y, box).reshape(-1)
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
    """Where the marked picture's full grid lies, per crop hypothesis (left, right, top, bottom crops
    from CROP_STEPS, the horizontal pair outer), in this frame's fractions."""
    return [(x0, x1, y0, y1) for x0, x1 in _spans(active[0], active[1]) for y0, y1 in _spans(active[2], active[3])]


def _spans(a: float, b: float) -> list[tuple[float, float]]:
    out = []
    for c0 in CROP_STEPS:
        for c1 in CROP_STEPS:
            s = (b - a) / (1 - c0 - c1)
            out.append((a - c0 * s, b + c1 * s))
    return out


def hypothesis_means(y: np.ndarray, active) -> np.ndarray:
    """Cell values ``(len(crop_boxes), N_CELLS)`` of every crop hypothesis, exact: the rows are
    summed once per vertical span, the columns of those sums once per horizontal span."""
    h, w = y.shape
    xs, ys = _spans(active[0], active[1]), _spans(active[2], active[3])
    out = np.empty((len(xs) * len(ys), N_CELLS), np.float32)
    for j, (y0, y1) in enumerate(ys):
        ey = _edges(h, GY, y0, y1)
        rows = np.add.reduceat(y, np.minimum(ey[:-1], h - 1), axis=0, dtype=np.uint32)
        rows[np.diff(ey) == 0] = 0
        for i, (x0, x1) in enumerate(xs):
            ex = _edges(w, GX, x0, x1)
            sums = np.add.reduceat(rows, np.minimum(ex[:-1], w - 1), axis=1)
            sums[:, np.diff(ex) == 0] = 0
            cnt = np.maximum(np.outer(np.diff(ey), np.diff(ex)), 1)
            out[i * len(ys) + j] = (sums / cnt).reshape(-1)
    return out


#: a window whose cells sit no closer to this key's lattices than this (weighted mean |cos|: 2/π
#: ≈ 0.64 off the lattice, 1 on it) is not decoded: the Viterbi decoder runs only where a mark may be
GATE = 0.66
#: packets' worth of frames the receiver searches the geometry and phase on
SEARCH_PACKETS = 2


class PictureReceiver:
    """Frames in, packets out: finds the geometry, the packet phase and the dither set by itself.

    ``push(y)`` takes each frame's luma in order and returns the packets (a list, most often
    empty) that end on that frame and check. The receiver averages each cell's value over the
    packet's frames after the ramp and reads the bits off the lattices. For its first
    ``SEARCH_PACKETS`` packets' frames it keeps the cell values of every crop hypothesis, then
    takes the hypothesis and packet phase whose averages sit best on a lattice, and reads the
    packets of those frames too."""

    def __init__(self, modem: PictureModem):
        self.m = modem
        self.box = None
        self._hyp: list | None = None             # crop boxes while searching
        self._hyp_means: list[np.ndarray] = []    # per frame: (hypotheses, N_CELLS)
        self._means: list[np.ndarray] = []        # per frame: cell values (N_CELLS,) in the chosen box
        self._tex: list[np.ndarray] = []
        self.frame = -1
        self.phase: int | None = None
        self.decodes = 0

    def _window(self, means: list[np.ndarray], tex: list[np.ndarray]):
        skip = RAMP_FRAMES * self.m.repeat          # the mark still moving from the last packet's offsets
        mean = np.mean(means[skip:], axis=0)
        w = weight(np.mean(tex[skip:], axis=0))
        soft = np.cos(2 * np.pi * (mean[..., None, :] - self.m._dither) / STEP) * w[None, :]
        fit = np.abs(soft).sum(axis=-1) / max(float(w.sum()), 1e-9)
        return soft, fit

    def _decode(self, means, tex) -> PicturePacket | None:
        soft, fit = self._window(means, tex)
        for d in np.argsort(-fit):
            if fit[d] < GATE:
                continue
            self.decodes += 1
            p = self.m.decode_cells(soft[d])
            if p is not None and p.counter % DITHER_SETS == d:
                return p
        return None

    def _choose_geometry(self) -> list[PicturePacket]:
        """The crop hypothesis and phase whose window averages fit best; the packets they give."""
        n = self.m.packet_frames()
        hm = np.stack(self._hyp_means)                 # (frames, hypotheses, cells)
        best = (-1.0, 0, 0)
        for end in range(n - 1, len(hm)):
            _soft, fit = self._window(list(hm[end - n + 1:end + 1]), self._tex[end - n + 1:end + 1])
            f = fit.max(axis=-1)                       # (hypotheses,)
            h = int(np.argmax(f))
            if f[h] > best[0]:
                best = (float(f[h]), h, end)
        _f, h, end = best
        self.box = self._hyp[h]
        self.phase = (end + 1) % n
        start = self.frame - len(hm) + 1
        self._means = [m[h] for m in hm]
        out = []
        for e in range(n - 1, len(hm)):
            if (start + e + 1) % n == self.phase:
                p = self._decode(self._means[e - n + 1:e + 1], self._tex[e - n + 1:e + 1])
                if p is not None:
                    out.append(PicturePacket(p.payload, p.counter, p.metric, start + e))
        self._means, self._tex = self._means[-n:], self._tex[-n:]
        self._hyp, self._hyp_means = None, []
        return out

    def push(self, y: np.ndarray) -> list[PicturePacket]:
        self.frame += 1
        n = self.m.packet_frames()
        if self.box is None:
            if self._hyp is None:
                self._active = active_box(y)
                self._hyp = crop_boxes(self._active)
            self._tex.append(cell_texture(y, self._hyp[0]).reshape(-1))
            self._hyp_means.append(hypothesis_means(y, self._active))
            if len(self._hyp_means) >= SEARCH_PACKETS * n:
                return self._choose_geometry()
            return []
        self._means.append(box_means(y, self.box).reshape(-1))
        self._tex.append(cell_texture(y, self.box).reshape(-1))
        if len(self._means) > n:
            self._means.pop(0)
            self._tex.pop(0)
        if (self.frame + 1) % n != self.phase:
            return []
        p = self._decode(self._means, self._tex)
        return [PicturePacket(p.payload, p.counter, p.metric, self.frame)] if p is not None else []
