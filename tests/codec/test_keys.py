"""The chart's worked examples, written by hand from shared/reference/lpc-chart.md."""

import pytest

from codec import chart
from codec.errors import PhonemeError
from codec.keys import Word, keys_for_group, keys_for_groups, keys_for_phonemes

WORKED = [
    ("bɔ̃ʒuʁ", [(4, 2), (1, 3), (3, 1)]),
    ("mɛʁsi", [(5, 3), (3, 1), (3, 2)]),
    ("ekɔl", [(5, 5), (2, 3), (6, 1)]),
    ("lezami", [(6, 5), (2, 1), (5, 2)]),
    ("ilɛ", [(5, 2), (6, 3)]),
    ("ʒɥɛ̃", [(1, 1), (4, 4)]),
    ("blø", [(4, 1), (6, 4)]),
    ("vwatyʁ", [(2, 1), (6, 1), (5, 5), (3, 1)]),
    ("wi", [(6, 2)]),
    ("ɥit", [(4, 2), (5, 1)]),
    ("samdi", [(3, 1), (5, 1), (1, 2)]),
    ("samədi", [(3, 1), (5, 1), (1, 2)]),
    ("ami", [(5, 1), (5, 2)]),
]


@pytest.mark.parametrize("phonemes,expected", WORKED)
def test_worked_examples_of_the_chart_give_their_keys(phonemes, expected):
    assert [(k.shape, k.placement) for k in keys_for_phonemes(phonemes)] == expected


def test_the_chart_has_36_phonemes_with_valid_cues():
    t = chart.table()
    assert len(t) == 36
    assert all(1 <= p.cue <= (5 if p.is_vowel else 8) for p in t.values())


def test_key_kinds_and_words_follow_the_vowel():
    ks = keys_for_group([Word("les", ("l", "e", "z")), Word("amis", ("a", "m", "i"))])
    assert [k.kind for k in ks] == ["CV", "CV", "CV"]
    assert [k.word for k in ks] == ["les", "amis", "amis"]
    assert ks[1].phonemes == ("z", "a")


def test_rest_key_separates_breath_groups():
    ks = keys_for_groups([[Word("oui", ("w", "i"))], [Word("non", ("n", "ɔ̃"))]])
    assert [(k.shape, k.placement, k.kind) for k in ks] == [(6, 2, "CV"), (0, 0, "rest"), (4, 2, "CV")]


def test_unknown_phoneme_is_refused_with_a_clear_error():
    with pytest.raises(PhonemeError, match="not in the LPC chart"):
        keys_for_phonemes(["θ"])


def test_aliases_map_onto_the_chart():
    assert chart.split_phonemes("ɡaʁɑ̃ g r") == ["ɡ", "a", "ʁ", "ɑ̃", "ɡ", "ʁ"]
