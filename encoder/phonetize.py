"""French words -> the chart's phonemes, through espeak-ng (fr-fr) and a lexicon.

input: breath groups as lists of written words (normalised: no digits, no
       symbols), or bare word lists;
output: for each word its pronounced phonemes in the chart's 36 symbols
        (``codec.chart``), with the liaison consonant it carries into the
        next word, and flags for what the front end was unsure of.

How (one espeak-ng call per batch, whatever its size):
  1. every breath group is phonetized in context (espeak's liaisons,
     h aspiré, elisions) and every distinct word once alone (its citation
     form); comparing the two tells which consonant a word gained in
     context: a liaison;
  2. espeak's phones become chart phonemes (``data/espeak_fr.tsv``: English
     phones after a language switch, length marks) and the defects of
     ``shared/notes/espeak-fr.md`` are repaired: ``y`` + vowel is the glide
     ɥ (except after consonant + liquid, *cruel*), ``n j`` spelt ``gn`` is
     ɲ, ɔ before z is o (*chose*), double consonants are one;
  3. a liaison is kept only after the words where French makes it
     (determiners, pronouns, short prepositions and adverbs, auxiliaries,
     numbers, prenominal adjectives — ``LIAISON_AFTER``), never after *et*
     or a proper noun (espeak's *arrivés à* -> aʁivez a, *Dupont est* ->
     dypɔ̃t ɛ are dropped); *bon ami* denasalises (bɔn ami);
  4. a lexicon entry (``Lexicon``: starter ``data/lexicon.tsv`` + the
     user's TSV) replaces espeak's phonemes for that word; a liaison
     decided in context is still added.
"""

from __future__ import annotations

import logging
import os
import re
import unicodedata
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from typing import Iterable, Sequence

from codec import chart
from codec.errors import InputError, PhonemeError

log = logging.getLogger(__name__)

LANGUAGE = "fr-fr"
VOWELS = frozenset(p for p, ph in chart.table().items() if ph.is_vowel)
LIQUIDS = frozenset("lʁ")

#: words after which a liaison is made (obligatory or usual on television)
LIAISON_AFTER = frozenset("""
les des ces mes tes ses nos vos leurs aux un aucun quelques plusieurs certains certaines
différents différentes divers diverses tout tous toutes quels quelles autres
deux trois six dix vingt cent cents quatre-vingts neuf
nous vous ils elles on en
dans chez sans sous dès
très plus moins bien rien trop
est c'est sont ont vont font était étaient sommes êtes avait avaient peut veut doit faut
quand dont
petit petits petites grand grands grandes bon bons bonnes gros grosses mauvais mauvaises
premier premiers dernier derniers second seconds ancien anciens anciennes nouveaux nouvelles
beaux belles vieux vieilles certain plein moyen prochain prochains prochaines vrais vraies
joyeux comment
mon ton son
""".split())
#: liaison in n that denasalises the vowel (bon ami -> bɔn ami)
DENASALISE = {"bon": "ɔ", "certain": "ɛ", "plein": "ɛ", "ancien": "ɛ", "moyen": "ɛ",
              "prochain": "ɛ", "vain": "ɛ", "divin": "ɛ", "soudain": "ɛ", "lointain": "ɛ"}
#: the consonant a word's last letter gives in liaison, for liaisons espeak misses
LIAISON_LETTER = {"s": "z", "x": "z", "z": "z", "t": "t", "d": "t", "n": "n", "r": "ʁ", "p": "p",
                  "f": "v"}
#: liaisons espeak-ng 1.52 leaves out but French makes (cent ans, vingt heures)
LIAISON_FORCED = frozenset({"cent", "vingt"})


def _setup_espeak_env() -> None:
    """phonemizer must find espeakng-loader's library and data before it loads."""
    import espeakng_loader
    os.environ.setdefault("ESPEAK_DATA_PATH", str(espeakng_loader.get_data_path()))
    os.environ.setdefault("PHONEMIZER_ESPEAK_LIBRARY", str(espeakng_loader.get_library_path()))


@lru_cache(maxsize=1)
def _backend():
    _setup_espeak_env()
    try:
        from phonemizer.backend import EspeakBackend
        quiet = logging.getLogger("cuecast.espeak")
        quiet.setLevel(logging.ERROR)
        return EspeakBackend(LANGUAGE, language_switch="keep-flags", with_stress=False,
                             preserve_punctuation=False, words_mismatch="ignore", logger=quiet)
    except Exception as e:  # library missing or broken: say what to do
        raise PhonemeError(f"espeak-ng ({LANGUAGE}) cannot be loaded through phonemizer ({e}); "
                           f"reinstall with `make setup`") from None


@lru_cache(maxsize=1)
def espeak_map() -> dict[str, tuple[str, ...]]:
    text = resources.files(__package__).joinpath("data/espeak_fr.tsv").read_text("utf-8")
    out: dict[str, tuple[str, ...]] = {}
    for line in text.splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        src, _, dst = line.partition("\t")
        out[src] = tuple(dst.split())
    return out


def _espeak(lines: Sequence[str]) -> list[str]:
    from phonemizer.separator import Separator
    if not lines:
        return []
    sep = Separator(phone=" ", word="|", syllable=None)
    return _backend().phonemize(list(lines), separator=sep, strip=True, njobs=1)


# --------------------------------------------------------------------------
# the lexicon


def parse_phonemes(s: str, where: str) -> tuple[str, ...]:
    try:
        return tuple(chart.split_phonemes(s))
    except PhonemeError as e:
        raise InputError(f"{where}: {e}") from None


@dataclass
class Lexicon:
    """Word -> phonemes (chart symbols); overrides espeak-ng.

    TSV, one entry a line: ``word<TAB>phonemes`` (phonemes with or without
    spaces, IPA as in the chart: ``shopping	ʃɔpiŋ``); ``#`` starts a comment.
    Look-up is case-insensitive.
    """
    entries: dict[str, tuple[str, ...]] = field(default_factory=dict)
    source: str = ""

    @classmethod
    def parse(cls, text: str, source: str) -> "Lexicon":
        entries: dict[str, tuple[str, ...]] = {}
        for n, line in enumerate(text.splitlines(), 1):
            line = line.split("#", 1)[0].rstrip()
            if not line.strip():
                continue
            parts = line.split("\t")
            if len(parts) < 2 or not parts[0].strip() or not parts[1].strip():
                raise InputError(f"{source}:{n}: a lexicon line is `word<TAB>phonemes`, got {line!r}")
            entries[_key(parts[0])] = parse_phonemes(parts[1], f"{source}:{n}")
        return cls(entries, source)

    @classmethod
    def load(cls, path: str) -> "Lexicon":
        try:
            with open(path, encoding="utf-8-sig") as f:
                text = f.read()
        except OSError as e:
            raise InputError(f"{path}: cannot read the lexicon ({e.strerror})") from None
        except UnicodeDecodeError as e:
            raise InputError(f"{path}: the lexicon must be UTF-8 (bad byte at {e.start})") from None
        return cls.parse(text, path)

    @classmethod
    @lru_cache(maxsize=1)
    def starter(cls) -> "Lexicon":
        """The lexicon shipped with cuecast (``encoder/data/lexicon.tsv``)."""
        text = resources.files(__package__).joinpath("data/lexicon.tsv").read_text("utf-8")
        return cls.parse(text, "encoder/data/lexicon.tsv")

    def lookup(self, word: str) -> tuple[str, ...] | None:
        """The entry for ``word``; an elided article or pronoun in front is allowed (l'Insee)."""
        k = _key(word)
        hit = self.entries.get(k)
        if hit is not None or "'" not in k:
            return hit
        head, _, rest = k.partition("'")
        pre = ELIDED.get(head + "'")
        if pre is None or not rest:
            return None
        tail = self.entries.get(rest)
        return None if tail is None else pre + tail

    def merged(self, other: "Lexicon | None") -> "Lexicon":
        """This lexicon with ``other``'s entries on top."""
        if other is None:
            return self
        return Lexicon({**self.entries, **other.entries}, other.source or self.source)

    def __len__(self) -> int:
        return len(self.entries)


#: elided words before an apostrophe, and how they sound
ELIDED = {"l'": ("l",), "d'": ("d",), "j'": ("ʒ",), "m'": ("m",), "t'": ("t",), "s'": ("s",),
          "n'": ("n",), "c'": ("s",), "qu'": ("k",), "jusqu'": ("ʒ", "y", "s", "k"),
          "lorsqu'": ("l", "ɔ", "ʁ", "s", "k"), "puisqu'": ("p", "ɥ", "i", "s", "k"),
          "quoiqu'": ("k", "w", "a", "k")}


def _key(word: str) -> str:
    return unicodedata.normalize("NFC", word.strip().replace("’", "'")).lower()


def default_lexicon(user: "Lexicon | str | None" = None) -> Lexicon:
    """The starter lexicon with the user's entries (a Lexicon or a TSV path) on top."""
    if isinstance(user, (str, os.PathLike)):
        user = Lexicon.load(os.fspath(user))
    return Lexicon.starter().merged(user)


# --------------------------------------------------------------------------
# espeak output -> chart phonemes


@dataclass
class Pron:
    """One word as pronounced in its breath group."""
    text: str
    phonemes: tuple[str, ...]
    #: the consonant carried into the next word ("" if none); it is the last of ``phonemes``
    liaison: str = ""
    flags: list[dict] = field(default_factory=list)


def _parse_word(raw: str) -> tuple[list[str], bool]:
    """espeak's phones of one word -> (chart phonemes, switched to another language)."""
    toks = raw.split()
    switched = any(t.startswith("(") for t in toks)
    out: list[str] = []
    table = espeak_map()
    for t in toks:
        if t.startswith("(") and t.endswith(")"):
            continue
        if t in table:
            out.extend(table[t])
            continue
        base = t.replace("ː", "").replace("ˑ", "")
        if base in table:
            out.extend(table[base])
            continue
        try:
            out.append(chart.normalize(base))
            continue
        except PhonemeError:
            pass
        out.extend(_lenient(base))
    return out, switched


def _lenient(s: str) -> list[str]:
    out: list[str] = []
    for ch in s:
        if ch == "\u0303" and out:
            out[-1] += ch
            continue
        if ch in "ːˑˈˌ":
            continue
        out.append(ch)
    good = []
    for p in out:
        p2 = espeak_map().get(p, (p,))
        for q in p2:
            try:
                good.append(chart.normalize(q))
            except PhonemeError:
                log.debug("espeak phone %r dropped", q)
    return good


#: voiceless consonants: b before them is said p (absent, obtenir)
VOICELESS = frozenset("ptkfsʃ")
#: spellings where o is said o even in an open syllable before the stress
_O_PROTECT = re.compile(r"ô|au|eau|otion|osion|oo")


def fix_word(spelling: str, phones: Sequence[str]) -> list[str]:
    """Repair espeak-ng's French where the chart would show the wrong key."""
    p = list(phones)
    low = spelling.lower()
    # ɲ is written n j: only where the spelling has gn (panier keeps n j)
    gn = low.count("gn") - p.count("ɲ")
    i = 0
    while gn > 0 and i < len(p) - 1:
        if p[i] == "n" and p[i + 1] == "j":
            p[i:i + 2] = ["ɲ"]
            gn -= 1
        i += 1
    # the glide ɥ is written y before a vowel: nuage, tuer, huit, lui;
    # after consonant + liquid it stays a vowel (cruel, gluant) except before i (pluie, bruit)
    for i in range(len(p) - 1):
        if p[i] == "y" and p[i + 1] in VOWELS:
            cluster = i >= 2 and p[i - 1] in LIQUIDS and p[i - 2] not in VOWELS
            if not cluster or p[i + 1] == "i":
                p[i] = "ɥ"
    # i before a vowel is the glide j (rien, hier: espeak writes ʁ i ɛ̃ for rien alone);
    # after consonant + liquid it stays i and takes a j (see below)
    for i in range(len(p) - 1):
        if p[i] == "i" and p[i + 1] in VOWELS and not (i >= 2 and p[i - 1] in LIQUIDS and p[i - 2] not in VOWELS):
            if i == 0 or p[i - 1] not in VOWELS:
                p[i] = "j"
    # ø in a final syllable closed by a consonant is open: immeuble, peuple, aveugle
    # (not before z, t, k: heureuse, neutre, meute)
    for i in range(len(p) - 1):
        if p[i] == "ø" and p[i + 1] not in VOWELS and p[i + 1] not in ("z", "t", "k") \
                and all(q not in VOWELS for q in p[i + 1:]):
            p[i] = "œ"
    # w before a consonant is the vowel u (espeak: jouent -> ʒ w)
    for i in range(len(p)):
        if p[i] == "w" and (i + 1 == len(p) or p[i + 1] not in VOWELS):
            p[i] = "u"
    # consonant + liquid + i + vowel takes a j: février, ouvrier, crier (espeak: fevʁie)
    i = 2
    while i < len(p) - 1:
        if p[i] == "i" and p[i + 1] in VOWELS and p[i - 1] in LIQUIDS and p[i - 2] not in VOWELS:
            p.insert(i + 1, "j")
        i += 1
    # b before a voiceless consonant is devoiced: absent, obscur, obtenir
    for i in range(len(p) - 1):
        if p[i] == "b" and p[i + 1] in VOICELESS:
            p[i] = "p"
    # o before z is closed: chose, rose, oser (espeak writes ɔ)
    for i in range(len(p) - 1):
        if p[i] == "ɔ" and p[i + 1] == "z":
            p[i] = "o"
    # a written o before the last syllable is open: chocolat, orange, soleil, novembre
    # (espeak writes o); not for ô, au, eau, -otion, nor before z (poser)
    if not _O_PROTECT.search(low):
        for i in range(len(p) - 1):
            if p[i] == "o" and p[i + 1] != "z" and any(q in VOWELS for q in p[i + 1:]):
                p[i] = "ɔ"
    # verbs in silent -ent: espeak closes the o of the last syllable (notent not, approchent apʁoʃ)
    if low.endswith("ent") and not _O_PROTECT.search(low) and p and p[-1] not in VOWELS:
        last = max((i for i, q in enumerate(p) if q in VOWELS), default=-1)
        if last >= 0 and p[last] == "o" and p[last + 1] != "z":
            p[last] = "ɔ"
    # quatre-vingt-deux: espeak says the t of vingt
    if low.startswith("quatre-vingt-"):
        for i in range(len(p) - 1):
            if p[i] == "ɛ̃" and p[i + 1] == "t":
                del p[i + 1]
                break
    # double consonants are said once (pizza: espeak z z)
    out: list[str] = []
    for q in p:
        if out and q == out[-1] and q not in VOWELS:
            continue
        out.append(q)
    return out


#: common words with an h aspiré (no liaison, no elision before them)
H_ASPIRE = frozenset("""
hache haine hall halle halte hamac hameau hamburger hanche handball handicap hangar hanter harceler
hardi hareng hargne haricot haricots harpe hasard hâte hausse hausses haut hauts haute hautes hauteur
havre hérisson héros hernie heurter hibou hiboux hiérarchie hisser hocher hockey hollande homard
hongrie honte hoquet horde hors hotte houx hublot huer huit huitième huitièmes hurler hutte hyène
""".split())


def h_aspire(word: str) -> bool:
    return _key(word) in H_ASPIRE


#: numbers whose last consonant is silent before a consonant (six livres, dix jours, huit jours)
_SILENT_BEFORE_C = {"six": "s", "dix": "s", "huit": "t"}
#: determiners after which tous is [tu] (tous les ans), not [tus]
_DETERMINERS = frozenset("les ces mes tes ses nos vos leurs ceux celles deux trois quatre".split())


def _starts_with(lexicon: "Lexicon", iso: dict, word: str | None) -> str:
    if not word:
        return ""
    ph = lexicon.lookup(word) or iso.get(word, ((), False))[0]
    return ph[0] if ph else ""


def _in_context(w: str, iso: tuple[str, ...], nxt: str | None,
                cache: dict, lexicon: "Lexicon") -> tuple[str, ...]:
    """A word's form that depends on the next word (and that espeak-ng gets wrong)."""
    low = _key(w)
    first = _starts_with(lexicon, cache, nxt)
    if nxt is None:
        return iso
    if low in _SILENT_BEFORE_C and first and first not in VOWELS and iso and iso[-1] == _SILENT_BEFORE_C[low]:
        return iso[:-1]
    if low in ("six", "dix") and first in VOWELS and iso and iso[-1] == "s" and not h_aspire(nxt):
        return iso[:-1] + ("z",)  # six enfants, dix euros: the liaison is z
    if low == "neuf" and _key(nxt) in ("ans", "heures", "heure", "hommes") and iso and iso[-1] == "f":
        return iso[:-1] + ("v",)
    if low == "tous" and _key(nxt) in _DETERMINERS and iso and iso[-1] == "s":
        return iso[:-1]
    if low in ("y", "n'y") and first in VOWELS and iso and iso[-1] == "i":
        return iso[:-1] + ("j",)  # il y a, il n'y a pas
    return iso


def _for_espeak(word: str) -> str:
    """The spelling espeak-ng reads right: the pronoun y after a hyphen (allons-y) it reads as
    the letter's name (i grec)."""
    if len(word) > 2 and word[-2:] in ("-y", "-Y"):
        return word[:-1] + "i"
    return word


def _is_proper(word: str, first_in_group: bool) -> bool:
    return not first_in_group and word[:1].isupper() and not word.isupper()


def _liaison_allowed(prev: str, first_in_group: bool) -> bool:
    low = _key(prev)
    if low in ("et",) or _is_proper(prev, first_in_group):
        return False
    last = low.rsplit("-", 1)[-1]  # vingt-deux, quatre-vingt-six
    return low in LIAISON_AFTER or last in LIAISON_AFTER


class Phonetizer:
    """espeak-ng for French with a cache of citation forms; ``lexicon`` overrides it."""

    def __init__(self, lexicon: Lexicon | None = None):
        self.lexicon = lexicon if lexicon is not None else default_lexicon()
        self._iso: dict[str, tuple[tuple[str, ...], bool]] = {}

    # -- words alone -----------------------------------------------------
    def _citation(self, words: Iterable[str]) -> None:
        todo = sorted({w for w in words if w not in self._iso})
        if not todo:
            return
        for w, raw in zip(todo, _espeak([_for_espeak(w) for w in todo])):
            phones, switched = _parse_word(raw.replace("|", " "))
            self._iso[w] = (tuple(fix_word(w, phones)), switched)

    def phonetize_words(self, words: Sequence[str]) -> list[tuple[str, ...]]:
        """Citation forms (lexicon first), one espeak call for all the words not yet seen."""
        self._citation(w for w in words if self.lexicon.lookup(w) is None)
        out = []
        for w in words:
            lx = self.lexicon.lookup(w)
            out.append(lx if lx is not None else self._iso[w][0])
        return out

    # -- breath groups ---------------------------------------------------
    def phonetize_groups(self, groups: Sequence[Sequence[str]]) -> list[list[Pron]]:
        """Words of each breath group, pronounced in context (liaisons decided)."""
        groups = [list(g) for g in groups]
        self._citation(w for g in groups for w in g)
        lines = [" ".join(_for_espeak(w) for w in g) for g in groups]
        ctx = _espeak([ln for ln in lines if ln])
        it = iter(ctx)
        out: list[list[Pron]] = []
        for g, ln in zip(groups, lines):
            raw = next(it) if ln else ""
            out.append(self._group(g, raw))
        return out

    def _align(self, words: list[str], parts: list[str]) -> list[str | None] | None:
        """espeak's in-context words onto ours when it merged some (qu'est-ce que -> one word).

        A merged span gets None (citation forms, no liaison inside it); None if no alignment.
        """
        out: list[str | None] = []
        i = 0
        for raw in parts:
            cph = tuple(fix_word("", _parse_word(raw)[0]))
            if i >= len(words):
                return None
            acc: tuple[str, ...] = ()
            j = i
            while j < len(words) and len(acc) < len(cph) - 1:
                acc += self._iso[words[j]][0]
                j += 1
            if j == i:
                j, acc = i + 1, self._iso[words[i]][0]
            if abs(len(acc) - len(cph)) > 1:
                return None
            out.extend([raw] if j == i + 1 else [None] * (j - i))
            i = j
        return out if i == len(words) else None

    def _group(self, words: list[str], raw: str) -> list[Pron]:
        parts = raw.split("|") if raw else []
        aligned = len(parts) == len(words)
        if not aligned and parts:
            al = self._align(words, parts)
            if al is not None:
                parts, aligned = al, True
        prons: list[Pron] = []
        for i, w in enumerate(words):
            iso, switched = self._iso[w]
            flags: list[dict] = []
            if switched:
                flags.append({"word": w, "reason": "language-switch"})
            liaison = ""
            nxt = words[i + 1] if i + 1 < len(words) else None
            if aligned and parts[i] is not None:
                cphones = tuple(fix_word(w, _parse_word(parts[i])[0]))
                # one consonant more than alone, before another word: the liaison
                if nxt is not None and len(cphones) == len(iso) + 1 and cphones[-1] not in VOWELS \
                        and (not iso or iso[-1] != cphones[-1]):
                    liaison, cphones = cphones[-1], cphones[:-1]
                if cphones and len(cphones) >= len(iso) - 1:
                    iso = cphones  # espeak's form in context (rien: ʁjɛ̃ in context, ʁiɛ̃ alone)
            if nxt is None:
                liaison = ""
            elif liaison and not _liaison_allowed(w, i == 0):
                flags.append({"word": w, "reason": "liaison", "note": f"espeak's liaison in {liaison} dropped"})
                liaison = ""
            elif not liaison and _key(w) in LIAISON_FORCED and not (i > 0 and _key(words[i - 1]) == "pour"):
                nph = self.lexicon.lookup(nxt) or self._iso[nxt][0]
                if nph and nph[0] in VOWELS and not h_aspire(nxt):
                    liaison = LIAISON_LETTER.get(_key(w)[-1], "")
            base = self.lexicon.lookup(w)
            known = base is not None
            base = _in_context(w, base if known else iso, nxt, self._iso, self.lexicon)
            if not known:
                if _is_proper(w, i == 0):
                    flags.append({"word": w, "reason": "not-in-lexicon",
                                  "note": "a name read by espeak's rules; add it to the lexicon if wrong"})
            else:  # the lexicon knows the word: espeak's language switch no longer matters
                flags = [f for f in flags if f["reason"] != "language-switch"]
            phon = list(base)
            if liaison:
                if liaison == "n" and _key(w) in DENASALISE and phon and phon[-1] in ("ɔ̃", "ɛ̃"):
                    phon[-1] = DENASALISE[_key(w)]
                if not phon or phon[-1] != liaison:
                    phon.append(liaison)
            if not aligned and i == 0:
                flags.append({"word": " ".join(words), "reason": "no-context",
                              "note": "espeak's words did not line up; citation forms used"})
            prons.append(Pron(w, tuple(phon), liaison, flags))
        return prons


_DEFAULT: Phonetizer | None = None


def phonetizer(lexicon: Lexicon | None = None) -> Phonetizer:
    """A shared Phonetizer for the starter lexicon (a new one for any other lexicon)."""
    global _DEFAULT
    if lexicon is not None:
        return Phonetizer(lexicon)
    if _DEFAULT is None:
        _DEFAULT = Phonetizer()
    return _DEFAULT


def phonetize_words(words: Sequence[str], lexicon: Lexicon | None = None) -> list[tuple[str, ...]]:
    """Citation forms of words, batched: ``phonetize_words(["bonjour"]) == [("b","ɔ̃","ʒ","u","ʁ")]``."""
    return phonetizer(lexicon).phonetize_words(words)
