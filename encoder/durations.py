"""A French duration model: phoneme durations and pauses, fitted to an interval.

input:  breath groups (sequences of ``codec.keys.Word`` with their phonemes)
        and the pause after each group (ms), or the punctuation that ends it;
output: each phoneme's duration (ms), then phoneme times (``PhonemeTime``)
        laid out in a given interval (a subtitle cue, or a stretch of speech
        found in the programme's audio).

The model is the classic multiplicative one (Klatt 1979; for French
Bartkova & Sorin 1987): an intrinsic duration per phoneme at a normal rate,
times factors for its position:

  - phrase-final lengthening: the last syllable of a breath group, vowel
    x1.6 and coda consonants x1.3 (French accentuates the group's last
    syllable by lengthening it);
  - word-final syllable inside a group: vowel x1.1;
  - consonant in a cluster (next to another consonant): x0.8;
  - schwa: short (55 ms) and x0.8 more when not phrase-final.

Pauses follow punctuation: 500 ms after . ! ? …, 250 ms after , ; : and
dashes, none otherwise. The whole is then scaled to the interval it must
fill (``FIT_SCALE`` bounds the stretch: real speech is not slowed down to
twice its rate to fill a long cue; the speech then starts at the interval's
start and ends early).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from codec import chart
from codec.keys import Word
from codec.score import PhonemeTime

#: intrinsic durations (ms) at a normal rate (about 12 phonemes a second)
INTRINSIC_MS: dict[str, int] = {
    # vowels
    "a": 85, "o": 85, "œ": 80, "ə": 55, "i": 70, "ɔ̃": 100, "ɑ̃": 105, "ɛ": 80, "u": 75,
    "ɔ": 80, "ɛ̃": 100, "ø": 85, "œ̃": 100, "y": 70, "e": 80,
    # consonants and glides
    "p": 75, "t": 70, "k": 80, "b": 65, "d": 60, "ɡ": 65, "f": 85, "s": 95, "ʃ": 95,
    "v": 60, "z": 70, "ʒ": 70, "m": 65, "n": 60, "ɲ": 75, "ŋ": 70, "l": 55, "ʁ": 55,
    "j": 55, "w": 50, "ɥ": 50,
}
assert set(INTRINSIC_MS) == set(chart.inventory())

#: factors in hundredths
FINAL_VOWEL = 160
FINAL_CODA = 130
WORD_FINAL_VOWEL = 110
CLUSTER = 80
SCHWA_NONFINAL = 80

PAUSE_SENTENCE_MS = 500
PAUSE_CLAUSE_MS = 250
SENTENCE_END = ".!?…"
CLAUSE_END = ",;:—–-"

#: the scale applied to the model to fill an interval stays within these (hundredths)
FIT_SCALE = (50, 160)


@dataclass(frozen=True)
class Unit:
    """A phoneme (or a pause "_") with its modelled duration."""
    symbol: str
    duration_ms: int
    group: int
    word: int  # word index within the group, -1 for a pause


def pause_for_text(text: str) -> int:
    """The pause (ms) after a group that ends with ``text``."""
    t = text.rstrip(" \t\n\u00a0\u202f»\"')]”")
    if not t:
        return 0
    if t[-1] in SENTENCE_END:
        return PAUSE_SENTENCE_MS
    if t[-1] in CLAUSE_END:
        return PAUSE_CLAUSE_MS
    return 0


def _syllable_nuclei(syms: Sequence[str]) -> list[int]:
    return [i for i, s in enumerate(syms) if chart.is_vowel(s)]


def group_durations(words: Sequence[Word], group: int = 0) -> list[Unit]:
    """Modelled durations of one breath group's phonemes."""
    flat = [(chart.normalize(p), wi) for wi, w in enumerate(words) for p in w.phonemes]
    syms = [s for s, _ in flat]
    n = len(syms)
    if n == 0:
        return []
    vowel = [chart.is_vowel(s) for s in syms]
    nuclei = _syllable_nuclei(syms)
    last_nucleus = nuclei[-1] if nuclei else -1
    word_last_nucleus: dict[int, int] = {}
    for i in nuclei:
        word_last_nucleus[flat[i][1]] = i
    out: list[Unit] = []
    for i, (s, wi) in enumerate(flat):
        d = INTRINSIC_MS[s] * 100
        if vowel[i]:
            if i == last_nucleus:
                d = d * FINAL_VOWEL // 100
            elif word_last_nucleus.get(wi) == i:
                d = d * WORD_FINAL_VOWEL // 100
            if s == "ə" and i != last_nucleus:
                d = d * SCHWA_NONFINAL // 100
        else:
            if (i > 0 and not vowel[i - 1]) or (i + 1 < n and not vowel[i + 1]):
                d = d * CLUSTER // 100
            if i > last_nucleus >= 0:
                d = d * FINAL_CODA // 100
        out.append(Unit(s, (d + 50) // 100, group, wi))
    return out


def units(groups: Sequence[Sequence[Word]], pauses: Sequence[int] | None = None) -> list[Unit]:
    """Phonemes and pauses of several groups; ``pauses[g]`` follows group g (last one dropped)."""
    out: list[Unit] = []
    pending = 0
    for g, words in enumerate(groups):
        us = group_durations(words, g)
        if not us:
            continue
        if out and pending > 0:
            out.append(Unit("_", pending, out[-1].group, -1))
        out.extend(us)
        pending = int(pauses[g]) if pauses is not None and g < len(pauses) else 0
    return out


def natural_ms(us: Sequence[Unit]) -> int:
    return sum(u.duration_ms for u in us)


def lay_out(us: Sequence[Unit], start_ms: int, end_ms: int) -> list[PhonemeTime]:
    """Phoneme times filling exactly [start_ms, end_ms] in proportion to the durations.

    Boundaries are rounded from the cumulative sums, so the total is exact and
    no phoneme is shorter than it should be by more than 1 ms of rounding.
    """
    total = natural_ms(us)
    span = max(0, end_ms - start_ms)
    out: list[PhonemeTime] = []
    cum = 0
    prev = start_ms
    for u in us:
        cum += u.duration_ms
        b = start_ms + (cum * span + total // 2) // total if total else start_ms
        if u.symbol != "_":
            out.append(PhonemeTime(u.symbol, prev, b, u.group))
        prev = b
    return out


def fit(us: Sequence[Unit], start_ms: int, end_ms: int, scale: tuple[int, int] = FIT_SCALE) -> list[PhonemeTime]:
    """Lay the units out from ``start_ms``, scaled to end at ``end_ms`` within ``scale``.

    A cue longer than the speech stretched ``scale[1]/100`` times ends the
    speech early; a shorter one squeezes it down to ``scale[0]/100`` and lets it
    run past ``end_ms``.
    """
    total = natural_ms(us)
    if total == 0:
        return []
    span = max(1, end_ms - start_ms)
    s = min(max(span * 100 // total, scale[0]), scale[1])
    return lay_out(us, start_ms, start_ms + total * s // 100)


def place_in_cue(groups: Sequence[Sequence[Word]], pauses: Sequence[int] | None,
                 start_ms: int, end_ms: int) -> list[PhonemeTime]:
    """The duration model's phoneme times for one subtitle cue."""
    return fit(units(groups, pauses), start_ms, end_ms)
