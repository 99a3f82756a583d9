"""encoder.review.session: the cues as the page shows them, and the pronunciation editor."""

from __future__ import annotations

import pytest

from codec.errors import InputError, PhonemeError
from codec.keys import Word, keys_for_group
from encoder.review.session import (ReviewSession, check_phonemes, check_word, write_lexicon_entry)

from .conftest import FLAGGED, LINES

KOWALCZYK = "kɔvalʃik"   # how the name is said, not how espeak guesses it


def test_check_phonemes_takes_chart_symbols_with_or_without_spaces():
    assert check_phonemes("kɔvalʃik") == ("k", "ɔ", "v", "a", "l", "ʃ", "i", "k")
    assert check_phonemes("b ɔ̃ ʒ u ʁ") == ("b", "ɔ̃", "ʒ", "u", "ʁ")
    assert check_phonemes("r") == ("ʁ",)  # the chart's aliases


def test_check_phonemes_names_the_symbol_outside_the_chart():
    with pytest.raises(PhonemeError, match="'x'"):
        check_phonemes("kɔvalxik")
    with pytest.raises(PhonemeError):
        check_phonemes(42)


@pytest.mark.parametrize("bad", ["", "   ", "a\tb", "mot#2", "123", "x" * 65, None])
def test_check_word_refuses_what_a_lexicon_line_cannot_hold(bad):
    with pytest.raises(InputError):
        check_word(bad)


def test_writing_an_entry_keeps_comments_and_other_entries(tmp_path):
    lex = tmp_path / "lex.tsv"
    lex.write_text("# mine\nshopping\tʃɔpiŋ\nkowalczyk\tk o\n# end\n", "utf-8")
    write_lexicon_entry(lex, "Kowalczyk", ("k", "ɔ", "v", "a", "l", "ʃ", "i", "k"))
    assert lex.read_text("utf-8") == "# mine\nshopping\tʃɔpiŋ\nKowalczyk\tk ɔ v a l ʃ i k\n# end\n"
    write_lexicon_entry(lex, "Bordeaux", ("b", "ɔ", "ʁ", "d", "o"))
    write_lexicon_entry(lex, "SHOPPING", ())
    assert lex.read_text("utf-8").splitlines() == ["# mine", "Kowalczyk\tk ɔ v a l ʃ i k", "# end",
                                                   "Bordeaux\tb ɔ ʁ d o"]
    assert [p.name for p in tmp_path.iterdir()] == ["lex.tsv"]  # no part file left behind


def test_a_new_lexicon_file_is_created_with_a_header(tmp_path):
    lex = tmp_path / "new.tsv"
    write_lexicon_entry(lex, "Kowalczyk", ("k", "ɔ"))
    lines = lex.read_text("utf-8").splitlines()
    assert lines[0].startswith("#") and lines[1] == "Kowalczyk\tk ɔ"


@pytest.fixture
def session(sample, tmp_path):
    return ReviewSession(sample.programme, sample.subs, tmp_path / "user.tsv")


def test_the_names_espeak_guesses_are_flagged_on_their_words(session):
    j = session.cues_json()
    assert [c["index"] for c in j["cues"]] == [1, 2, 3]
    words = {w["text"]: w for c in j["cues"] for g in c["groups"] for w in g["words"]}
    assert {f["reason"] for f in words[FLAGGED]["flags"]} == {"not-in-lexicon"}
    assert any(f["reason"] == "expanded-number" for f in words["vingt"]["flags"])
    assert not words["train"]["flags"]
    assert j["cues"][0]["n_flags"] >= 1 and j["cues"][0]["text"] == LINES[0][1]


def test_a_correction_writes_the_lexicon_and_recues_every_cue_using_the_word(session, tmp_path):
    before = session.cues_json()["cues"]
    edit = session.set_pronunciation(FLAGGED, KOWALCZYK)
    assert edit.cues_using == [1, 3]
    assert edit.changed == [1, 3]
    assert (tmp_path / "user.tsv").read_text("utf-8").splitlines()[-1] == f"{FLAGGED}\tk ɔ v a l ʃ i k"
    after = session.cues_json()["cues"]
    assert after[1]["keys"] == before[1]["keys"]  # cue 2 does not say it
    # the word's keys are the chart's for the corrected phonemes (computed here independently)
    want = [(k.shape, k.placement) for k in keys_for_group([Word(FLAGGED, tuple(KOWALCZYK))])]
    for c in (after[0], after[2]):
        got = [(k["shape"], k["placement"]) for k in c["keys"] if k["word"] == FLAGGED]
        assert got and set(got) <= set(want)
        w = [w for g in c["groups"] for w in g["words"] if w["text"] == FLAGGED][0]
        assert w["phonemes"] == list(KOWALCZYK) and w["in_user_lexicon"]
    assert session.version == 1


def test_a_bad_correction_changes_nothing(session, tmp_path):
    before = session.cues_json()
    with pytest.raises(PhonemeError):
        session.set_pronunciation(FLAGGED, "kɔvalθik")
    assert not (tmp_path / "user.tsv").exists()
    assert session.cues_json() == before


def test_an_empty_correction_removes_the_entry(session, tmp_path):
    espeak = session.cues_json()["cues"][0]["keys"]
    session.set_pronunciation(FLAGGED, KOWALCZYK)
    session.set_pronunciation(FLAGGED.lower(), "")
    assert FLAGGED not in (tmp_path / "user.tsv").read_text("utf-8")
    assert session.cues_json()["cues"][0]["keys"] == espeak


def test_an_existing_user_lexicon_is_read_at_start(sample, tmp_path):
    lex = tmp_path / "mine.tsv"
    lex.write_text(f"{FLAGGED}\t{KOWALCZYK}\n", "utf-8")
    s = ReviewSession(sample.programme, sample.subs, lex)
    w = [w for g in s.cues_json()["cues"][0]["groups"] for w in g["words"] if w["text"] == FLAGGED][0]
    assert w["phonemes"] == list(KOWALCZYK) and w["in_user_lexicon"]


def test_the_default_lexicon_lives_beside_the_programme(sample):
    s = ReviewSession(sample.programme, sample.subs)
    assert s.lexicon_path == sample.folder / "prog.lexicon.tsv"
    assert not s.lexicon_path.exists()  # nothing written until a correction


def test_a_cue_preview_is_the_score_around_its_speech_from_zero(session):
    lo, hi = session.preview_window(2)
    sc = session.preview_score(2)
    assert lo >= 0 and hi > lo and sc.duration_ms == hi - lo
    assert sc.keys and all(0 <= k.placement_target_ms <= hi - lo for k in sc.keys)
    assert sc.phonemes[0].start_ms >= 0 and sc.phonemes[-1].end_ms <= hi - lo
    # the speech of cue 2 only: "le train part à vingt heures trente"
    assert "".join(p.symbol for p in sc.phonemes).startswith("lətʁɛ̃")
    with pytest.raises(InputError):
        session.preview_window(99)


def test_with_audio_the_cues_are_timed_on_the_speech(sample, audio, tmp_path):
    s = ReviewSession(sample.programme, sample.subs, tmp_path / "u.tsv", audio=audio)
    j = s.cues_json()
    assert j["timing"]["aligned_to_audio"] >= 2
    for c, (at, _, _, _) in zip(j["cues"], LINES):
        if c["alignment"] == "audio":
            assert abs(c["speech_ms"][0] - at) < 250   # where the speech really starts, not the subtitle
