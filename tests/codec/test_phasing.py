"""codec.phasing: the gestures of each key, checked against numbers computed by hand."""

import pytest

from codec import phasing
from codec.keys import Word, keys_for_groups
from codec.score import PhonemeTime

# "Bonjour ... ami": b ɔ̃ | ʒ u | ʁ   (pause)   a | m i
TIMES = [("b", 1000, 1080, 0), ("ɔ̃", 1080, 1250, 0), ("ʒ", 1250, 1330, 0), ("u", 1330, 1480, 0),
         ("ʁ", 1480, 1560, 0), ("a", 3000, 3120, 1), ("m", 3120, 3200, 1), ("i", 3200, 3400, 1)]


def example():
    keys = keys_for_groups([[Word("bonjour", ("b", "ɔ̃", "ʒ", "u", "ʁ"))], [Word("ami", ("a", "m", "i"))]])
    return keys, [PhonemeTime(s, a, b, g) for s, a, b, g in TIMES]


def table(gs):
    return [((k.shape, k.placement, k.kind),
             (k.shape_onset_ms, k.shape_target_ms, k.shape_offset_ms),
             (k.placement_onset_ms, k.placement_target_ms, k.placement_offset_ms)) for k in gs]


def test_gibert2005_gestures_match_the_hand_computed_table_ii_times():
    keys, ph = example()
    got = table(phasing.phase(keys, ph, "gibert2005"))
    # A1 = 1000 (CV), 1250 (CV), 1480 (C), 3000 (V), 3120 (CV); Table II offsets added by hand.
    # Rule 4 cuts key 2's shape offset 1424 and placement offset 1468 to key 3's target 1370;
    # rule 3 delays key 3's placement onset 1094 to key 2's target 1226.
    assert got == [
        ((4, 2, "CV"), (809, 976, 1174), (811, 976, 1218)),
        ((1, 3, "CV"), (1059, 1226, 1370), (1061, 1226, 1370)),
        ((3, 1, "C"), (1246, 1370, 1504), (1226, 1370, 1728)),
        ((0, 0, "rest"), (1504, 1704, 2483), (1728, 1928, 2676)),
        ((5, 1, "V"), (2483, 2823, 3062), (2676, 2823, 3015)),
        ((5, 2, "CV"), (2929, 3096, 3294), (2931, 3096, 3338)),
        ((0, 0, "rest"), (3294, 3494, 3494), (3338, 3538, 3538)),
    ]


def test_attina_gestures_match_the_hand_computed_proportions_of_d():
    keys, ph = example()
    got = table(phasing.phase(keys, ph, "attina"))
    # D = 250, 230, 80, 120, 280. Shape from A1-0.54D to A1; placement A1-0.62D..A1+0.10D (CV, C),
    # A1-0.46D..A1+0.21D (V); hold until the next onset, A1+D before a rest.
    # 0.54*230=124.2->124, 0.62*230=142.6->143, 0.54*80=43.2->43, 0.62*80=49.6->50,
    # 0.54*120=64.8->65, 0.46*120=55.2->55, 0.21*120=25.2->25, 0.54*280=151.2->151, 0.62*280=173.6->174.
    # Key 5's onsets (2969, 2946) come before key 4's targets (3000, 3025): rule 3 moves them there.
    assert got == [
        ((4, 2, "CV"), (865, 1000, 1126), (845, 1025, 1107)),
        ((1, 3, "CV"), (1126, 1250, 1437), (1107, 1273, 1430)),
        ((3, 1, "C"), (1437, 1480, 1560), (1430, 1488, 1560)),
        ((0, 0, "rest"), (1560, 1760, 2935), (1560, 1760, 2945)),
        ((5, 1, "V"), (2935, 3000, 3000), (2945, 3025, 3025)),
        ((5, 2, "CV"), (3000, 3120, 3400), (3025, 3148, 3400)),
        ((0, 0, "rest"), (3400, 3600, 3600), (3400, 3600, 3600)),
    ]


def test_keys_keep_their_phonemes_words_and_first_phoneme_index():
    keys, ph = example()
    gs = [g for g in phasing.phase(keys, ph) if g.kind != "rest"]
    assert [g.first_phoneme for g in gs] == [0, 2, 4, 5, 6]
    assert [g.word for g in gs] == ["bonjour"] * 3 + ["ami"] * 2
    assert [g.group for g in gs] == [0, 0, 0, 1, 1]


def test_a_short_pause_gives_no_rest_key():
    keys, ph = example()
    ph = [PhonemeTime(p.symbol, p.start_ms - (1300 if p.group else 0), p.end_ms - (1300 if p.group else 0), p.group)
          for p in ph]  # "ami" starts 140 ms after "bonjour" ends
    gs = phasing.phase(keys, ph)
    assert [g.kind for g in gs] == ["CV", "CV", "C", "V", "CV", "rest"]
    assert phasing.check(gs) == []


@pytest.mark.parametrize("timing", ["gibert2005", "attina"])
def test_very_fast_speech_never_gives_impossible_overlaps(timing):
    syms = ["p", "a", "t", "i", "k", "u", "s", "t", "ʁ", "a", "i", "ɔ̃", "b", "l", "ø"]
    ph, t = [], 20
    for s in syms:  # 25-45 ms phonemes: far faster than anyone cues
        d = 25 + (len(ph) * 7) % 21
        ph.append(PhonemeTime(s, t, t + d, 0))
        t += d
    keys = keys_for_groups([[Word("x", tuple(syms))]])
    gs = phasing.phase(keys, ph, timing)
    assert phasing.check(gs) == []
    assert min(g.shape_onset_ms for g in gs) >= 0


def test_mismatched_phonemes_are_refused():
    keys, ph = example()
    with pytest.raises(ValueError):
        phasing.phase(keys, ph[:-1])
    ph[0] = PhonemeTime("p", 1000, 1080, 0)
    with pytest.raises(ValueError):
        phasing.phase(keys, ph)
    with pytest.raises(ValueError):
        phasing.phase(keys, example()[1], "nobody2000")


def test_hundredths_round_half_away_from_zero():
    assert phasing.hundredths(62, 250) == 155
    assert phasing.hundredths(-54, 230) == -124
    assert phasing.hundredths(50, 1) == 1 and phasing.hundredths(-50, 1) == -1
    assert phasing.hundredths(21, 120) == 25
