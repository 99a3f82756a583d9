import numpy as np

from codec.synth.kinematics import CorpusKinematics, marker_kinematics


def test_speed_and_acceleration_of_a_marker_in_uniform_acceleration():
    rate = 100
    t = np.arange(50) / rate
    m = np.zeros((50, 2, 3))
    m[:, 0, 0] = 0.5 * 2000.0 * t ** 2            # 2000 mm/s^2 along x
    m[:, 1] = np.nan                              # a marker never seen
    sp, ac = marker_kinematics(m, rate)
    np.testing.assert_allclose(ac[1:-1], 2000.0, rtol=1e-9)
    np.testing.assert_allclose(sp[1:-1], 2000.0 * t[1:-1], rtol=1e-9)


def test_the_corpus_yardstick_pools_frames_and_skips_frames_with_nothing_seen():
    rng = np.random.default_rng(0)
    ck = CorpusKinematics(120)
    for _k in range(3):
        m = np.cumsum(rng.normal(0, 1.0, (400, 4, 3)), 0)
        m[100:150] = np.nan                        # a gap: nothing seen on those frames
        ck.add(m)
    f = ck.figures()
    assert f["corpus_sentences"] == 3 and f["corpus_frames"] == 3 * (400 - 52)      # and the two frames next to it
    allsp = np.concatenate(ck.speed)
    assert np.isfinite(allsp).all()
    assert f["corpus_speed_p999_mm_s"] == float(np.percentile(allsp, 99.9))
    assert f["corpus_speed_p999_mm_s"] <= f["corpus_speed_max_mm_s"]
