"""The front end end to end: the hand-written reference keys, breath groups, cues, speed."""

import random
import time
from pathlib import Path

import pytest

from codec import chart
from codec.keys import Word, keys_for_groups
from encoder.frontend import JOIN_MAX_GAP_MS, analyze_subtitles, analyze_text, keys_for
from encoder.phonetize import Lexicon

DATA = Path(__file__).parent / "data"
#: issue 2: at least 98 % of the reference keys right
TARGET = 0.98


def load(name):
    rows = []
    for n, line in enumerate((DATA / name).read_text("utf-8").splitlines(), 1):
        if line.startswith("#") or not line.strip():
            continue
        text, phonemes, keys, category = line.split("\t")
        rows.append((n, text, phonemes, keys.split(), category))
    return rows


def edit_distance(a, b):
    d = list(range(len(b) + 1))
    for i in range(1, len(a) + 1):
        prev, d[0] = d[0], i
        for j in range(1, len(b) + 1):
            prev, d[j] = d[j], min(d[j] + 1, d[j - 1] + 1, prev + (a[i - 1] != b[j - 1]))
    return d[-1]


def score(rows):
    """(keys right / reference keys, list of misses); a key is wrong if substituted, missing or extra."""
    total = errors = 0
    misses = []
    for n, text, _ph, ref, _cat in rows:
        got = [f"{k.shape}/{k.placement}" for k in keys_for(analyze_text(text))]
        e = edit_distance(ref, got)
        total += len(ref)
        errors += e
        if e:
            misses.append(f"line {n}: {text!r}: hand {' '.join(ref)} | got {' '.join(got)}")
    return 1 - errors / total, misses


@pytest.mark.parametrize("name", ["reference_keys.tsv", "heldout_keys.tsv", "blind_keys.tsv"])
def test_the_hand_written_reference_keys_are_at_least_98_percent_right(name):
    rows = load(name)
    acc, misses = score(rows)
    assert acc >= TARGET, f"{name}: {acc:.2%} of keys right, below {TARGET:.0%}:\n" + "\n".join(misses)


@pytest.mark.parametrize("name", ["reference_keys.tsv", "heldout_keys.tsv", "blind_keys.tsv"])
def test_the_hand_written_phonemes_are_at_least_98_percent_right(name):
    """Keys can hide a wrong phoneme (t + vowel and a vowel alone both use shape 5): check phonemes too.

    Schwa is left out of the comparison: it is optional in French and never changes a key.
    """
    total = errors = 0
    misses = []
    for n, text, ph, _ref, _ in load(name):
        hand = [p for g in ph.split("|") for p in chart.split_phonemes(g) if p != "ə"]
        got = [p for g in analyze_text(text) for w in g.words for p in w.phonemes if p != "ə"]
        e = edit_distance(hand, got)
        total, errors = total + len(hand), errors + e
        if e:
            misses.append(f"line {n}: {text!r}: hand {''.join(hand)} | got {''.join(got)}")
    assert 1 - errors / total >= TARGET, "\n".join(misses)


def test_the_reference_set_is_large_and_covers_the_chart():
    rows = load("reference_keys.tsv")
    assert len(rows) >= 300
    phonemes = {p for r in rows for g in r[2].split("|") for p in chart.split_phonemes(g)}
    assert phonemes == set(chart.table())
    cats = {r[4].split("-")[0] for r in rows}
    assert {"liaison", "no", "elision", "number", "normalisation", "glide", "gn", "rest"} <= cats
    norm = {r[4] for r in rows if r[4].startswith("normalisation")}
    assert {"normalisation-time", "normalisation-ordinal", "normalisation-century", "normalisation-decimal",
            "normalisation-percent", "normalisation-currency", "normalisation-abbreviation",
            "normalisation-symbol", "normalisation-digits"} <= norm


@pytest.mark.parametrize("name", ["reference_keys.tsv", "heldout_keys.tsv", "blind_keys.tsv"])
def test_the_hand_keys_follow_from_the_hand_phonemes_by_the_chart(name):
    kinds = set()
    for n, text, ph, ref, _ in load(name):
        groups = [[Word("", tuple(chart.split_phonemes(g)))] for g in ph.split("|")]
        keys = keys_for_groups(groups)
        kinds |= {k.kind for k in keys}
        assert [f"{k.shape}/{k.placement}" for k in keys] == ref, f"{name} line {n}: {text}"
    assert kinds >= {"CV", "C", "V"}
    if name == "reference_keys.tsv":
        assert "rest" in kinds


def test_breath_groups_end_at_their_punctuation():
    groups = analyze_text("Bonjour, il est 21h30. Vous venez ? Je… je ne sais pas")
    assert [g.pause_after for g in groups] == [",", ".", "?", "…", ""]
    assert groups[1].text == "il est vingt et une heures trente"
    assert any(f["reason"] == "expanded-number" and f["word"] == "21h30" for f in groups[1].flags)
    keys = keys_for(groups)
    assert [k.kind for k in keys].count("rest") == 4


def test_words_keep_their_boundaries_and_liaison_goes_to_the_next_vowel():
    [g] = analyze_text("les amis")
    assert [(w.text, "".join(w.phonemes)) for w in g.words] == [("les", "lez"), ("amis", "ami")]
    keys = keys_for([g])
    assert [(k.phonemes, k.word, k.word_index) for k in keys] == [
        (("l", "e"), "les", 0), (("z", "a"), "amis", 1), (("m", "i"), "amis", 1)]


def test_speaker_turns_are_separate_breath_groups():
    groups = analyze_text("- Salut !\n- Ça va ?")
    assert [g.text for g in groups] == ["Salut", "Ça va"]


def srt(cues):
    out = []
    for i, (a, b, text) in enumerate(cues, 1):
        f = lambda ms: f"{ms // 3600000:02d}:{ms // 60000 % 60:02d}:{ms // 1000 % 60:02d},{ms % 1000:03d}"
        out.append(f"{i}\n{f(a)} --> {f(b)}\n{text}\n")
    return "\n".join(out)


def test_cues_carry_events_and_warnings(tmp_path):
    p = tmp_path / "journal.srt"
    p.write_text(srt([(0, 2000, "[Musique]"), (2100, 4000, "(rires) <i>Bonsoir.</i>"),
                      (4000, 4000, "Durée nulle.")]), encoding="utf-8")
    an = analyze_subtitles(str(p))
    assert [c.text for c in an.cues] == ["", "Bonsoir.", "Durée nulle."]
    assert [(e.kind, e.text, e.start_ms) for c in an.cues for e in c.events] == [
        ("music", "[Musique]", 0), ("non-speech", "(rires)", 2100)]
    assert an.cues[0].keys == [] and an.cues[1].keys[0].shape == 4
    assert any("zero duration" in w for w in an.warnings)
    s = an.to_score()
    assert len(s.cues) == 3 and len(s.events) == 2 and len(s.keys) == sum(len(c.keys) for c in an.cues)


def test_a_sentence_split_over_two_cues_is_one_breath_group(tmp_path):
    p = tmp_path / "suite.srt"
    p.write_text(srt([(0, 2000, "Il est parti avec..."), (2050, 4000, "... elle, hier."),
                      (4100, 5000, "Et avec"), (4100 + 2000, 8000, "elle aussi.")]), encoding="utf-8")
    an = analyze_subtitles(str(p))
    a, b, c, d = an.cues
    assert a.joins_next and not b.joins_next
    assert a.groups[-1].pause_after == ""
    # avec | elle: k ɛ is one CV key, given to "elle" in the second cue (enchaînement across cues)
    assert a.keys[-1].phonemes != ("k",)
    assert b.keys[0].phonemes == ("k", "ɛ") and b.keys[0].word == "elle"
    # same words with a 2 s gap: two breath groups, the k alone at the side
    assert not c.joins_next and c.keys[-1].phonemes == ("k",) and c.keys[-1].placement == 1
    assert 2000 > JOIN_MAX_GAP_MS


def film(n, seed=12):
    rng = random.Random(seed)
    words = ("le la les un une des mon ton notre votre il elle nous vous ils on président ministre "
             "journal enfant maison voiture ville pays monde travail école hôpital soleil montagne "
             "signal nuage chocolat février absent arrive part parle mange regarde attend pense veut "
             "doit peut est sont ont très plus bien jamais toujours aujourd'hui demain hier ici là "
             "grand petit bon nouveau vieux beau Paris Marseille Dupont Martin week-end shopping").split()
    extras = ["à 21h30", "le 1er mai", "le XXe siècle", "3,5 %", "12 €", "M. Dupont", "1 500", "etc."]
    cues, t = [], 1000
    for _i in range(n):
        k = rng.randint(3, 12)
        text = " ".join(rng.choice(words) for _ in range(k))
        if rng.random() < 0.3:
            text += " " + rng.choice(extras)
        text = text[0].upper() + text[1:] + rng.choice([".", ",", " ?", " !", "...", ""])
        if rng.random() < 0.3:
            text = text.replace(" ", "\n", 1)
        if rng.random() < 0.05:
            text = "[Musique] " + text
        d = rng.randint(900, 4000)
        cues.append((t, t + d, text))
        t += d + rng.randint(0, 800)
    return cues


@pytest.mark.slow
def test_a_film_of_1500_cues_is_analysed_within_a_generous_bound(tmp_path):
    p = tmp_path / "film.srt"
    p.write_text(srt(film(1500)), encoding="utf-8")
    t0, c0 = time.perf_counter(), time.process_time()
    an = analyze_subtitles(str(p), Lexicon())  # a fresh phonetizer: nothing cached
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    assert len(an.cues) == 1500 and sum(len(c.keys) for c in an.cues) > 20000
    # target 2 s (issue 2), about 0.8 s of CPU here. The bound is on this process's CPU time
    # (espeak-ng runs in it): wall time on a shared 2-core machine says more about the others.
    assert cpu < 4.0, f"1500 cues took {cpu:.2f} s of CPU ({wall:.2f} s wall)"


def test_words_in_another_script_are_flagged_not_spelled_out():
    [g] = analyze_text("Il a dit 東京 hier")
    assert [w.text for w in g.words] == ["Il", "a", "dit", "hier"]
    assert {"word": "東京", "reason": "foreign-script", "as": ""} in g.flags


def test_progress_is_reported_while_phonetizing(tmp_path):
    p = tmp_path / "film.srt"
    p.write_text(srt(film(300, seed=5)), encoding="utf-8")
    seen = []
    import encoder.frontend as fe
    old = fe.BATCH_GROUPS
    fe.BATCH_GROUPS = 100
    try:
        an = analyze_subtitles(str(p), progress=lambda done, total: seen.append((done, total)))
    finally:
        fe.BATCH_GROUPS = old
    total = sum(len(c.groups) for c in an.cues)
    assert len(seen) >= 3 and seen[-1] == (total, total)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_a_cue_in_another_script_is_never_dropped_without_a_warning(tmp_path):
    p = tmp_path / "s.srt"
    p.write_text("1\n00:00:01,000 --> 00:00:02,000\nمرحبا بكم\n\n"
                 "2\n00:00:03,000 --> 00:00:04,000\n你好，世界 Bonjour.\n\n"
                 "3\n00:00:05,000 --> 00:00:06,000\nSuper 😀 !\n", encoding="utf-8")
    an = analyze_subtitles(str(p))
    assert [len([k for k in c.keys if k.kind != "rest"]) > 0 for c in an.cues] == [False, True, True]
    w = [x for x in an.warnings if "Latin alphabet" in x]
    assert len(w) == 2 and "cue 1 (line 2)" in w[0] and "مرحبا بكم" in w[0]
    assert "cue 2 (line 6)" in w[1] and "你好 世界" in w[1]              # an emoji is not a word: no warning


def test_if_a_speaker_change_between_two_cues_is_a_breath_group_boundary(tmp_path):
    from cuecast.material.subfiles import SubCue, write
    for second, joined in (("yellow", True), ("cyan", False)):
        cues = [SubCue(1000, 2500, (("yellow", "Je pense que…"),)),
                SubCue(2600, 4000, ((second, "…nous avons gagné."),))]
        f = write("ttml", cues, tmp_path / f"run-on-{second}.ttml")
        an = analyze_subtitles(f.path)
        assert an.cues[0].joins_next is joined, second
