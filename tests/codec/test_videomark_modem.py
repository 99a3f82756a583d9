import numpy as np
import pytest
from PIL import Image

from codec.errors import WatermarkError
from codec.videomark import PAYLOAD_BYTES, VideoModem
from codec.videomark import params as P
from codec.videomark.synth import frames

KEY = b"test-key-videomark-0001"


def _picture(w, h, seed=0):
    return next(iter(frames(w, h, 1, 25, seed=seed)))[0].copy()


def _degrade(y, seed, sigma=18.0, gain=0.8, offset=12.0):
    """Codec-like damage: horizontal blur, a level shift and contrast loss, noise."""
    g = np.random.default_rng(seed)
    f = y.astype(np.float32)
    f = (f + np.roll(f, 1, axis=1) + np.roll(f, -1, axis=1)) / 3
    f = 128 + gain * (f - 128) + offset + g.normal(0, sigma, f.shape)
    return np.clip(f, 0, 255).astype(np.uint8)


def test_capacity_is_32_bytes_per_frame_and_6400_bit_s_at_25_fps():
    m = VideoModem(1920, 1080, 25, 1, KEY)
    assert m.capacity_bytes_per_frame == PAYLOAD_BYTES == 32
    assert m.bitrate_bps == 6400
    assert VideoModem(1920, 1080, 30000, 1001, KEY).bitrate_bps == 32 * 8 * 30000 // 1001


def test_embed_then_detect_returns_the_payload_counter_and_full_confidence():
    m = VideoModem(1920, 1080, 25, 1, KEY)
    y = _picture(1920, 1080)
    out = m.embed_frame(y, b"parameter layer", counter=513)
    p = m.detect_frame(out, frame=50)
    assert p.payload == b"parameter layer" and p.counter == 513
    assert p.confidence == 1.0 and p.byte_errors == 0
    assert p.time_ms == 2000 and isinstance(p.time_ms, int)


def test_only_the_top_lines_change_and_the_input_is_not_modified():
    m = VideoModem(1280, 720, 25, 1, KEY)
    y = _picture(1280, 720, seed=2)
    before = y.copy()
    out = m.embed_frame(y, bytes(32))
    assert np.array_equal(y, before)
    assert np.array_equal(out[m.embed_lines:], y[m.embed_lines:])
    assert set(np.unique(out[:m.embed_lines])) <= {P.LEVEL_0, P.LEVEL_1}
    assert m.embed_lines == 16  # the 10.67-line band aligned down to 8-line blocks


def test_detection_survives_blur_level_shift_and_noise():
    m = VideoModem(1920, 1080, 25, 1, KEY)
    y = _picture(1920, 1080, seed=3)
    g = np.random.default_rng(1)
    for i in range(10):
        data = g.bytes(32)
        p = m.detect_frame(_degrade(m.embed_frame(y, data, counter=i)[:32], seed=i))
        assert p is not None and p.payload == data and p.counter == i


def test_erasures_recover_more_byte_errors_than_plain_decoding():
    m = VideoModem(1920, 1080, 25, 1, KEY)
    out = m.embed_frame(np.full((1080, 1920), 128, np.uint8), b"x" * 32)
    # flip 12 whole symbols to mid-grey-ish wrong values: more than the 8 errors RS alone fixes,
    # but those symbols are unreliable, so erasing them recovers the packet
    xs = [(P.RUNIN_SYMBOLS + 8 * k) * 8 for k in range(0, 24, 2)]
    for x in xs:
        out[:8, x:x + 8] = np.where(out[:8, x:x + 8] > 128, 120, 132)   # row 0 only
    p = m.detect_frame(out)
    assert p is not None and p.payload == b"x" * 32 and p.byte_errors == 12


def test_a_1080p_mark_is_read_after_scaling_to_720p():
    m1080, m720 = VideoModem(1920, 1080, 25, 1, KEY), VideoModem(1280, 720, 25, 1, KEY)
    out = m1080.embed_frame(_picture(1920, 1080, seed=4), b"scaled", counter=7)
    small = np.asarray(Image.fromarray(out).resize((1280, 720), Image.BICUBIC))
    p = m720.detect_frame(small)
    assert p is not None and p.payload == b"scaled" and p.counter == 7
    back = np.asarray(Image.fromarray(small).resize((1920, 1080), Image.BICUBIC))
    assert m1080.detect_frame(back).payload == b"scaled"


def test_a_wrong_key_reads_no_packet():
    good, bad = VideoModem(1920, 1080, 25, 1, KEY), VideoModem(1920, 1080, 25, 1, b"another key")
    y = _picture(1920, 1080, seed=5)
    for i in range(40):
        out = good.embed_frame(y, bytes([i]) * 32, counter=i)
        assert bad.detect_frame(out) is None
        assert bad.detect_frame(_degrade(out[:32], seed=i)) is None


def test_unmarked_pictures_give_no_packet():
    m = VideoModem(1920, 1080, 25, 1, KEY)
    for y, _u, _v in frames(1920, 64, 120, 25, seed=11, scene_seconds=0.2):
        assert m.detect_frame(y) is None


@pytest.mark.slow
def test_a_band_with_the_right_run_in_but_random_data_gives_no_packet():
    m = VideoModem(1920, 1080, 25, 1, KEY)
    g = np.random.default_rng(3)
    y = np.zeros((m.band_lines + 2, 1920), np.uint8)
    for _ in range(100):
        bits = np.concatenate([m._runin, g.integers(0, 2, (P.N_ROWS, P.DATA_SYMBOLS_PER_ROW), dtype=np.uint8)], 1)
        y[:m.embed_lines] = np.where(bits[m._line_row][:, m._col_sym], 235, 16)
        assert m.detect_frame(y) is None


def test_a_payload_longer_than_the_capacity_is_refused():
    m = VideoModem(1280, 720, 25, 1, KEY)
    with pytest.raises(WatermarkError, match="32"):
        m.embed_frame(np.zeros((720, 1280), np.uint8), bytes(33))


def test_a_plane_of_the_wrong_size_is_refused_with_the_expected_size():
    m = VideoModem(1280, 720, 25, 1, KEY)
    with pytest.raises(WatermarkError, match="1280x720"):
        m.embed_frame(np.zeros((1080, 1920), np.uint8), b"")
    with pytest.raises(WatermarkError):
        VideoModem(100, 60, 25, 1, KEY)
