import random

import pytest

from codec.errors import StreamError
from codec.stream.arith import BitContext, Decoder, Encoder, FreqTable


def _ops(seed, n):
    rnd = random.Random(seed)
    t = FreqTable([5, 100, 3, 900, 1])
    ops = []
    for _ in range(n):
        k = rnd.randrange(5)
        if k == 0:
            ops.append((k, rnd.choices(range(5), weights=t.freq)[0]))
        elif k == 1:
            ops.append((k, int(rnd.random() < 0.9)))
        elif k == 2:
            ops.append((k, int(rnd.gauss(0, 40))))
        elif k == 3:
            ops.append((k, rnd.randrange(1000)))
        else:
            ops.append((k, rnd.randrange(2)))
    return t, ops


def _run(coder, t, ops, enc):
    ctx, z, s, m = BitContext(3000), BitContext(3500), BitContext(), [BitContext() for _ in range(3)]
    out = []
    for k, v in ops:
        if k == 0:
            out.append(coder.symbol(t, v) if enc else coder.symbol(t))
        elif k == 1:
            out.append(coder.bit(ctx, v) if enc else coder.bit(ctx))
        elif k == 2:
            out.append(coder.sint(v, z, s, m) if enc else coder.sint(z, s, m))
        elif k == 3:
            out.append(coder.uniform(v, 1000) if enc else coder.uniform(1000))
        else:
            out.append(coder.raw(v) if enc else coder.raw())
    return out


@pytest.mark.parametrize("seed", range(30))
def test_every_model_decodes_what_was_encoded(seed):
    t, ops = _ops(seed, random.Random(seed).randrange(0, 300))
    e = Encoder()
    _run(e, t, ops, True)
    data = e.finish()
    assert _run(Decoder(data), t, ops, False) == [v for _, v in ops]


def test_a_likely_bit_costs_a_fraction_of_a_bit():
    e = Encoder()
    ctx = BitContext(2048)
    for _ in range(2000):
        e.bit(ctx, 0)
    assert len(e.finish()) * 8 < 2000 * 0.1


def test_garbage_decodes_or_raises_stream_error_only():
    rnd = random.Random(5)
    t = FreqTable([1, 2, 3, 4])
    for _ in range(200):
        d = Decoder(bytes(rnd.randrange(256) for _ in range(rnd.randrange(0, 6))), slack=40)
        try:
            for _ in range(100):
                d.symbol(t)
                d.uint([BitContext(4000)])
        except StreamError:
            pass


def test_frequency_tables_reject_zero_frequencies():
    with pytest.raises(ValueError):
        FreqTable([1, 0, 2])
