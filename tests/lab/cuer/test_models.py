"""Models trained from markers of a small corpus generated here (the full one is `make models`)."""

import numpy as np
import pytest

from codec.cuer import N_PARAMS, models
from codec.errors import ModelError
from lab.cuer import corpus, models as lab_models, onnx_export

pytestmark = pytest.mark.slow

KEY = b"test-models-key"


@pytest.fixture(scope="module")
def small():
    c1 = corpus.corpus1(KEY, repeats=1)
    c2 = corpus.corpus2(KEY)[::3]
    c3 = list(corpus.corpus3(range(4), KEY))
    m = lab_models.train_from_recordings(c1 + c3, c2 + c3, c3)
    test = corpus.corpus3_sentence(150, KEY)
    return m, test


def test_models_reconstruct_unseen_sentences_from_noisy_occluded_markers(small):
    m, test = small
    obs, tru = test.markers[::8].astype(float), test.truth["markers"][::8].astype(float)
    for sl, model, limit in ((slice(0, 50), m.hand, 2.0), (slice(50, 113), m.face, 1.2)):
        o, t = obs[:, sl], tru[:, sl]
        e = np.linalg.norm(model.reconstruct(o) - t, axis=-1)
        seen = np.isfinite(o).all(-1)
        assert e[seen].mean() < limit
        # better than the raw capture at mislabelled markers
        sw = test.truth["swapped"][::8, sl] & seen
        if sw.any():
            raw = np.linalg.norm(o - t, axis=-1)
            assert e[sw].mean() < raw[sw].mean()


def test_hidden_markers_are_recovered_by_fitting_the_visible_ones(small):
    m, test = small
    o = test.markers[::8, :50].astype(float)
    t = test.truth["markers"][::8, :50].astype(float)
    o2, hid = lab_models.hide_share(o, 0.2, np.random.default_rng(0))
    assert hid.any() and np.isnan(o2[hid]).all()
    e = np.linalg.norm(m.hand.reconstruct(o2) - t, axis=-1)[hid]
    # far better than putting the markers where the model's mean hand would have them
    naive = np.linalg.norm(m.hand.generate(m.hand.initial(o2)[:, :5], np.zeros((len(o2), 12))) - t, axis=-1)[hid]
    assert e.mean() < 4.0 and e.mean() < 0.5 * naive.mean()


def test_parameters_round_trip_through_generate_and_fit(small):
    m, test = small
    p = m.fit(test.markers[::20])
    assert p.shape == (len(test.markers[::20]), N_PARAMS)
    gen = m.generate(p)
    p2 = m.fit(gen)
    # markers the model can make exactly are fitted to a fraction of the capture noise (the weak prior aside)
    e = np.linalg.norm(m.generate(p2) - gen, axis=-1)
    assert e.mean() < 0.15, e.mean()


def test_save_load_and_onnx_match_numpy(small, tmp_path):
    m, test = small
    m.save(tmp_path / "m.npz")
    m2 = models.load(tmp_path / "m.npz")
    p = m2.fit(test.markers[::25])
    np.testing.assert_allclose(m2.generate(p), m.generate(p), atol=1e-9)
    onnx_export.export(m2, tmp_path / "m.onnx")
    assert onnx_export.max_difference_mm(m2, tmp_path / "m.onnx", p) < 0.01


def test_variance_explained_grows_to_nearly_all(small):
    m, _ = small
    for v, n in ((m.hand.variance_explained, 12), (m.face.variance_explained, 7)):
        assert len(v) == n and v[-1] > 0.8 and v[-1] > v[0]


def test_missing_model_file_is_a_model_error(tmp_path):
    with pytest.raises(ModelError):
        models.load(tmp_path / "nothing.npz")
