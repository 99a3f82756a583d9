"""encoder.vad: speech over music and noise beds, segment logic, backends."""

import numpy as np
import pytest

from cuecast.material.timed import make_programme, music_bed
from codec.errors import CuecastError
from encoder import vad


@pytest.fixture(scope="module")
def programme():
    return make_programme(11, 16, bed="music", snr_db=8)


def truth_mask(P, n):
    m = np.zeros(n, bool)
    for u in P.utterances:
        for _, a, b in u.phonemes:
            m[a // vad.FRAME_MS:b // vad.FRAME_MS] = True
    return m


def test_silero_finds_speech_over_a_music_bed(programme):
    r = vad.detect(programme.samples, programme.sample_rate, "silero")
    truth = truth_mask(programme, len(r.probs))
    seg = r.speech_mask()[:len(truth)]
    assert np.mean(seg[truth]) > 0.95          # the phonemes are inside speech segments
    assert np.mean(seg[~truth]) < 0.35         # and most of the music alone is not


def test_silero_says_little_about_music_alone():
    rng = np.random.default_rng(3)
    x = 0.05 * music_bed(16000 * 12, rng, sr=16000)
    p = vad.detector("silero").probabilities(x)
    assert len(p) == 1200
    assert np.mean(p >= 0.5) < 0.2


def test_batched_chunks_match_running_the_graph_window_by_window(programme):
    d = vad.detector("silero")
    x16 = vad.to_16k(programme.samples[: 48000 * 10], programme.sample_rate)
    fast = d.window_probs(x16)
    state = np.zeros((2, 1, 128), np.float32)
    xx = np.zeros(len(fast) * 512 + 64, np.float32)
    xx[64:64 + len(x16)] = x16
    slow = []
    for w in range(len(fast)):
        p, state = d.sess.run(None, {"input": xx[w * 512:w * 512 + 576][None], "state": state,
                                     "sr": np.array(16000, np.int64)})
        slow.append(float(np.asarray(p).reshape(-1)[0]))
    assert np.mean((np.asarray(slow) >= 0.5) == (fast >= 0.5)) > 0.98


@pytest.mark.parametrize("backend", ["energy", "webrtc", "silero"])
def test_every_backend_gives_one_probability_per_10_ms(backend):
    x = np.zeros(16000 * 2 + 37, np.float32)
    p = vad.detector(backend).probabilities(x)
    assert len(p) == (len(x) + 159) // 160
    assert np.all((p >= 0) & (p <= 1))
    assert vad.segments(p, vad.detector(backend).threshold) == [] or backend == "energy"


def test_segments_bridge_short_silences_drop_short_bursts_and_pad():
    p = np.zeros(200)
    p[10:50] = 1      # 100-500 ms
    p[60:100] = 1     # 600-1000 ms: 100 ms gap -> bridged
    p[150:155] = 1    # 50 ms burst -> dropped
    assert vad.segments(p, 0.5, min_speech_ms=100, min_silence_ms=200, pad_ms=30) == [(70, 1030)]
    assert vad.segments(p, 0.5, min_speech_ms=10, min_silence_ms=50, pad_ms=0) == \
        [(100, 500), (600, 1000), (1500, 1550)]


def test_speech_in_clips_segments_to_a_window():
    r = vad.VadResult(np.zeros(10), [(0, 300), (500, 900), (1200, 1500)])
    assert r.speech_in(200, 1300) == [(200, 300), (500, 900), (1200, 1300)]


def test_unknown_backend_is_a_clear_error():
    with pytest.raises(CuecastError):
        vad.detector("nonesuch")
