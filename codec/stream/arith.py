"""Arithmetic coding: the entropy coder of both stream layers.

The coder is the integer arithmetic coder of Witten, Neal and Cleary (CACM
30(6), 1987) with 32-bit registers: ``low``/``high`` start at 0 and
2^32 - 1, a symbol with cumulative frequencies [c_lo, c_hi) of ``total``
narrows them to

    r = high - low + 1
    high = low + (r * c_hi) // total - 1
    low  = low + (r * c_lo) // total

then the E1/E2/E3 renormalization shifts out settled bits (E3 counts
``pending`` opposite bits). ``finish`` writes ``pending + 1`` bits: 0 then
ones if low < 2^30, else 1 then zeros. The decoder reads zeros past the end.
Totals never exceed 2^16, which keeps every product exact within 48 bits.

Models on top of the coder, all bit-exact:

- ``FreqTable``: a static table of integer frequencies (every one >= 1);
- ``BitContext``: an adaptive binary model; P(1) in 1/4096, starting from a
  trained value, after each bit ``p += (4096 - p) >> 4`` (bit 1) or
  ``p -= p >> 4`` (bit 0), clamped to [31, 4065];
- unsigned integers: Exp-Golomb order 0 (``n`` = bit length of v+1 minus 1,
  ``n`` ones then a zero, each prefix bit in its own adaptive context, the
  last context shared beyond ``len(ctx) - 1``, then the ``n`` low bits of v+1
  as equiprobable bits, most significant first), at most ``MAX_PREFIX``
  prefix ones;
- signed integers: a zero flag, a sign flag (1 = negative), then |v| - 1 as
  an unsigned integer.
"""

from __future__ import annotations

from typing import Sequence

from ..errors import StreamError
from .bits import BitReader, BitWriter

TOP = (1 << 32) - 1
HALF = 1 << 31
QUARTER = 1 << 30
THREE_Q = HALF + QUARTER
MAX_TOTAL = 1 << 16
PROB_BITS = 12
PROB_ONE = 1 << PROB_BITS
PROB_MIN, PROB_MAX = 31, PROB_ONE - 31
ADAPT_SHIFT = 4
MAX_PREFIX = 24


class FreqTable:
    """Static integer frequencies of symbols 0..n-1 (each >= 1, sum <= 2^16)."""
    __slots__ = ("freq", "cum", "total")

    def __init__(self, freq: Sequence[int]):
        f = [int(x) for x in freq]
        if not f or min(f) < 1 or sum(f) > MAX_TOTAL:
            raise ValueError("frequencies must be >= 1 and sum to at most 2^16")
        self.freq = f
        cum = [0]
        for x in f:
            cum.append(cum[-1] + x)
        self.cum = cum
        self.total = cum[-1]

    @classmethod
    def from_counts(cls, counts: Sequence[float], total: int = 4096) -> "FreqTable":
        """Scale counts to a table summing to about ``total`` (each >= 1): the trainer's rule."""
        s = float(sum(counts)) or 1.0
        return cls([max(1, int(round(c * (total - len(counts)) / s)) + 1) for c in counts])

    def bits(self, s: int) -> float:
        import math
        return -math.log2(self.freq[s] / self.total)


class BitContext:
    """Adaptive binary model: P(bit = 1) in 1/4096."""
    __slots__ = ("p",)

    def __init__(self, p1: int = PROB_ONE // 2):
        self.p = min(PROB_MAX, max(PROB_MIN, int(p1)))

    def update(self, b: int) -> None:
        if b:
            self.p = min(PROB_MAX, self.p + ((PROB_ONE - self.p) >> ADAPT_SHIFT))
        else:
            self.p = max(PROB_MIN, self.p - (self.p >> ADAPT_SHIFT))


class Encoder:
    __slots__ = ("low", "high", "pending", "w")

    def __init__(self) -> None:
        self.low, self.high, self.pending = 0, TOP, 0
        self.w = BitWriter()

    def _encode(self, c_lo: int, c_hi: int, total: int) -> None:
        low, high = self.low, self.high
        r = high - low + 1
        high = low + (r * c_hi) // total - 1
        low = low + (r * c_lo) // total
        w = self.w
        while True:
            if high < HALF:
                w.bit(0)
                for _ in range(self.pending):
                    w.bit(1)
                self.pending = 0
            elif low >= HALF:
                w.bit(1)
                for _ in range(self.pending):
                    w.bit(0)
                self.pending = 0
                low -= HALF
                high -= HALF
            elif low >= QUARTER and high < THREE_Q:
                self.pending += 1
                low -= QUARTER
                high -= QUARTER
            else:
                break
            low <<= 1
            high = (high << 1) | 1
        self.low, self.high = low, high

    # --- models -----------------------------------------------------------
    def symbol(self, table: FreqTable, s: int) -> None:
        self._encode(table.cum[s], table.cum[s + 1], table.total)

    def uniform(self, v: int, n: int) -> None:
        """v in [0, n), all equally likely (n <= 2^16)."""
        if not 0 <= v < n:
            raise ValueError(f"{v} outside [0, {n})")
        self._encode(v, v + 1, n)

    def bit(self, ctx: BitContext, b: int) -> None:
        p0 = PROB_ONE - ctx.p
        if b:
            self._encode(p0, PROB_ONE, PROB_ONE)
        else:
            self._encode(0, p0, PROB_ONE)
        ctx.update(b)

    def raw(self, b: int) -> None:
        self._encode(b, b + 1, 2)

    def uint(self, v: int, ctx: Sequence[BitContext]) -> None:
        if v < 0:
            raise ValueError(f"negative value {v} for an unsigned field")
        x = v + 1
        n = x.bit_length() - 1
        if n > MAX_PREFIX:
            raise ValueError(f"{v} is too large for the stream's integers (< 2^{MAX_PREFIX})")
        last = len(ctx) - 1
        for i in range(n):
            self.bit(ctx[min(i, last)], 1)
        if n < MAX_PREFIX:
            self.bit(ctx[min(n, last)], 0)
        for i in range(n - 1, -1, -1):
            self.raw((x >> i) & 1)

    def sint(self, v: int, zero: BitContext, sign: BitContext, mag: Sequence[BitContext]) -> None:
        self.bit(zero, 1 if v == 0 else 0)
        if v == 0:
            return
        self.bit(sign, 1 if v < 0 else 0)
        self.uint(abs(v) - 1, mag)

    def finish(self) -> bytes:
        self.pending += 1
        w = self.w
        if self.low < QUARTER:
            w.bit(0)
            for _ in range(self.pending):
                w.bit(1)
        else:
            w.bit(1)
            for _ in range(self.pending):
                w.bit(0)
        return w.getvalue()


class Decoder:
    __slots__ = ("low", "high", "value", "r")

    def __init__(self, data: bytes, slack: int = 64) -> None:
        self.r = BitReader(data, slack)
        self.low, self.high = 0, TOP
        self.value = self.r.bits(32)

    def _target(self, total: int) -> int:
        r = self.high - self.low + 1
        return ((self.value - self.low + 1) * total - 1) // r

    def _consume(self, c_lo: int, c_hi: int, total: int) -> None:
        low, high, value = self.low, self.high, self.value
        r = high - low + 1
        high = low + (r * c_hi) // total - 1
        low = low + (r * c_lo) // total
        rd = self.r
        while True:
            if high < HALF:
                pass
            elif low >= HALF:
                low -= HALF
                high -= HALF
                value -= HALF
            elif low >= QUARTER and high < THREE_Q:
                low -= QUARTER
                high -= QUARTER
                value -= QUARTER
            else:
                break
            low <<= 1
            high = (high << 1) | 1
            value = (value << 1) | rd.bit()
        self.low, self.high, self.value = low, high, value

    def symbol(self, table: FreqTable) -> int:
        t = self._target(table.total)
        cum = table.cum
        lo, hi = 0, len(cum) - 2
        while lo < hi:  # largest s with cum[s] <= t
            mid = (lo + hi + 1) >> 1
            if cum[mid] <= t:
                lo = mid
            else:
                hi = mid - 1
        self._consume(cum[lo], cum[lo + 1], table.total)
        return lo

    def uniform(self, n: int) -> int:
        v = self._target(n)
        if v >= n:  # cannot happen with a consistent state; guard anyway
            raise StreamError("corrupt arithmetic-coded data")
        self._consume(v, v + 1, n)
        return v

    def bit(self, ctx: BitContext) -> int:
        p0 = PROB_ONE - ctx.p
        b = 1 if self._target(PROB_ONE) >= p0 else 0
        if b:
            self._consume(p0, PROB_ONE, PROB_ONE)
        else:
            self._consume(0, p0, PROB_ONE)
        ctx.update(b)
        return b

    def raw(self) -> int:
        b = self._target(2)
        self._consume(b, b + 1, 2)
        return b

    def uint(self, ctx: Sequence[BitContext]) -> int:
        last = len(ctx) - 1
        n = 0
        while n < MAX_PREFIX and self.bit(ctx[min(n, last)]):
            n += 1
        x = 1
        for _ in range(n):
            x = (x << 1) | self.raw()
        return x - 1

    def sint(self, zero: BitContext, sign: BitContext, mag: Sequence[BitContext]) -> int:
        if self.bit(zero):
            return 0
        neg = self.bit(sign)
        m = self.uint(mag) + 1
        return -m if neg else m

    @property
    def overrun(self) -> int:
        return self.r.overrun
