"""encoder.align: DTW alignment of cue phonemes to speech over beds, with known truth."""

import numpy as np
import pytest

from cuecast.material.timed import make_programme, onset_errors
from encoder import align


@pytest.fixture(scope="module")
def music():
    P = make_programme(21, 22, bed="music", snr_db=8, vary=True)
    return P, align.ProgrammeAudio(P.samples, P.sample_rate)


def symbols_of(text):
    return [p[0] for p in align.reference(text).phonemes]


def align_all(P, prog):
    out, prev = [], 0
    for c in P.cues:
        al = align.align_cue(prog, c.text, symbols_of(c.text), c.start_ms, c.end_ms, lo_ms=prev)
        out.append((c, al))
        if al.phonemes:
            prev = al.phonemes[-1].end_ms
    return out


@pytest.mark.slow
def test_onsets_over_music_are_within_the_targets(music):
    P, prog = music
    assert all(u.voice not in align.REFERENCE_VOICES for u in P.utterances)
    errs = []
    for c, al in align_all(P, prog):
        assert al.phonemes is not None, al.note
        truth = [p for u in c.utterances for p in P.utterances[u].phonemes]
        errs.append(onset_errors(truth, [(p.symbol, p.start_ms, p.end_ms) for p in al.phonemes]))
    e = np.concatenate(errs)
    assert len(e) > 100
    assert np.median(e) <= 30 and np.percentile(e, 95) <= 80


def test_phonemes_stay_inside_the_speech_span_and_in_order(music):
    P, prog = music
    for _c, al in align_all(P, prog):
        a, b = al.speech
        assert all(a <= p.start_ms <= p.end_ms <= b for p in al.phonemes)
        assert all(p.start_ms <= q.start_ms for p, q in zip(al.phonemes, al.phonemes[1:]))


def test_a_cue_over_silence_is_not_aligned_and_says_why():
    P = make_programme(22, 8, bed="none")
    prog = align.ProgrammeAudio(P.samples, P.sample_rate)
    end = P.utterances[-1].end_ms
    al = align.align_cue(prog, "Il fait beau.", symbols_of("Il fait beau."), end + 1000, end + 2000,
                         lo_ms=end + 300)
    assert al.phonemes is None and "no speech" in al.note


def test_a_different_sentence_is_rejected(music):
    P, prog = music
    u = P.utterances[0]
    other = "Voici les résultats du tirage de ce soir." if "tirage" not in u.text else \
        "Le chat dort sur le canapé du salon."
    al = align.align_cue(prog, other, symbols_of(other), u.start_ms, u.end_ms)
    assert al.phonemes is None, al.detail


def test_subsequence_dtw_finds_a_shifted_copy_and_holds_in_pauses():
    rng = np.random.default_rng(0)
    ref = rng.standard_normal((30, 4))
    prog = rng.standard_normal((80, 4)) * 3
    # the programme holds ref[:15] at frames 20..34, pauses 10 frames, then ref[15:] at 45..59
    prog[20:35] = ref[:15]
    prog[45:60] = ref[15:]
    C = np.sqrt(((ref[:, None, :] - prog[None, :, :]) ** 2).sum(-1))
    hpen = np.full(30, 5.0)
    hpen[14] = 0.0  # a pause row in the reference
    C[14, 35:45] = 0.0
    entry, total = align.subsequence_dtw(C, C + hpen[:, None], np.full(30, 5.0))
    assert list(entry[:15]) == list(range(20, 35))
    assert list(entry[15:]) == list(range(45, 60))


def test_unmatched_front_end_phonemes_are_spread_between_their_neighbours():
    ref = [("b", 0, 100), ("ɔ̃", 100, 300), ("ʒ", 300, 400), ("u", 400, 600)]
    got = align._map_symbols(["b", "ɔ̃", "ʒ", "j", "u"], ref)
    assert got[:3] == [(0, 100), (100, 300), (300, 400)]
    assert got[3] == (400, 400) and got[4] == (400, 600)
    got = align._map_symbols(["p", "ɔ̃"], ref)
    assert got[0] == (0, 100) and got[1] == (100, 300)
