import pytest
import numpy as np

from codec import chart
from lab.cuer import corpus
from codec.keys import Word, keys_for_group


def test_corpus3_has_238_sentences_in_the_chart_inventory():
    S = corpus.sentences()
    assert len(S) == 238
    inv = set(chart.inventory())
    seen = {p for s in S for g in s.groups for p in g}
    assert seen == inv


def test_corpus3_covers_every_shape_and_placement_succession():
    shp, plc = np.zeros((9, 9), int), np.zeros((6, 6), int)
    for s in corpus.sentences():
        ks = [(0, 0)]
        for g in s.groups:
            ks += [(k.shape, k.placement) for k in keys_for_group([Word("", g)])] + [(0, 0)]
        for a, b in zip(ks, ks[1:]):
            shp[a[0], b[0]] += 1
            plc[a[1], b[1]] += 1
    assert (shp[1:, 1:] > 0).all() and (plc[1:, 1:] > 0).all()


def test_a_recording_has_noise_occlusion_gaps_and_swaps_with_the_truth_beside():
    r = corpus.corpus3_sentence(4)
    assert r.markers.shape[1:] == (113, 3) and r.markers.dtype == np.float32
    seen = np.isfinite(r.markers).all(-1)
    assert 0.02 < 1 - seen.mean() < 0.4
    err = np.linalg.norm(r.markers - r.truth["markers"], axis=-1)[seen]
    assert 0.3 < np.median(err) < 0.8           # ~0.5 mm of noise
    sw = r.truth["swapped"][seen]
    assert sw.any() and sw.mean() < 0.01         # a few mislabelled markers
    assert np.median(err[sw]) > 4
    assert r.truth["angles"].shape == (len(r.markers), 23)
    assert len(r.keys) > 5 and len(r.phonemes) > 10


@pytest.mark.slow
def test_corpora_are_deterministic_from_the_key():
    a = corpus.corpus3_sentence(5, key=b"k1")
    b = corpus.corpus3_sentence(5, key=b"k1")
    c = corpus.corpus3_sentence(5, key=b"k2")
    np.testing.assert_array_equal(a.markers, b.markers)
    assert a.markers.shape != c.markers.shape or not np.array_equal(a.markers, c.markers, equal_nan=True)


def test_corpus2_items_are_vowels_and_vcv_in_a_i_u():
    items = corpus.corpus2_items()
    assert sum(len(p) == 1 for _, p in items) == len(corpus.VOWELS)
    assert {p[0] for _, p in items if len(p) == 3} == {"a", "i", "u"}
