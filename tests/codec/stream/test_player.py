import numpy as np
import pytest

from codec.errors import StreamError
from codec.stream import player
from lab.stream import corpus


def _clip(score, ms):
    return type(score)(timing=score.timing, duration_ms=ms, phonemes=[p for p in score.phonemes if p.end_ms < ms],
                       keys=[k for k in score.keys if max(k.shape_offset_ms, k.placement_offset_ms) < ms])


@pytest.fixture(scope="module")
def track(french_score):
    sc = french_score
    return corpus.synthetic_track(_clip(sc, 12000), 50, seed=2)


@pytest.fixture(scope="module")
def cuer():
    """The shipped models, a synthesized 10 s of French (test split) and a fitted corpus-3 recording."""
    models = pytest.importorskip("codec.cuer.models")
    synth = pytest.importorskip("codec.synth")
    from lab.cuer import corpus as ccorpus
    try:
        m = models.load()
        x = synth.Synthesizer(m).synthesize(_clip(corpus.french_score(14, seed=21, split="test"), 10000),
                                            fps=120).params
        h = m.fit(ccorpus.corpus3_sentence(203).markers)
    except Exception as e:  # models or dictionary not built on this machine
        pytest.skip(f"no cuer models or synthesizer: {e}")
    return m, x, h


@pytest.mark.slow
def test_finer_quantizers_cost_more_and_err_less(track):
    r1, e1 = player.measure(track, player.PConfig(fps=50, window_frames=40, quality=50, model_version=0))
    r2, e2 = player.measure(track, player.PConfig(fps=50, window_frames=40, quality=34, model_version=0))
    assert r2 > r1 and e2 < e1


@pytest.mark.slow
def test_plain_rounding_keeps_each_window_within_half_a_step_rms():
    rng = np.random.default_rng(4)
    t = np.arange(300) / 50
    x = np.stack([np.sin(2 * np.pi * rng.uniform(0.1, 3) * t + j) for j in range(player.N_PARAMS)], 1)
    x += rng.normal(0, 0.02, x.shape)
    cfg = player.PConfig(fps=50, quality=24, model_version=0, window_frames=40, rdo_lambda=0, deadzone=0.5)
    enc = player.encode_track(x, cfg)
    y = player.decode_track(enc, len(x))
    half = player.step_mm(24) / 10 / 2       # model version 0: a parameter unit is 10 mm
    for a in range(0, len(x), 40):
        rms = np.sqrt(((x[a:a + 40] - y[a:a + 40]) ** 2).mean(axis=0))
        assert rms.max() <= half * 1.001, (a, rms.max(), half)
    assert all(len(p) <= 255 for _, p in enc)


@pytest.mark.slow
def test_windows_too_large_for_a_packet_are_split(track):
    x = track[:150] + np.random.default_rng(1).normal(0, 0.3, (150, player.N_PARAMS))
    enc = player.encode_track(x, player.PConfig(fps=50, quality=24, window_frames=100, model_version=0))
    assert all(len(p) <= 255 for _, p in enc)
    firsts = [a for a, _ in enc]
    assert firsts == sorted(firsts) and len(enc) > len(x) // 100
    y = player.decode_track(enc, len(x))
    assert np.abs(x - y).mean() < 0.01


@pytest.mark.slow
def test_a_lost_window_holds_the_last_frame(track):
    enc = player.encode_track(track[:300], player.PConfig(fps=50, window_frames=40, model_version=0))
    enc[3] = (enc[3][0], None)
    y = player.decode_track(enc, 300)
    a, b = enc[3][0], enc[4][0]
    assert np.all(y[a:b] == y[a - 1])


def test_a_window_is_coded_from_its_own_frames_only(track):
    cfg = player.PConfig(fps=50, model_version=0, window_frames=48, quality=56)
    x = track[:480] * 0.1
    enc = player.encode_track(x, cfg)
    assert [a for a, _ in enc] == list(range(0, 480, 48))
    x[200:260] += 0.1                      # windows 4 and 5 change, no other
    enc2 = player.encode_track(x, cfg)
    changed = [i for i, ((_, p), (_, q)) in enumerate(zip(enc, enc2)) if p != q]
    assert changed == [4, 5]


@pytest.mark.slow
def test_windows_are_placed_from_approximate_first_frames(track):
    cfg = player.PConfig(fps=50, window_frames=40, quality=50, model_version=0)
    enc = player.encode_track(track[:400], cfg)
    exact = player.decode_track(enc, 400)
    rng = np.random.default_rng(3)
    off = [(a + int(rng.integers(-40, 41)), p) for a, p in enc]
    assert np.array_equal(player.decode_track(off, 400), exact)


def test_bad_tracks_are_refused():
    with pytest.raises(StreamError):
        player.encode_track(np.zeros((10, 5)), player.PConfig())
    with pytest.raises(StreamError):
        player.encode_track(np.full((10, player.N_PARAMS), np.nan), player.PConfig())
    with pytest.raises(StreamError):
        player.encode_track(np.zeros((10, player.N_PARAMS)), player.PConfig(fps=77))
    with pytest.raises(StreamError):
        player.encode_track(np.zeros((10, player.N_PARAMS)), player.PConfig(quality=player.N_QUALITY))


@pytest.mark.slow
def test_damaged_payloads_raise_stream_errors_only(track):
    enc = player.encode_track(track[:120], player.PConfig(fps=50, window_frames=40, quality=50, model_version=0))
    rng = np.random.default_rng(5)
    good = enc[1][1]
    for i in range(300):
        if i % 3 == 0:
            pl = bytes(rng.integers(0, 256, int(rng.integers(0, 60)), dtype=np.uint8))
        elif i % 3 == 1:
            pl = good[:int(rng.integers(0, len(good)))]
        else:
            b = bytearray(good)
            b[int(rng.integers(0, len(b)))] ^= 1 << int(rng.integers(0, 8))
            pl = bytes(b)
        try:
            cfg, _, y = player.decode_window(pl)
        except StreamError:
            continue
        assert y.shape == (cfg.window_frames, player.N_PARAMS) and np.all(np.isfinite(y))


@pytest.mark.slow
def test_the_integer_dct_basis_is_the_same_on_every_machine():
    # every entry of 2^20 * basis is at least 1e-6 from a rounding tie, so any libm rounds alike
    for n in range(1, player.MAX_WINDOW_FRAMES + 1):
        k = np.arange(n)[:, None]
        i = np.arange(n)[None, :]
        s = np.where(k == 0, np.sqrt(1 / n), np.sqrt(2 / n))
        v = 2.0 ** 20 * s * np.cos(np.pi * (2 * i + 1) * k / (2 * n))
        assert np.abs(v - np.floor(v) - 0.5).min() > 1e-6, n
        assert np.array_equal(player.dct_basis(n), np.floor(v + 0.5).astype(np.int64))
    b = player.dct_basis(96).astype(float) / 2.0 ** 20
    assert np.abs(b @ b.T - np.eye(96)).max() < 1e-5


def test_the_integer_decoder_matches_the_exact_inverse():
    tf = player.transform(1)
    rng = np.random.default_rng(6)
    q = np.zeros((96, player.N_PARAMS), np.int64)
    q[:12] = rng.integers(-60, 61, (12, player.N_PARAMS))
    q[0] = rng.integers(-2000, 2001, player.N_PARAMS)
    y = player.synthesize(q, 40, tf)
    from scipy.fft import idct
    c = idct(q * player.step_mm(40), type=2, norm="ortho", axis=0)
    exact = c @ np.linalg.inv(tf.fwd).T + tf.mu
    err_mm = np.abs(((y - exact) @ tf.fwd.T)).max()   # in component units: mm of marker motion
    assert err_mm < 0.002, err_mm


@pytest.mark.slow
def test_noise_white_in_the_components_moves_the_markers_by_its_size(cuer):
    m, x, _ = cuer
    tf = player.transform(1)
    rng = np.random.default_rng(7)
    poses = x[::97]
    inv = np.linalg.inv(tf.fwd)
    dp = rng.normal(0, 0.02, (len(poses), player.N_PARAMS)) @ inv.T
    d = player.markers(m, poses + dp) - player.markers(m, poses)
    # the components' unit is the marker metric's (reweighted for the mean error): about 1 mm RMS
    assert np.sqrt((d ** 2).sum(axis=2).mean()) == pytest.approx(0.02 * np.sqrt(player.N_PARAMS), rel=0.35)
    assert np.linalg.norm(d, axis=2).mean() > 0.02 * np.sqrt(player.N_PARAMS) * 0.4


def test_a_linear_model_trains_a_rotation_that_whitens_its_markers():
    from lab.stream import pmeasure
    rng = np.random.default_rng(8)
    M = rng.normal(0, 1, (30 * 3, player.N_PARAMS)) * rng.uniform(0.1, 10, player.N_PARAMS)
    M[:15 * 3] *= 8                       # half the markers move far more than the others

    class Linear:
        def generate(self, p):
            return (np.asarray(p) @ M.T).reshape(*np.shape(p)[:-1], 30, 3)

    tracks = [np.cumsum(rng.normal(0, 1, (400, player.N_PARAMS)), axis=0) for _ in range(2)]
    mu, fwd = pmeasure.train_transform(Linear(), tracks, every=20, iterations=0)
    inv = np.linalg.inv(fwd)
    # plain metric: one unit of each component is 1 mm RMS over the 30 markers
    rms = np.sqrt(((M @ inv) ** 2).reshape(30, 3, -1).sum(axis=1).mean(axis=0))
    assert np.allclose(rms, 1.0, rtol=1e-3)
    var = np.var((np.vstack(tracks) - mu) @ fwd.T, axis=0)
    assert np.all(np.diff(var) <= 1e-9 * var[0])   # decreasing variance

    # at equal rate (equal |det fwd|: the same step gives the same bits), the mean-error metric
    # leaves a lower mean marker error under noise white in the components
    def mean_error(f):
        e = (M @ np.linalg.inv(f)).reshape(30, 3, -1)
        return np.sqrt((e ** 2).sum(axis=(1, 2))).mean() * abs(np.linalg.det(f)) ** (1 / player.N_PARAMS)
    _, fwd_mae = pmeasure.train_transform(Linear(), tracks, every=20)
    assert mean_error(fwd_mae) < 0.995 * mean_error(fwd)


@pytest.mark.slow
def test_the_default_operating_point_meets_the_target_on_both_kinds_of_track(cuer):
    m, x, h = cuer
    dist = player.marker_error_fn(m)
    for name, tr, src in (("synthesized", x, 0), ("fitted motion capture", h, 1)):
        rate, mm = player.measure(tr, player.PConfig(source=src), dist)
        assert rate <= 2000 and mm <= 1.0, (name, rate, mm)
    rate2, mm2 = player.measure(x, player.PConfig(quality=player.DEFAULT_QUALITY + 12), dist)
    assert rate2 < rate and mm2 > mm


@pytest.mark.slow
def test_the_rate_distortion_search_saves_bits_for_little_error(cuer):
    m, x, _ = cuer
    dist = player.marker_error_fn(m)
    r0, e0 = player.measure(x, player.PConfig(rdo_lambda=0, deadzone=0.5), dist)
    r1, e1 = player.measure(x, player.PConfig(), dist)
    assert r1 < 0.85 * r0 and e1 < 1.35 * e0, (r0, e0, r1, e1)


def test_a_format_1_payload_is_refused_with_advice():
    from codec.stream.arith import Encoder
    e = Encoder()
    e.uniform(1, 256)              # format 1 began with the model version: 0 or 1
    e.uniform(5, 8)
    with pytest.raises(StreamError, match="format 1"):
        player.decode_window(e.finish())


def test_a_window_placed_before_frame_0_is_a_stream_error_naming_the_field():
    cfg = player.PConfig(fps=120, window_frames=8, model_version=0)
    pl = player.encode_indices(np.zeros((8, player.N_PARAMS), np.int64), cfg, 200)
    with pytest.raises(StreamError) as e:
        player.decode_track([(0, pl)])
    assert e.value.field == "P first frame"
