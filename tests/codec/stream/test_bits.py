import pytest

from codec.errors import StreamError
from codec.stream.bits import BitReader, BitWriter


def test_bits_round_trip_most_significant_first():
    w = BitWriter()
    w.bits(0b101, 3)
    w.bits(0xABCD, 16)
    w.bit(1)
    data = w.getvalue()
    assert data[0] == 0b10110101  # 101 then the top of 0xABCD
    r = BitReader(data)
    assert r.bits(3) == 0b101 and r.bits(16) == 0xABCD and r.bit() == 1


def test_reader_gives_zeros_past_the_end_then_stops():
    r = BitReader(b"\xff", slack=8)
    assert r.bits(8) == 0xFF
    assert r.bits(8) == 0
    with pytest.raises(StreamError):
        r.bit()


def test_writer_refuses_values_that_do_not_fit():
    with pytest.raises(ValueError):
        BitWriter().bits(8, 3)
