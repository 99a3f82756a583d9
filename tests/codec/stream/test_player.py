import numpy as np
import pytest

from codec.errors import StreamError
from codec.stream import corpus, player


@pytest.fixture(scope="module")
def track(french_score):
    sc = french_score
    sc2 = type(sc)(timing=sc.timing, duration_ms=min(sc.duration_ms, 20000),
                   phonemes=[p for p in sc.phonemes if p.end_ms < 20000],
                   keys=[k for k in sc.keys if k.placement_offset_ms < 20000])
    return corpus.synthetic_track(sc2, 50, seed=2)


def test_finer_quantizers_cost_more_and_err_less(track):
    r1, e1 = player.measure(track, player.PConfig(quality=28, model_version=0, d=(4, 4, 8, 3)))
    r2, e2 = player.measure(track, player.PConfig(quality=16, model_version=0, d=(4, 4, 8, 3)))
    assert r2 > r1 and e2 < e1


def test_a_slow_track_is_coded_within_its_quantizer_step():
    t = np.arange(500) / 50
    x = np.stack([np.sin(2 * np.pi * 0.3 * t + j) for j in range(player.N_PARAMS)], 1)
    cfg = player.PConfig(quality=16, d=(4, 4, 4, 4), model_version=0)
    enc = player.encode_track(x, cfg)
    y = player.decode_track(enc, len(x))
    assert np.abs(x - y).max() < player.steps(16)[0]
    assert all(len(p) <= 255 for _, p in enc)


def test_windows_too_large_for_a_packet_are_split(track):
    x = track[:150]
    enc = player.encode_track(x, player.PConfig(quality=0, d=1, window_frames=100, model_version=0))
    assert all(len(p) <= 255 for _, p in enc)
    firsts = [a for a, _ in enc]
    assert firsts == sorted(firsts) and len(enc) > len(x) // 100
    y = player.decode_track(enc, len(x))
    assert np.abs(x - y).mean() < 0.01


def test_a_lost_window_holds_the_last_frame(track):
    enc = player.encode_track(track[:600], player.PConfig(model_version=0, d=(4, 4, 8, 3)))
    enc[3] = (enc[3][0], None)
    y = player.decode_track(enc, 600)
    a, b = enc[3][0], enc[4][0]
    assert np.all(y[a:b] == y[a - 1])


def test_bad_tracks_are_refused():
    with pytest.raises(StreamError):
        player.encode_track(np.zeros((10, 5)), player.PConfig())
    with pytest.raises(StreamError):
        player.encode_track(np.full((10, player.N_PARAMS), np.nan), player.PConfig())


def test_a_synthesized_track_is_coded_near_a_millimetre_through_the_cuer_models(french_score):
    models = pytest.importorskip("codec.cuer.models")
    synth = pytest.importorskip("codec.synth")
    from codec.stream import pmeasure
    try:
        m = models.load()
        sc = type(french_score)(timing=french_score.timing, duration_ms=8000,
                                phonemes=[p for p in french_score.phonemes if p.end_ms < 8000],
                                keys=[k for k in french_score.keys if k.placement_offset_ms < 8000])
        x = synth.Synthesizer(m).synthesize(sc, fps=120).params
    except Exception as e:  # models or dictionary not built on this machine
        pytest.skip(f"no synthesizer: {e}")
    rate, mm = player.measure(x, player.PConfig(), pmeasure.marker_error_fn(m))
    assert mm < 2.0 and rate < 4000, (rate, mm)  # about 1.1 mm at 2.7 kbit/s in the bench
    rate2, mm2 = player.measure(x, player.PConfig(quality=28), pmeasure.marker_error_fn(m))
    assert rate2 < rate and mm2 > mm
