"""The LPC chart as data: phoneme -> hand shape (consonants) or placement (vowels).

The table lives in ``codec/data/lpc_chart.tsv`` and is loaded once. Shapes are
numbered 1-8 and placements 1-5 as in the paper; 0 is the rest position.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

from .errors import PhonemeError

REST = 0
#: shape used for a vowel with no consonant before it
SHAPE_VOWEL_ALONE = 5
#: placement used for a consonant with no vowel after it (and before a schwa)
PLACEMENT_SIDE = 1
N_SHAPES = 8
N_PLACEMENTS = 5

PLACEMENT_NAMES = {0: "rest", 1: "side", 2: "mouth", 3: "chin", 4: "cheek", 5: "throat"}
#: the finger that points at the placement: index (1) for shapes 1 and 6, middle (2) otherwise
REFERENCE_FINGER = {s: (1 if s in (1, 6) else 2) for s in range(0, N_SHAPES + 1)}

#: spellings other tools use for the chart's phonemes
ALIASES = {"g": "ɡ", "r": "ʁ", "ɑ": "a", "ʀ": "ʁ", "ɹ": "ʁ", "ɾ": "ʁ", "ɐ": "a", "ɒ": "ɔ",
           "ɜ": "œ", "ʌ": "œ", "ɪ": "i", "ʊ": "u", "ɵ": "ø", "æ": "a", "ɑ̃": "ɑ̃", "ɒ̃": "ɑ̃"}


@dataclass(frozen=True)
class Phone:
    symbol: str
    cls: str  # "C", "G" or "V"
    cue: int  # shape for C/G, placement for V
    example: str

    @property
    def is_vowel(self) -> bool:
        return self.cls == "V"


@lru_cache(maxsize=1)
def table() -> dict[str, Phone]:
    """The 36 phonemes of the chart, keyed by IPA symbol."""
    text = resources.files(__package__).joinpath("data/lpc_chart.tsv").read_text("utf-8")
    out: dict[str, Phone] = {}
    for line in text.splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        sym, cls, cue, example = line.split("\t")
        out[sym] = Phone(sym, cls, int(cue), example)
    return out


def inventory() -> list[str]:
    """Phoneme symbols of the chart, in table order."""
    return list(table())


def normalize(symbol: str) -> str:
    """Map another tool's spelling of a phoneme onto the chart's; raise if unknown."""
    sym = ALIASES.get(symbol, symbol)
    if sym not in table():
        raise PhonemeError(f"phoneme {symbol!r} is not in the LPC chart's inventory "
                           f"({' '.join(inventory())})")
    return sym


def phone(symbol: str) -> Phone:
    return table()[normalize(symbol)]


def is_vowel(symbol: str) -> bool:
    return phone(symbol).is_vowel


def shape_of(consonant: str) -> int:
    p = phone(consonant)
    if p.is_vowel:
        raise PhonemeError(f"{consonant!r} is a vowel: it has a placement, not a shape")
    return p.cue


def placement_of(vowel: str) -> int:
    p = phone(vowel)
    if not p.is_vowel:
        raise PhonemeError(f"{vowel!r} is a consonant: it has a shape, not a placement")
    return p.cue


def split_phonemes(text: str) -> list[str]:
    """Split a phoneme string written with or without spaces into chart symbols.

    Combining marks (the nasal tilde) stay with their base letter; length marks
    and stress marks are dropped.
    """
    out: list[str] = []
    for ch in text:
        if ch in " \t.|ˈˌː-":
            continue
        if ch == "\u0303" and out:
            out[-1] += ch
            continue
        out.append(ch)
    return [normalize(s) for s in out]
