import numpy as np
import pytest

from codec.cuer import models, recognize
from lab.cuer import corpus, recognize as lab_recognize, report

KEY = b"test-recognize-key"


def test_extension_against_the_neighbouring_keys_ignores_a_class_passed_on_the_way():
    # key 2 (frames 0-9), then class 3 passed near (10-19), then key 5; key 5 overtakes key 2 at frame 14
    n = 40
    p = np.full((n, 6), 0.01)
    p[:10, 2] = 0.9
    p[10:20, 3] = 0.8
    p[10:20, 2] = np.linspace(0.15, 0.02, 10)
    p[10:20, 5] = np.linspace(0.02, 0.15, 10)
    p[20:, 5] = 0.9
    p /= p.sum(1, keepdims=True)
    assert lab_recognize._extension(p, 5, 30, 0, n) == (20, 40)
    assert lab_recognize._extension(p, 5, 30, 0, n, prev=2, nxt=1) == (15, 40)


@pytest.mark.slow
def test_recognizers_trained_on_some_sentences_recognize_others(tmp_path):
    M = models.load()
    rec = lab_recognize.train(corpus.corpus3(range(5), KEY), M)
    assert rec.pooling == recognize.POOLING
    test = list(corpus.corpus3(range(200, 202), KEY))
    shared = {}
    an = lab_recognize.analyze(rec, test, models=M, stride=4, regularized=shared)
    s = lab_recognize.summary(an)
    assert s["n_targets"] > 20
    assert s["shape_accuracy"] > 0.85 and s["placement_accuracy"] > 0.85
    assert s["head_share_mean"] is None or 0.0 < s["head_share_mean"] < 0.3
    on = s["phasing_ms"]["CV"]["shape"]["onset"]
    assert on is not None and on < 0            # the hand leads the sound
    assert s["settings"] == {"pooling": 1.0, "competition": "neighbours", "stride": 4}
    dv = s["phasing_deviation_ms"]["CV"]["position"]
    assert set(dv) == {"onset", "offset", "target"}
    assert s["phasing_cells"] >= 6 and s["phasing_max_deviation_ms"] >= abs(dv["onset"])
    # the shared regularization is reused, and gives the same analysis
    assert set(shared) == {r.name for r in test}
    again = lab_recognize.summary(lab_recognize.analyze(rec, test, models=M, stride=4, regularized=shared))
    assert again["phasing_ms"] == s["phasing_ms"] and again["placement_confusion"] == s["placement_confusion"]
    files = report.write(an, s, tmp_path)
    assert all(f.stat().st_size > 0 for f in files)


def test_an_unknown_competition_is_refused():
    with pytest.raises(ValueError, match="competition"):
        lab_recognize.analyze(None, [], competition="nearest")
