import numpy as np
import pytest

from codec.errors import ModelError
from codec.synth import dictionary as D


def test_a_saved_dictionary_loads_back_with_the_same_units(small_dictionary, tmp_path):
    path = tmp_path / "u.npz"
    small_dictionary.save(path)
    d = D.load(path)
    assert len(d.takes) == len(small_dictionary.takes)
    for a, b in zip(d.takes, small_dictionary.takes):
        span = np.ptp(np.concatenate([t.params for t in small_dictionary.takes]), 0)
        assert np.all(np.abs(a.params - b.params) <= span / 60000 + 1e-9)
        assert a.keys == b.keys and a.phonemes == b.phonemes
    assert [u.code for u in d.dikeys] == [u.code for u in small_dictionary.dikeys]
    assert sorted(d.by_phones) == sorted(small_dictionary.by_phones)


def test_units_are_indexed_by_key_pair_with_the_rest_key_and_counted_as_table_iii(small_dictionary):
    d = small_dictionary
    assert ((0, 0), (4, 2)) in d.by_keys and ((3, 1), (0, 0)) in d.by_keys
    c = d.dikey_counts()
    assert c["shape"].sum() == len(d.dikeys) == c["placement"].sum()
    assert c["placement"][0, 2] == sum(1 for u in d.dikeys if u.first[1] == 0 and u.second[1] == 2)
    assert d.dikeys[0].code == "00-24"


def test_the_transition_middle_is_found_where_half_the_way_is_covered():
    t = np.arange(0, 1001, D.STEP_MS, dtype=float)
    x = 1.0 / (1.0 + np.exp(-(t - 630.0) / 30.0))
    p = np.zeros((len(t), 29))
    p[:, 0] = x * 50
    m = D.transition_middle(p, np.r_[0:5], 200.0, 950.0)
    assert abs(m - 630.0) < 8.0


def test_phone_centres_put_silences_around_and_between_groups():
    ph = [("b", 500, 600, 0), ("ɔ̃", 600, 800, 0), ("ʒ", 1300, 1400, 1), ("u", 1400, 1600, 1)]
    cs = D.phone_centres(ph, 2500)
    assert [c[0] for c in cs] == ["_", "b", "ɔ̃", "_", "ʒ", "u", "_"]
    assert cs[0][2] == 500 - D.SILENCE_HALF_MS and cs[3][2] == 1050.0 and cs[-1][2] == 1600 + D.SILENCE_HALF_MS


def test_a_missing_or_foreign_file_is_a_model_error_that_says_how_to_rebuild(tmp_path):
    with pytest.raises(ModelError, match="cuecast synth build"):
        D.load(tmp_path / "none.npz")
    np.savez(tmp_path / "bad.npz", meta=np.array('{"format": "other", "version": 1}'))
    with pytest.raises(ModelError, match="cuecast synth build"):
        D.load(tmp_path / "bad.npz")


def test_a_take_is_fitted_from_the_recorded_markers_as_a_lab_would():
    from codec.cuer import corpus, models
    m = models.load()
    rec = corpus.corpus3_sentence(3)
    rec.markers = rec.markers[:360]        # the first 3 s
    tk = D.fit_take(m, rec)
    assert tk.params.shape == (120, 29) and tk.has_hand
    gen = m.generate(tk.params)
    obs = rec.markers[::D.STRIDE].astype(float)
    err = np.linalg.norm(gen - obs, axis=-1)
    assert np.nanmedian(err[:, :50]) < 3.0 and np.nanmedian(err[:, 50:]) < 2.0
    assert [k[:2] for k in tk.keys] == [(k.shape, k.placement) for k in rec.keys]


def test_the_shipped_dictionary_covers_every_succession_of_shapes_and_placements():
    d = D.load()
    c = d.dikey_counts()
    # nearly every succession of placements and shapes (the paper: all); the rest key before and after
    assert (c["placement"][1:, 1:] > 0).mean() > 0.9 and (c["placement"][1:, 0] > 0).all()
    assert (c["shape"][1:, 1:] > 0).mean() > 0.9 and (c["shape"][1:, 0] > 0).sum() >= 7
    assert len(d.by_phones) > 300


def test_a_build_takes_its_join_yardstick_from_the_markers_as_recorded():
    from codec.cuer import corpus, models
    from codec.synth.kinematics import CorpusKinematics
    recs = [corpus.corpus3_sentence(i) for i in (5, 9)]
    d = D.build(models.load(), recs)
    ck = CorpusKinematics(120)
    for r in recs:
        ck.add(r.markers)
    want = ck.figures()
    assert d.meta["corpus_speed_p999_mm_s"] == want["corpus_speed_p999_mm_s"]
    assert d.meta["corpus_accel_p999_mm_s2"] == want["corpus_accel_p999_mm_s2"]
    assert d.meta["corpus_sentences"] == 2 and "recorded" in d.meta["corpus_kinematics"]
    # the fitted, cleaned tracks through the models move slower than the recorded markers
    assert 0 < d.meta["units_speed_p999_mm_s"] < d.meta["corpus_speed_p999_mm_s"]
    assert 0 < d.meta["units_accel_p999_mm_s2"] < d.meta["corpus_accel_p999_mm_s2"]
    assert len(d.dikeys) > 10
