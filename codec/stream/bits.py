"""Bits: a bit writer and a bounded bit reader, most significant bit first.

input (writer): bits and unsigned fields; output: bytes, the last byte padded
with zero bits. The reader returns zero bits past the end of its data (the
arithmetic decoder needs a few) but only up to ``slack`` bits: any further
read raises StreamError, so a decoder fed garbage always stops.
"""

from __future__ import annotations

from ..errors import StreamError


class BitWriter:
    __slots__ = ("_buf", "_acc", "_n")

    def __init__(self) -> None:
        self._buf = bytearray()
        self._acc = 0   # pending bits, most significant first
        self._n = 0     # number of pending bits (< 8)

    def bit(self, b: int) -> None:
        self._acc = (self._acc << 1) | (b & 1)
        self._n += 1
        if self._n == 8:
            self._buf.append(self._acc)
            self._acc = 0
            self._n = 0

    def bits(self, value: int, n: int) -> None:
        """Write the n low bits of value, most significant first."""
        if value < 0 or value >> n:
            raise ValueError(f"{value} does not fit in {n} bits")
        for i in range(n - 1, -1, -1):
            self.bit((value >> i) & 1)

    @property
    def bit_length(self) -> int:
        return 8 * len(self._buf) + self._n

    def getvalue(self) -> bytes:
        if self._n:
            return bytes(self._buf) + bytes([(self._acc << (8 - self._n)) & 0xFF])
        return bytes(self._buf)


class BitReader:
    __slots__ = ("_data", "_pos", "_end", "_limit")

    def __init__(self, data: bytes, slack: int = 64) -> None:
        self._data = data
        self._pos = 0
        self._end = 8 * len(data)
        self._limit = self._end + slack

    def bit(self) -> int:
        p = self._pos
        if p < self._end:
            self._pos = p + 1
            return (self._data[p >> 3] >> (7 - (p & 7))) & 1
        if p >= self._limit:
            raise StreamError(f"truncated data: read past the end of {len(self._data)} bytes")
        self._pos = p + 1
        return 0

    def bits(self, n: int) -> int:
        v = 0
        for _ in range(n):
            v = (v << 1) | self.bit()
        return v

    @property
    def position(self) -> int:
        return self._pos

    @property
    def overrun(self) -> int:
        """Bits read past the end of the data (zeros)."""
        return max(0, self._pos - self._end)
