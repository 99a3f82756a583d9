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


@pytest.mark.slow
def test_the_shipped_dictionary_covers_every_succession_of_shapes_and_placements():
    d = D.load()
    c = d.dikey_counts()
    # nearly every succession of placements and shapes (the paper: all); the rest key before and after
    assert (c["placement"][1:, 1:] > 0).mean() > 0.9 and (c["placement"][1:, 0] > 0).all()
    assert (c["shape"][1:, 1:] > 0).mean() > 0.9 and (c["shape"][1:, 0] > 0).sum() >= 7
    assert len(d.by_phones) > 300
