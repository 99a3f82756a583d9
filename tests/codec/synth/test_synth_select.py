from codec.synth.select import Selector


def test_an_existing_key_pair_is_used_as_it_is(small_dictionary):
    sel = Selector(small_dictionary)
    assert sel.key_pair((0, 0), (4, 2)) == ((0, 0), (4, 2))


def test_a_missing_pair_replaces_the_second_placement_by_the_closest_recorded_one(small_dictionary):
    d = small_dictionary
    sel = Selector(d)
    # (1,3) -> (3,4) is not recorded; (1,3) -> (3,1) is, and side is the only choice with that first key
    assert ((1, 3), (3, 4)) not in d.by_keys
    assert sel.key_pair((1, 3), (3, 4)) == ((1, 3), (3, 1))
    # rest -> (4,5) missing: chin (3) and mouth (2) both exist with shape 4; throat is nearest chin
    assert d.placement_distance(5, 3) < d.placement_distance(5, 2)
    assert sel.key_pair((0, 0), (4, 5)) == ((0, 0), (4, 3))


def test_the_paper_case_rest_to_24_falls_back_on_rest_to_34_when_24_is_missing(small_dictionary):
    d = small_dictionary.without([((0, 0), (4, 2))])
    assert Selector(d).key_pair((0, 0), (4, 2)) == ((0, 0), (4, 3))


def test_unit_selection_prefers_the_unit_whose_duration_fits(small_dictionary):
    d = small_dictionary
    cands = d.by_keys[((5, 1), (4, 2))]
    assert len(cands) >= 2
    durs = [d.dikeys[i].duration_ms for i in cands]
    want = max(durs) + 5
    ch = Selector(d).dikeys([((5, 1), (4, 2))], [want])
    assert d.dikeys[ch[0].unit].duration_ms == max(durs) and not ch[0].replaced


def test_a_missing_diphone_takes_a_pair_of_the_same_classes(small_dictionary):
    sel = Selector(small_dictionary)
    assert sel.phone_pair("b", "ɔ̃") == ("b", "ɔ̃")
    a, b = sel.phone_pair("p", "ɔ̃")
    assert (a, b) == ("b", "ɔ̃")
