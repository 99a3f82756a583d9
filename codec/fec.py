"""Error detection and correction shared by the stream and the carriers.

- CRC-16/CCITT-FALSE (``crc16``) and CRC-32/ISO-HDLC (``crc32``) for checks;
- Reed–Solomon over GF(2^8) (reedsolo, primitive polynomial 0x11d, fcr 0,
  generator 2), correcting t = nsym/2 byte errors, or nsym erasures;
- a block interleaver, so a burst of carrier errors is spread over several
  codewords.

Symmetric pairs: ``rs_encode(data, nsym) -> codeword`` and
``rs_decode(codeword, nsym, erasures) -> (data, n_corrected)``.
"""

from __future__ import annotations

import binascii
import zlib
from functools import lru_cache
from typing import Sequence

import reedsolo

from .errors import StreamError

RS_PRIM = 0x11D
RS_FCR = 0
RS_GENERATOR = 2
RS_MAX_CODEWORD = 255


def crc16(data: bytes, init: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor."""
    return binascii.crc_hqx(data, init)


def crc32(data: bytes) -> int:
    """CRC-32 (ISO-HDLC, as zlib and Ethernet)."""
    return zlib.crc32(data) & 0xFFFFFFFF


@lru_cache(maxsize=64)
def _codec(nsym: int) -> reedsolo.RSCodec:
    return reedsolo.RSCodec(nsym, nsize=RS_MAX_CODEWORD, fcr=RS_FCR, prim=RS_PRIM, generator=RS_GENERATOR)


def rs_encode(data: bytes, nsym: int) -> bytes:
    """Append nsym Reed–Solomon parity bytes; len(data) + nsym must be <= 255."""
    if len(data) + nsym > RS_MAX_CODEWORD:
        raise ValueError(f"RS codeword of {len(data) + nsym} bytes exceeds {RS_MAX_CODEWORD}")
    return bytes(_codec(nsym).encode(bytes(data)))


def rs_decode(codeword: bytes, nsym: int, erasures: Sequence[int] = ()) -> tuple[bytes, int]:
    """Correct and strip the parity. Returns (data, number of corrected bytes).

    Raises StreamError when the codeword has more errors than the code can fix
    (2·errors + erasures > nsym).
    """
    if len(codeword) <= nsym:
        raise StreamError(f"RS codeword of {len(codeword)} bytes is shorter than its parity ({nsym})")
    try:
        data, _full, errata = _codec(nsym).decode(bytes(codeword), erase_pos=list(erasures) or None)
    except reedsolo.ReedSolomonError as e:
        raise StreamError(f"uncorrectable codeword ({e})") from None
    return bytes(data), len(errata)


def interleave(blocks: Sequence[bytes]) -> bytes:
    """Column-wise interleave of equal-length blocks: byte j of every block, then j+1..."""
    if not blocks:
        return b""
    n = len(blocks[0])
    if any(len(b) != n for b in blocks):
        raise ValueError("interleave needs blocks of equal length")
    return bytes(b[j] for j in range(n) for b in blocks)


def deinterleave(data: bytes, n_blocks: int) -> list[bytes]:
    """Inverse of :func:`interleave`."""
    if n_blocks <= 0 or len(data) % n_blocks:
        raise StreamError(f"cannot deinterleave {len(data)} bytes into {n_blocks} blocks")
    return [bytes(data[i::n_blocks]) for i in range(n_blocks)]
