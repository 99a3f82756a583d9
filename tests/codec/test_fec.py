import pytest

from codec import fec
from codec.errors import StreamError


def test_rs_corrects_up_to_half_its_parity():
    data = bytes(range(100))
    cw = bytearray(fec.rs_encode(data, 16))
    for i in (0, 7, 50, 99, 101, 110, 111, 115):
        cw[i] ^= 0x5A
    out, n = fec.rs_decode(bytes(cw), 16)
    assert out == data and n == 8


def test_rs_with_too_many_errors_raises_stream_error():
    data = bytes(range(50))
    cw = bytearray(fec.rs_encode(data, 4))
    for i in range(0, 30, 3):
        cw[i] ^= 0xFF
    with pytest.raises(StreamError):
        fec.rs_decode(bytes(cw), 4)


def test_rs_erasures_count_once():
    data = b"cuecast" * 10
    cw = bytearray(fec.rs_encode(data, 8))
    pos = [1, 2, 3, 4, 5, 6, 7, 8]
    for i in pos:
        cw[i] = 0
    assert fec.rs_decode(bytes(cw), 8, erasures=pos)[0] == data


def test_interleave_round_trips():
    blocks = [bytes([i] * 5) for i in range(4)]
    assert fec.deinterleave(fec.interleave(blocks), 4) == blocks


def test_crc_known_values():
    assert fec.crc16(b"123456789") == 0x29B1
    assert fec.crc32(b"123456789") == 0xCBF43926
