import numpy as np
import pytest
from scipy.signal import resample_poly

from codec.audiomark import AudioModem, Params
from codec.errors import WatermarkError
from cuecast.material.music import music

KEY_A = b"key A for the audio mark tests"
KEY_B = b"key B for the audio mark tests"


@pytest.fixture(scope="module")
def host():
    return music(6000, 48000, "pop", seed=3)


def fill(m, x, rng):
    """A random payload as large as each slot carries (its mode), in every slot that carries one:
    [(start, payload)]."""
    cap = m.capacity(x)
    return [(s, rng.bytes(b)) for s, b in zip(cap.slot_starts, cap.slot_bytes) if b]


@pytest.fixture(scope="module")
def marked(host):
    m = AudioModem(48000, KEY_A)
    placed = fill(m, host, np.random.default_rng(7))
    frames = [f for _, f in placed]
    m.starts = [s for s, _ in placed]
    return m, frames, m.embed(host, frames)


def _payloads(found):
    return [f.payload for f in found]


@pytest.mark.slow
def test_frames_come_back_intact_with_their_times_and_confidence(marked):
    m, frames, y = marked
    found = m.detect(y)
    assert _payloads(found) == frames
    assert [f.start_sample for f in found] == m.starts
    assert all(f.sync_score > 0.6 and f.error_estimate < 0.03 for f in found)


@pytest.mark.slow
def test_a_wrong_key_finds_nothing(marked):
    _, _, y = marked
    assert AudioModem(48000, KEY_B).detect(y) == []


def test_unmarked_audio_gives_no_frame(host):
    assert AudioModem(48000, KEY_A).detect(host) == []


def test_marked_audio_keeps_its_shape_and_the_mark_is_quiet(host, marked):
    _, _, y = marked
    assert y.shape == host.shape and y.dtype == host.dtype
    err = y - host
    assert 10 * np.log10(np.mean(host ** 2) / np.mean(err ** 2)) > 10


def test_the_mark_is_the_same_on_both_channels_and_survives_a_mono_downmix(host, marked):
    m, frames, y = marked
    d = y - host
    assert np.allclose(d[:, 0], d[:, 1], atol=1e-6)
    assert _payloads(m.detect(y.mean(axis=1))) == frames


def test_gain_and_an_arbitrary_start_are_followed(marked):
    m, frames, y = marked
    cut = 12345
    found = m.detect(0.3 * y[cut:])
    starts = [s - cut for s in m.starts]
    expect = [(s, f) for s, f in zip(starts, frames) if s >= 0]
    assert [(f.start_sample, f.payload) for f in found] == expect


def test_streaming_detection_in_small_blocks_finds_the_same_frames(marked):
    m, frames, y = marked
    blocks = (y[i:i + 7000] for i in range(0, len(y), 7000))
    assert _payloads(m.detect_blocks(blocks)) == frames


def test_white_noise_at_30_db_snr_costs_at_most_one_frame(marked):
    m, frames, y = marked
    rng = np.random.default_rng(4)
    z = y + rng.standard_normal(y.shape) * np.sqrt(np.mean(y ** 2) * 1e-3)
    got = _payloads(m.detect(z))
    assert set(got) <= set(frames) and len(got) >= len(frames) - 1


@pytest.mark.slow
def test_a_44_1_khz_programme_is_marked_and_read_and_survives_resampling_to_48_khz(host):
    x = resample_poly(host, 147, 160, axis=0)
    m = AudioModem(44100, KEY_A)
    frames = [bytes([i]) * min(10, b) for i, b in enumerate(b for b in m.capacity(x).slot_bytes if b)]
    y = m.embed(x, frames)
    assert _payloads(m.detect(y)) == frames
    # the same programme delivered at 48 kHz
    y48 = resample_poly(y, 160, 147, axis=0)
    assert _payloads(AudioModem(48000, KEY_A).detect(y48)) == frames


def test_nothing_is_added_to_silence_and_silence_has_no_capacity():
    x = music(4000, 48000, "piano", seed=1)
    x[2 * 48000:] = 0.0
    m = AudioModem(48000, KEY_A)
    cap = m.capacity(x)
    y = m.embed(x, [b"x" * 5] * sum(cap.usable))    # 5 bytes fit every mode
    assert np.all(y[2 * 48000:] == 0.0)             # silence stays exactly silent
    # beacons too, and in a gap of silence between two sounds
    x[3 * 48000 + 7000:] = x[:48000 - 7000]
    yb = m.embed_frames(x, m.with_beacons(m.capacity(x), []))
    assert np.all(yb[2 * 48000:3 * 48000 + 7000] == 0.0) and np.any(yb[:2 * 48000] != x[:2 * 48000])
    silent = AudioModem(48000, KEY_A).capacity(np.zeros((48000 * 3, 2), np.float32))
    assert not any(silent.usable) and silent.mean_bps == 0 and silent.zero_stretches_ms() == [(0, 3000)]
    assert all(b == 0 for b in silent.per_second_bps)


def test_capacity_profile_counts_bits_per_second(host):
    m = AudioModem(48000, KEY_A)
    cap = m.capacity(host)
    d = cap.as_dict()
    assert d["usable_frames"] == sum(cap.usable) >= 5
    assert len(cap.per_second_bps) == 6
    assert abs(sum(cap.per_second_bps) - 8 * sum(cap.slot_bytes)) < 1e-6
    assert set(cap.slot_bytes) <= {0, *m.params.modes} and cap.mean_bps == 8 * sum(cap.slot_bytes) / 6
    assert d["slots"][0]["bytes"] == cap.slot_bytes[0] and {"min_bps", "median_bps", "mean_bps"} <= set(d)


def test_too_much_payload_and_bad_slots_are_refused_with_a_reason(host):
    m = AudioModem(48000, KEY_A)
    with pytest.raises(WatermarkError, match="room for only"):
        m.embed(host, b"\x01" * (m.params.payload_bytes * 50))
    with pytest.raises(WatermarkError, match="not the start of a frame slot"):
        m.embed_frames(host, [(1000, b"abc")])
    with pytest.raises(WatermarkError, match="at most"):
        m.embed_frames(host, [(0, b"a" * (m.params.payload_bytes + 1))])


@pytest.mark.slow
def test_scheduled_frames_land_in_their_slots_and_the_other_slots_hold_beacons(host):
    m = AudioModem(48000, KEY_A)
    fs = m.params.frame_samples
    frames = [(fs, b"second slot"), (3 * fs, b"fourth")]
    assert [(f.start_sample, f.payload) for f in m.detect(m.embed_frames(host, frames))] == frames
    # with beacons: every other slot carries a frame of zero bytes, to lock on
    cap = m.capacity(host)
    found = m.detect(m.embed_frames(host, m.with_beacons(cap, frames)))
    assert [(f.start_sample, f.payload) for f in found if f.payload] == frames
    assert [f.start_sample for f in found if not f.payload] == [s for s in cap.slot_starts if s not in (fs, 3 * fs)]


def test_frame_bits_carry_the_length_and_a_keyed_check():
    m = AudioModem(48000, KEY_A)
    raw = m.frame_bits(b"hello")
    soft = 2.0 * raw - 1.0
    data, err, mode = m._frame_decode(soft)
    assert data == b"hello" and err == 0.0 and mode == m.mode_for(5) == 3     # the most robust mode that fits
    bad = soft.copy()
    bad[:40] *= -1  # far more errors than the code corrects
    assert m._frame_decode(bad)[0] in (None, b"hello")
    assert AudioModem(48000, KEY_B)._frame_decode(soft)[0] is None


def test_params_describe_the_rate():
    p = Params()
    assert p.payload_bytes == 28 and p.frame_samples == 46080
    assert p.payload_bps > 200


def test_a_bit_is_moved_with_the_least_energy_its_caps_allow():
    from codec.audiomark.modem import _move
    rng = np.random.default_rng(3)
    u = rng.standard_normal((200, 13))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    cmax = rng.uniform(0.0, 0.3, (200, 13))
    d = rng.uniform(-0.8, 0.8, 200)
    x = _move(u, cmax, d)
    assert np.all(np.abs(x) <= cmax + 1e-12)
    reach = (np.abs(u) * cmax).sum(axis=1)
    ok = reach >= np.abs(d)
    assert ok.any() and (~ok).any()
    # feasible: exactly there; the free coefficients are one multiple of u (water-filling)
    assert np.allclose((x * u).sum(axis=1)[ok], d[ok])
    for i in np.flatnonzero(ok)[:20]:
        free = np.abs(x[i]) < cmax[i] - 1e-9
        if free.sum() > 1:
            lam = x[i][free] / u[i][free]
            assert np.allclose(lam, lam[0])
    # infeasible: every coefficient at its cap, towards d
    assert np.allclose(np.abs(x[~ok]), cmax[~ok])
    assert np.all(np.sign((x * u).sum(axis=1)[~ok]) == np.sign(d[~ok]))


@pytest.mark.slow
def test_with_no_margin_the_mark_is_masked_by_construction(host):
    from codec.audiomark.psycho import nmr
    m = AudioModem(48000, KEY_A, Params(mask_mode="model2", mask_margin_db=0.0, strength_db=-27.0,
                                        sync_strength_db=-27.0, usable_share=0.6))
    cap = m.capacity(host)
    y = m.embed(host, [b"z" * 20] * sum(cap.usable))
    r = nmr(host.mean(axis=1), (y - host).mean(axis=1), 48000)
    assert r.masked_share >= 0.99
    assert [f.payload for f in m.detect(y) if f.payload] == [b"z" * 20] * sum(cap.usable)
