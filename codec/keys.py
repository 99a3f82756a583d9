"""Phonemes -> LPC keys, by the coding rules of the chart.

input: breath groups, each a sequence of words with their pronounced phonemes
       (after liaison, elision and enchaînement);
output: keys (shape, placement) with the phonemes each covers, its word, its
        kind (CV, C, V, rest) and its position in the breath group.

Rules (``shared/reference/lpc-chart.md``):
  CV     consonant immediately followed by a vowel: the consonant's shape at the
         vowel's placement; syllabified across word boundaries in a breath group.
  C      consonant followed by a consonant or by the end of the group: its shape
         at the side. A consonant before a schwa is a CV at the side (ə is side).
  V      vowel with no consonant before it: shape 5 at its placement.
  rest   (0, 0) between breath groups.
A key's word is the word of its vowel (liaison: *les amis* -> [z a] belongs to
*amis*), or of its consonant for a C key.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Iterable, Sequence

from . import chart

KINDS = ("CV", "C", "V", "rest")


@dataclass(frozen=True)
class Word:
    """A pronounced word: its written form and its phonemes (chart symbols)."""
    text: str
    phonemes: tuple[str, ...]


@dataclass(frozen=True)
class Key:
    shape: int
    placement: int
    phonemes: tuple[str, ...]
    word: str
    kind: str
    #: index of the key within its breath group (rest keys: -1)
    position: int = 0
    #: index of the breath group
    group: int = 0
    #: index of the word within the breath group (rest keys: -1)
    word_index: int = 0

    @property
    def code(self) -> str:
        """The paper's two-digit notation, placement first: key 24 = mouth, shape 4."""
        return f"{self.placement}{self.shape}"

    def to_json(self) -> dict:
        d = asdict(self)
        d["phonemes"] = list(self.phonemes)
        return d


REST_KEY = Key(chart.REST, chart.REST, (), "", "rest", -1, 0, -1)


def keys_for_group(words: Sequence[Word], group: int = 0) -> list[Key]:
    """Keys of one breath group."""
    flat: list[tuple[str, int]] = [
        (chart.normalize(p), wi) for wi, w in enumerate(words) for p in w.phonemes
    ]
    keys: list[Key] = []
    i, n = 0, len(flat)
    while i < n:
        p, wi = flat[i]
        ph = chart.phone(p)
        if ph.is_vowel:
            keys.append(Key(chart.SHAPE_VOWEL_ALONE, ph.cue, (p,), words[wi].text, "V",
                            len(keys), group, wi))
            i += 1
            continue
        if i + 1 < n and chart.phone(flat[i + 1][0]).is_vowel:
            v, vwi = flat[i + 1]
            keys.append(Key(ph.cue, chart.placement_of(v), (p, v), words[vwi].text, "CV",
                            len(keys), group, vwi))
            i += 2
            continue
        keys.append(Key(ph.cue, chart.PLACEMENT_SIDE, (p,), words[wi].text, "C",
                        len(keys), group, wi))
        i += 1
    return keys


def keys_for_groups(groups: Iterable[Sequence[Word]]) -> list[Key]:
    """Keys of several breath groups, with the rest key between them."""
    out: list[Key] = []
    for g, words in enumerate(groups):
        ks = keys_for_group(words, g)
        if not ks:
            continue
        if out:
            out.append(Key(chart.REST, chart.REST, (), "", "rest", -1, g, -1))
        out.extend(ks)
    return out


def keys_for_phonemes(phonemes: str | Sequence[str], word: str = "") -> list[Key]:
    """Keys for a bare phoneme string (one word, one breath group)."""
    syms = chart.split_phonemes(phonemes) if isinstance(phonemes, str) else [chart.normalize(p) for p in phonemes]
    return keys_for_group([Word(word, tuple(syms))])


def predicted_key(phonemes: Sequence[str]) -> tuple[int, int]:
    """(shape, placement) the chart gives for the phonemes one key covers."""
    ks = keys_for_phonemes(phonemes)
    if len(ks) != 1:
        raise ValueError(f"{phonemes!r} is not one key")
    return ks[0].shape, ks[0].placement
