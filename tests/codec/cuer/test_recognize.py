import numpy as np

from codec.cuer import corpus, models, recognize, report

KEY = b"test-recognize-key"


def test_gaussians_give_posteriors_that_pick_the_right_class():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0, 1, (200, 2)), rng.normal(4, 1, (200, 2))])
    y = np.r_[np.zeros(200, int), np.ones(200, int)]
    g = recognize.Gaussians.train(x, y, [0, 1])
    p = g.posterior(np.array([[0.0, 0.0], [4.0, 4.0], [2.0, 2.0]]))
    assert p[0, 0] > 0.99 and p[1, 1] > 0.99 and abs(p[2, 0] - 0.5) < 0.1
    np.testing.assert_allclose(p.sum(1), 1)


def test_gaps_are_filled_along_the_trajectory():
    m = np.zeros((10, 1, 3))
    m[:, 0, 0] = np.arange(10.0)
    m[3:6] = np.nan
    np.testing.assert_allclose(recognize.fill_gaps(m)[:, 0, 0], np.arange(10.0))


def test_recognizers_trained_on_some_sentences_recognize_others(tmp_path):
    M = models.load()
    rec = recognize.train(corpus.corpus3(range(5), KEY), M)
    an = recognize.analyze(rec, corpus.corpus3(range(200, 202), KEY), models=M, stride=4)
    s = recognize.summary(an)
    assert s["n_targets"] > 20
    assert s["shape_accuracy"] > 0.85 and s["placement_accuracy"] > 0.85
    assert s["head_share_mean"] is None or 0.0 < s["head_share_mean"] < 0.3
    on = s["phasing_ms"]["CV"]["shape"]["onset"]
    assert on is not None and on < 0            # the hand leads the sound
    files = report.write(an, s, tmp_path)
    assert all(f.stat().st_size > 0 for f in files)
