"""encoder.durations: intrinsic durations, position factors, pauses, fitting to a cue."""

from codec.keys import Word
from encoder import durations as du


def w(text, phon):
    return Word(text, tuple(phon.split()))


def test_group_final_vowel_is_lengthened_by_the_hand_computed_factor():
    us = du.group_durations([w("le", "l ə"), w("chat", "ʃ a")])
    # l 55, ə 55*0.8=44 (word-final but non-final schwa: 55*1.1*0.8=48.4 -> 48), ʃ 95, a 85*1.6=136
    assert [(u.symbol, u.duration_ms) for u in us] == [("l", 55), ("ə", 48), ("ʃ", 95), ("a", 136)]


def test_clusters_shorten_and_codas_of_the_last_syllable_lengthen():
    us = du.group_durations([w("arbre", "a ʁ b ʁ")])
    # a is the last nucleus: 136; ʁ b ʁ are in a cluster (x0.8) and coda (x1.3): 55*0.8*1.3=57.2, 65*1.04=67.6
    assert [u.duration_ms for u in us] == [136, 57, 68, 57]


def test_pauses_follow_punctuation():
    assert du.pause_for_text("Bonjour.") == du.PAUSE_SENTENCE_MS
    assert du.pause_for_text("Bonjour, ") == du.PAUSE_CLAUSE_MS
    assert du.pause_for_text("« Viens ! »") == du.PAUSE_SENTENCE_MS
    assert du.pause_for_text("et puis") == 0


def test_units_insert_pauses_between_groups_only():
    us = du.units([[w("oui", "w i")], [w("non", "n ɔ̃")]], [250, 500])
    assert [u.symbol for u in us] == ["w", "i", "_", "n", "ɔ̃"]
    assert us[2].duration_ms == 250


def test_lay_out_fills_the_interval_exactly_and_in_order():
    us = du.units([[w("bonjour", "b ɔ̃ ʒ u ʁ")], [w("madame", "m a d a m")]], [500])
    ph = du.lay_out(us, 1000, 2999)
    assert ph[0].start_ms == 1000 and ph[-1].end_ms == 2999
    assert all(a.end_ms <= b.start_ms for a, b in zip(ph, ph[1:]))
    # the pause sits between the two groups
    assert ph[5].start_ms - ph[4].end_ms > 200


def test_fit_does_not_stretch_speech_beyond_the_limit():
    us = du.units([[w("oui", "w i")]])
    nat = du.natural_ms(us)
    ph = du.fit(us, 0, 10_000)
    assert ph[-1].end_ms == nat * du.FIT_SCALE[1] // 100
    ph = du.fit(us, 0, nat)
    assert ph[-1].end_ms == nat
    ph = du.fit(us, 0, 10)
    assert ph[-1].end_ms == nat * du.FIT_SCALE[0] // 100


def test_empty_groups_give_nothing():
    assert du.units([[], [w("", "")]]) == []
    assert du.fit([], 0, 1000) == []
