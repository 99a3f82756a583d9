"""Subtitle clean-up: markup, speakers, descriptions, run-on cues."""

import pytest

from encoder.textclean import clean_cue_text, event_kind, strip_markup


@pytest.mark.parametrize("raw,text", [
    ("<i>Bonjour</i> à tous.", "Bonjour à tous."),
    ("{\\an8}<b>Alerte</b> météo.", "Alerte météo."),
    ('<font color="#ffff00">Tu viens&nbsp;?</font>', "Tu viens ?"),
    ("<c.yellow.bg_blue>Bleu</c> et <u>jaune</u>", "Bleu et jaune"),
    ("<ruby>東<rt>とう</rt></ruby>京", "東京"),
    ("Il est <00:00:01.500>parti.", "Il est parti."),
    ("Fin de\nligne coupée.", "Fin de ligne coupée."),
    ("Ligne\\Ncoupée ASS.", "Ligne coupée ASS."),
    ("Tom &amp; Jerry", "Tom & Jerry"),
    # pysrt's capability tester: override blocks and control codes hidden, other braces' words shown
    ("Cachés : {\\some_tag} {Y:i}, montré : {texte normal}", "Cachés : , montré : texte normal"),
])
def test_if_markup_and_line_breaks_are_removed(raw, text):
    assert clean_cue_text(raw).text == text


def test_if_speaker_dashes_make_turns():
    c = clean_cue_text("- Salut !\n- Ça va ?")
    assert c.turns == ["Salut !", "Ça va ?"]


def test_if_a_negative_number_is_not_a_speaker_dash():
    assert clean_cue_text("-5 degrés ce matin.").turns == ["-5 degrés ce matin."]


def test_if_speaker_labels_and_voice_tags_are_kept_apart():
    c = clean_cue_text("JEAN : Viens ici.")
    assert c.turns == ["Viens ici."] and c.speakers == ["JEAN"]
    v = clean_cue_text("<v Marie>Oui.</v>\n<v Paul>Non.</v>")
    assert v.turns == ["Oui.", "Non."] and v.speakers == ["Marie", "Paul"]


@pytest.mark.parametrize("raw,desc,kind,left", [
    ("[Musique]", "[Musique]", "music", []),
    ("(rires) Oh non !", "(rires)", "non-speech", ["Oh non !"]),
    ("♪ La vie en rose ♪", "♪ La vie en rose ♪", "music", []),
    ("Écoutez. [Sonnerie de téléphone]", "[Sonnerie de téléphone]", "non-speech", ["Écoutez."]),
    ("*soupir*", "*soupir*", "non-speech", []),
    ("MUSIQUE DOUCE\nBonsoir.", "MUSIQUE DOUCE", "music", ["Bonsoir."]),
    ("RIRES", "RIRES", "non-speech", []),
])
def test_if_hearing_impaired_descriptions_become_events_not_speech(raw, desc, kind, left):
    c = clean_cue_text(raw)
    assert c.nonspeech == [desc]
    assert event_kind(desc) == kind
    assert c.turns == left


def test_if_ellipses_mark_run_on_cues():
    a, b = clean_cue_text("Les étudiants sont arrivés..."), clean_cue_text("... devant le ministère.")
    assert a.ends_open and a.ends_ellipsis and not a.starts_continued
    assert b.starts_continued and not b.ends_open and b.turns == ["devant le ministère."]
    assert clean_cue_text("une phrase sans fin").ends_open
    assert not clean_cue_text("Fini.").ends_open


def test_if_strip_markup_returns_voice_names():
    text, speakers = strip_markup("<v.loud Jean Dupont>Ah !</v>")
    assert text == "Ah !" and speakers == ["Jean Dupont"]


def test_a_shouted_line_is_speech_not_a_description():
    assert clean_cue_text("AU SECOURS !").turns == ["AU SECOURS !"]
    assert clean_cue_text("JE NE SAIS PAS").turns == ["JE NE SAIS PAS"]
    assert clean_cue_text("ARRÊTEZ CE BRUIT !").turns == ["ARRÊTEZ CE BRUIT !"]


def test_if_control_bytes_of_a_damaged_file_are_not_left_inside_words():
    assert clean_cue_text("Bon\x00jour à\x1b tous.").turns == ["Bonjour à tous."]


def test_if_an_html_line_break_separates_words_rather_than_glueing_them():
    assert clean_cue_text("Bonjour<br>tout le monde").turns == ["Bonjour tout le monde"]
    assert clean_cue_text("Bonjour<BR/>tout<p>le monde</p>").turns == ["Bonjour tout le monde"]
    assert clean_cue_text("- Oui ?<br />- Non.").turns == ["Oui ?", "Non."]


def test_if_a_word_cut_with_a_hyphen_at_the_line_s_end_is_one_word_again():
    assert clean_cue_text("C'est extra-\nordinaire !").turns == ["C'est extra-ordinaire !"]
    assert clean_cue_text("Un porte-\nmonnaie.").turns == ["Un porte-monnaie."]
    assert clean_cue_text("Il part -\nDemain.").turns == ["Il part - Demain."]          # not a cut word
