import numpy as np
import pytest

from codec.audiomark.convcode import conv_code_size, conv_decode_soft, conv_encode


def test_encode_decode_round_trip_without_errors():
    bits = np.random.default_rng(0).integers(0, 2, 200)
    coded = conv_encode(bits)
    assert len(coded) == conv_code_size(200)
    out, err = conv_decode_soft(2.0 * coded - 1)
    assert np.array_equal(out, bits) and err == 0.0


def test_soft_decoding_corrects_five_percent_flipped_bits_and_estimates_the_error():
    rng = np.random.default_rng(1)
    bits = rng.integers(0, 2, 240)
    coded = conv_encode(bits)
    flip = rng.random(len(coded)) < 0.05
    soft = (2.0 * coded - 1) * np.where(flip, -1, 1) * rng.uniform(0.3, 1.0, len(coded))
    out, err = conv_decode_soft(soft)
    assert np.array_equal(out, bits)
    assert abs(err - flip.mean()) < 0.02


def test_erased_values_count_as_no_information():
    bits = np.random.default_rng(2).integers(0, 2, 100)
    soft = 2.0 * conv_encode(bits) - 1
    soft[::4] = 0.0
    out, _ = conv_decode_soft(soft)
    assert np.array_equal(out, bits)


def test_a_truncated_codeword_is_refused():
    with pytest.raises(ValueError):
        conv_decode_soft(np.ones(7))
