"""Phonetization: espeak-ng through phonemizer, the repairs of shared/notes/espeak-fr.md, the lexicon."""

import pytest

from codec import chart
from codec.errors import InputError
from encoder.phonetize import Lexicon, Phonetizer, default_lexicon, fix_word, phonetize_words


def join(ph):
    return "".join(ph)


def group(words, lexicon=None):
    ph = Phonetizer(lexicon) if lexicon is not None else Phonetizer()
    return [(p.text, join(p.phonemes), p.liaison) for p in ph.phonetize_groups([words])[0]]


@pytest.mark.parametrize("word,phonemes", [
    ("nuage", "nɥaʒ"), ("tuer", "tɥe"), ("huile", "ɥil"), ("bruit", "bʁɥi"),  # ɥ, not y + vowel
    ("cruel", "kʁyɛl"),                                                        # y stays after C + liquid
    ("signal", "siɲal"), ("gagner", "ɡaɲe"),                                  # ɲ, not n + j
    ("panier", "panje"),                                                       # n + j where there is no gn
    ("pôle", "pol"), ("chose", "ʃoz"), ("oignon", "ɔɲɔ̃"),                    # length marks, o/ɔ
    ("shopping", "ʃɔpiŋ"), ("e-mail", "imɛl"),                                 # English phones
    ("chocolat", "ʃɔkɔla"), ("février", "fevʁije"), ("absent", "apsɑ̃"),
])
def test_espeak_defects_of_the_note_are_repaired(word, phonemes):
    assert join(phonetize_words([word])[0]) == phonemes


def test_every_phoneme_out_is_in_the_chart():
    words = "bonjour shopping football week-end Google e-mail smartphone jazz pizza nuage".split()
    for ph in phonetize_words(words):
        assert ph and all(p in chart.table() for p in ph)


def test_liaisons_are_made_where_french_makes_them():
    assert group(["les", "amis"]) == [("les", "lez", "z"), ("amis", "ami", "")]
    assert group(["cent", "ans"])[0] == ("cent", "sɑ̃t", "t")        # espeak-ng misses it
    assert group(["un", "bon", "ami"])[1] == ("bon", "bɔn", "n")     # denasalised
    assert group(["six", "enfants"])[0][1] == "siz"
    assert group(["six", "livres"])[0][1] == "si"


def test_liaisons_espeak_overdoes_are_dropped():
    assert group(["arrivés", "à", "Paris"])[0] == ("arrivés", "aʁive", "")
    assert group(["Dupont", "et", "Martin"])[0] == ("Dupont", "dypɔ̃", "")
    assert group(["les", "héros"])[0] == ("les", "le", "")           # h aspiré


def test_uncertain_words_are_flagged():
    ph = Phonetizer()
    prons = ph.phonetize_groups([["Dupont", "est", "arrivé"], ["le", "week-end", "dernier"]])
    reasons = {(f["word"], f["reason"]) for g in prons for p in g for f in p.flags}
    assert ("Dupont", "liaison") in reasons
    # a word espeak reads as English but the lexicon knows is not flagged
    assert not any(r == "language-switch" for w, r in reasons if w == "week-end")
    un = Phonetizer().phonetize_groups([["le", "brainstorming"]])[0]
    assert any(f["reason"] == "language-switch" for p in un for f in p.flags)


def test_a_user_lexicon_overrides_espeak_and_keeps_liaisons(tmp_path):
    path = tmp_path / "lexique.tsv"
    path.write_text("# noms\nMacron\tmakʁɔ̃\nbidule\tb i d y l\n", encoding="utf-8")
    lex = default_lexicon(str(path))
    assert lex.lookup("MACRON") == ("m", "a", "k", "ʁ", "ɔ̃")
    assert group(["bidule"], lex) == [("bidule", "bidyl", "")]
    assert group(["les", "amis"], lex)[0][2] == "z"


def test_a_bad_lexicon_line_names_file_and_line(tmp_path):
    path = tmp_path / "bad.tsv"
    path.write_text("bonjour\tbɔ̃ʒuʁ\nmauvais sans tabulation\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"bad.tsv:2: a lexicon line is"):
        Lexicon.load(str(path))
    path.write_text("truc\tθ\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"bad.tsv:1: .*not in the LPC chart"):
        Lexicon.load(str(path))


def test_the_starter_lexicon_is_all_chart_phonemes():
    lex = Lexicon.starter()
    assert len(lex) > 40
    assert all(all(p in chart.table() for p in ph) for ph in lex.entries.values())


def test_fix_word_rules_by_themselves():
    assert fix_word("pizza", list("pidzza")) == list("pidza")
    assert fix_word("jouent", ["ʒ", "w"]) == ["ʒ", "u"]
    assert fix_word("poser", ["p", "o", "z", "e"]) == ["p", "o", "z", "e"]        # o kept before z
    assert fix_word("hôtel", ["o", "t", "ɛ", "l"]) == ["o", "t", "ɛ", "l"]        # ô kept
    assert fix_word("immeuble", ["i", "m", "ø", "b", "l"]) == ["i", "m", "œ", "b", "l"]
    assert fix_word("neutre", ["n", "ø", "t", "ʁ"]) == ["n", "ø", "t", "ʁ"]
    assert fix_word("notent", ["n", "o", "t"]) == ["n", "ɔ", "t"]
    assert fix_word("posent", ["p", "o", "z"]) == ["p", "o", "z"]


def test_words_are_phonetized_in_one_batch():
    ph = Phonetizer()
    words = "un deux trois quatre cinq six sept huit neuf dix".split() * 50
    out = ph.phonetize_words(words)
    assert len(out) == len(words) and out[0] == ("œ̃",)
    assert len(ph._iso) == 10  # each distinct word once


def test_words_espeak_merges_are_realigned_and_keep_their_liaisons():
    out = group(["Qu'est-ce", "que", "vous", "en", "pensez"])
    assert [p[0] for p in out] == ["Qu'est-ce", "que", "vous", "en", "pensez"]
    assert out[2] == ("vous", "vuz", "z")
    assert not any(f["reason"] == "no-context" for p in Phonetizer().phonetize_groups(
        [["Qu'est-ce", "que", "vous", "en", "pensez"]])[0] for f in p.flags)


def test_a_lexicon_word_after_an_elided_article_is_found():
    lex = Lexicon({"insee": ("i", "n", "s", "e")})
    assert lex.lookup("l'Insee") == ("l", "i", "n", "s", "e")
    assert lex.lookup("jusqu'insee") == ("ʒ", "y", "s", "k", "i", "n", "s", "e")
    assert lex.lookup("x'insee") is None


def test_the_pronoun_y_after_a_hyphen_is_i_not_the_letter():
    assert group(["Allons-y"])[0][1] == "alɔ̃zi"
    assert group(["vas-y"])[0][1] == "vazi"
