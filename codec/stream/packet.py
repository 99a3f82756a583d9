"""Packets: the unit every carrier transports, with CRC, cross-packet FEC and a MAC.

input (writer): a packet type, flags, sequence number, programme time and a
payload; output: bytes. ``parse`` takes any bytes and returns a Packet or
raises StreamError (nothing else, no allocation beyond the 262-byte packet).

Layout (``docs/stream.md``), big-endian, bit 7 = most significant::

    byte 0    bits 7-5 format version (1) | bits 4-2 type | bits 1-0 flags
    byte 1    sequence number (per layer, mod 256)
    byte 2-3  programme time, 10 ms ticks mod 65536 (wraps every 655.36 s)
    byte 4    payload length N (0..255)
    5..5+N-1  payload
    last 2    CRC-16/CCITT-FALSE of bytes 0..4+N

Types: 0 K (flags: timing model), 1 P (flags: 0 synthesized, 1 human
motion), 2 FEC parity, 3 MAC; 4-7 reserved (rejected).

FEC (type 2): the k data packets of a group (consecutive sequence numbers of
one layer) are rows, zero-padded to the longest; every byte column is a
systematic Reed-Solomon codeword over GF(2^8) (``codec.fec``: 0x11d, fcr 0,
generator 2) of k data and m parity bytes; parity packet j carries row j of
the parity. Its header's sequence number is the group's first, its time the
first packet's; payload: byte 0 = layer << 6 | j << 3 | (m - 1), byte 1 =
a << 7 | k (a = 1: an authentication tag follows), [the 8-byte tag], then
the parity row. Any m of the k + m packets lost are restored.

MAC: an 8-byte tag, BLAKE2b (digest 8, key = the broadcaster's key, person
``cuecast-mac``) over the k data packets' bytes in sequence order. With FEC
it rides in every parity packet of the group (lost only when all of them
are); without FEC in a MAC packet (type 3): sequence number = the group's
first, payload: byte 0 = layer << 6, byte 1 = k, then the tag.
"""

from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass
from typing import Iterator, Sequence

from .. import fec
from ..errors import StreamError

FORMAT_VERSION = 1
T_K, T_P, T_PARITY, T_MAC = 0, 1, 2, 3
TYPE_NAMES = {T_K: "K", T_P: "P", T_PARITY: "parity", T_MAC: "MAC"}
LAYERS = (T_K, T_P)
HEADER_BYTES = 5
CRC_BYTES = 2
OVERHEAD = HEADER_BYTES + CRC_BYTES
MAX_PAYLOAD = 255
MAX_PACKET = OVERHEAD + MAX_PAYLOAD
TIME_MOD = 1 << 16      #: programme time wraps (ticks of 10 ms)
SEQ_MOD = 1 << 8
TICK_MS = 10
MAC_BYTES = 8
MAC_PERSON = b"cuecast-mac"
MAX_GROUP = 32
MAX_PARITY = 8


@dataclass(frozen=True)
class Packet:
    ptype: int
    seq: int
    time: int           #: 10 ms ticks mod 2^16
    payload: bytes
    flags: int = 0

    def to_bytes(self) -> bytes:
        if not (0 <= self.ptype < 8 and 0 <= self.flags < 4 and 0 <= self.seq < SEQ_MOD
                and 0 <= self.time < TIME_MOD):
            raise ValueError(f"packet field out of range: {self}")
        if len(self.payload) > MAX_PAYLOAD:
            raise StreamError(f"payload of {len(self.payload)} bytes exceeds {MAX_PAYLOAD}; use shorter windows")
        head = bytes([(FORMAT_VERSION << 5) | (self.ptype << 2) | self.flags, self.seq,
                      self.time >> 8, self.time & 0xFF, len(self.payload)])
        body = head + bytes(self.payload)
        return body + fec.crc16(body).to_bytes(2, "big")

    @property
    def size(self) -> int:
        return OVERHEAD + len(self.payload)


def time_field(ms: int) -> int:
    return (int(ms) // TICK_MS) % TIME_MOD


def unwrap(field: int, ref_ticks: int, mod: int = TIME_MOD) -> int:
    """The value congruent to ``field`` nearest to ``ref_ticks`` (wrap-around)."""
    d = (field - ref_ticks) % mod
    if d >= mod // 2:
        d -= mod
    return ref_ticks + d


def parse(data: bytes) -> Packet:
    """Bytes of exactly one packet -> Packet; StreamError on anything malformed."""
    n = len(data)
    if n < OVERHEAD:
        raise StreamError(f"packet of {n} bytes is shorter than the {OVERHEAD}-byte minimum")
    if n > MAX_PACKET:
        raise StreamError(f"packet of {n} bytes is longer than the {MAX_PACKET}-byte maximum")
    b0 = data[0]
    ver, ptype, flags = b0 >> 5, (b0 >> 2) & 7, b0 & 3
    plen = data[4]
    if OVERHEAD + plen != n:
        raise StreamError(f"packet length field says {plen} payload bytes, packet has {n - OVERHEAD}")
    if fec.crc16(bytes(data[:n - 2])) != int.from_bytes(data[n - 2:], "big"):
        raise StreamError("packet CRC mismatch (damaged in transit)")
    if ver != FORMAT_VERSION:
        raise StreamError(f"stream format version {ver} is not supported (this cuecast reads {FORMAT_VERSION}); "
                          f"update the decoder")
    if ptype not in TYPE_NAMES:
        raise StreamError(f"reserved packet type {ptype}")
    return Packet(ptype, data[1], (data[2] << 8) | data[3], bytes(data[5:n - 2]), flags)


def split(data: bytes) -> Iterator[tuple[int, Packet | None]]:
    """A byte stream of packets back to back -> (offset, Packet); on damage, (offset, None) and
    a search for the next offset where a packet checks (length and CRC)."""
    i, n = 0, len(data)
    bad_from = None
    while i + OVERHEAD <= n:
        plen = data[i + 4]
        end = i + OVERHEAD + plen
        try:
            p = parse(data[i:end]) if end <= n else None
        except StreamError:
            p = None
        if p is None:
            if bad_from is None:
                bad_from = i
                yield i, None
            i += 1
            continue
        bad_from = None
        yield i, p
        i = end
    if i < n and bad_from is None:
        yield i, None


# --- FEC over packet groups -------------------------------------------------------------

def parity_packets(layer: int, group: Sequence[bytes], first_seq: int, time: int, m: int,
                   tag: bytes | None = None) -> list[Packet]:
    """m parity packets for the k packets (bytes) of a group (with the group's MAC tag, if given)."""
    k = len(group)
    if not (1 <= k <= MAX_GROUP and 1 <= m <= MAX_PARITY):
        raise ValueError(f"FEC group of {k} + {m} packets is outside 1..{MAX_GROUP} + 1..{MAX_PARITY}")
    width = max(len(g) for g in group)
    head = 2 + (MAC_BYTES if tag else 0)
    if width + head > MAX_PAYLOAD:
        raise StreamError(f"packets of {width} bytes are too long for a parity packet")
    rows = [bytes(g) + bytes(width - len(g)) for g in group]
    par = [bytearray(width) for _ in range(m)]
    for c in range(width):
        cw = fec.rs_encode(bytes(r[c] for r in rows), m)
        for j in range(m):
            par[j][c] = cw[k + j]
    a = 0x80 if tag else 0
    return [Packet(T_PARITY, first_seq % SEQ_MOD, time,
                   bytes([(layer << 6) | (j << 3) | (m - 1), a | k]) + (tag or b"") + bytes(par[j]))
            for j in range(m)]


def parity_info(p: Packet) -> tuple[int, int, int, int, bytes, bytes | None]:
    """(layer, j, m, k, parity row, tag or None) of a parity packet; StreamError when inconsistent."""
    if p.ptype != T_PARITY or len(p.payload) < 3:
        raise StreamError("not a parity packet")
    b0, b1 = p.payload[0], p.payload[1]
    layer, j, m = b0 >> 6, (b0 >> 3) & 7, (b0 & 7) + 1
    k, has_tag = b1 & 0x7F, b1 >> 7
    if layer not in LAYERS or not (1 <= k <= MAX_GROUP) or j >= m:
        raise StreamError(f"parity packet with layer {layer}, index {j} of {m}, group of {k}")
    if has_tag:
        if len(p.payload) < 3 + MAC_BYTES:
            raise StreamError("parity packet too short for its tag")
        return layer, j, m, k, p.payload[2 + MAC_BYTES:], p.payload[2:2 + MAC_BYTES]
    return layer, j, m, k, p.payload[2:], None


def restore(rows: dict[int, bytes], parity: dict[int, bytes], k: int, m: int) -> dict[int, bytes]:
    """Missing data rows of a group from the rows and parity rows received.

    rows: index (0..k-1) -> packet bytes; parity: j -> parity row. Returns the
    restored rows (packet bytes, padding removed); StreamError when more than
    m of the k + m are missing.
    """
    missing = [i for i in range(k) if i not in rows]
    if not missing:
        return {}
    lost = missing + [k + j for j in range(m) if j not in parity]
    if len(lost) > m or not parity:
        raise StreamError(f"FEC group: {len(lost)} of {k + m} packets missing, the code restores {m}")
    width = max(len(r) for r in parity.values())
    if any(len(r) != width for r in parity.values()) or any(len(r) > width for r in rows.values()):
        raise StreamError("FEC group: parity rows and packets disagree in length")
    full = {i: bytes(r) + bytes(width - len(r)) for i, r in rows.items()}
    out = {i: bytearray(width) for i in missing}
    for c in range(width):
        cw = bytes([full[i][c] if i in full else 0 for i in range(k)] +
                   [parity[j][c] if j in parity else 0 for j in range(m)])
        data, _ = fec.rs_decode(cw, m, erasures=lost)
        for i in missing:
            out[i][c] = data[i]
    res = {}
    for i, r in out.items():
        n = OVERHEAD + r[4] if len(r) >= OVERHEAD else 0
        if n < OVERHEAD or n > len(r):
            raise StreamError("FEC group: a restored packet has an impossible length")
        res[i] = bytes(r[:n])
    return res


# --- MAC ------------------------------------------------------------------------------------

def mac_tag(key: bytes, group: Sequence[bytes]) -> bytes:
    h = hashlib.blake2b(digest_size=MAC_BYTES, key=key[:64], person=MAC_PERSON)
    for g in group:
        h.update(g)
    return h.digest()


def mac_packet(key: bytes, layer: int, group: Sequence[bytes], first_seq: int, time: int) -> Packet:
    return Packet(T_MAC, first_seq % SEQ_MOD, time, bytes([layer << 6, len(group)]) + mac_tag(key, group))


def mac_info(p: Packet) -> tuple[int, int, bytes]:
    if p.ptype != T_MAC or len(p.payload) != 2 + MAC_BYTES:
        raise StreamError("malformed MAC packet")
    layer, k = p.payload[0] >> 6, p.payload[1]
    if layer not in LAYERS or not (1 <= k <= MAX_GROUP):
        raise StreamError(f"MAC packet with layer {layer}, group of {k}")
    return layer, k, p.payload[2:]


def layer_of(p: Packet) -> int | None:
    """The layer (T_K, T_P) a data, parity or MAC packet serves; None when its header is damaged."""
    try:
        if p.ptype == T_PARITY:
            return parity_info(p)[0]
        if p.ptype == T_MAC:
            return mac_info(p)[0]
    except StreamError:
        return None
    return p.ptype if p.ptype in LAYERS else None


def mac_ok(key: bytes, group: Sequence[bytes], tag: bytes) -> bool:
    return hmac.compare_digest(mac_tag(key, group), tag)
