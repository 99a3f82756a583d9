"""Subtitle text clean-up: what is said, apart from what is shown.

input: the raw text of one cue (several lines, with SRT/ASS/WebVTT markup);
output: a ``CleanCue``: the speaker turns to cue (one line each, markup,
        speaker dashes and speaker labels removed), the non-speech
        descriptions found (``[Musique]``, ``(rires)``, ``♪ … ♪``) that the
        score keeps as events, and whether the text runs on from the
        previous cue or into the next one (ellipses, a sentence left open).
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass, field

# ASS/SSA override blocks {\an8} {\i1} {\pos(10,20)} and MicroDVD control codes {y:i} {C:$0000ff}, which
# players hide; other braces are text a player shows ("{normal text}": the words are kept, the braces not)
_ASS = re.compile(r"\{\\[^}]*\}|\{[A-Za-z]:[^}]*\}")
_BRACES = re.compile(r"\{([^{}]*)\}")
# WebVTT voice tags keep the speaker's name: <v Marie> or <v.loud Marie>
_VOICE = re.compile(r"<v(?:\.[\w.-]+)?(?:\s+([^>]*))?>", re.I)
# WebVTT ruby text is a reading aid, not speech
_RUBY_TEXT = re.compile(r"<rt>.*?</rt>", re.I | re.S)
# any other tag: <i>, </i>, <b>, <u>, <font color=...>, <c.yellow>, <lang en>, <00:01.000>
_TAG = re.compile(r"</?[A-Za-z][^<>]*>|</?\d[\d:.]*>|</[A-Za-z.]*>")
# hearing-impaired descriptions
_BRACKETS = re.compile(r"\[[^\]]*\]|\([^)]*\)|\*[^*\n]+\*")
_SONG = re.compile(r"[♪♫]+[^♪♫]*(?:[♪♫]+|$)")
# a speaker label at the start of a turn: "JEAN :", "MARIE-CLAIRE:", "L'HOMME :"
_LABEL = re.compile(r"^\s*([A-ZÀ-Ý][A-ZÀ-Ý0-9'’ .-]{1,30})\s?:\s*(?=\S|$)")
_DASH = re.compile(r"^\s*[-–—‐](?!\d)\s*")
_BREAK = re.compile(r"<br\s*/?>|</?p(?:\s[^>]*)?>", re.I)
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]")
ELLIPSIS = ("…", "...")
#: a cue ends a sentence with one of these
TERMINAL = tuple(".?!…;:")

#: words of a sound description written in capitals without brackets (French SDH: "RIRES", "MUSIQUE DOUCE")
SOUND_WORDS = frozenset("""
musique musiques rire rires applaudissements sonnerie sonneries cri cris soupir soupirs pleurs toux
bruit bruits explosion explosions klaxon klaxons aboiements aboie silence générique chant chants
chanson tonnerre sirène sirènes coups coup feu vent pluie moteur moteurs porte claque frappe
frappent rit rient soupire tousse pleure hurle hurlements murmures brouhaha jingle
""".split())

MUSIC_WORDS = ("musique", "chanson", "chant", "générique", "jingle", "mélodie", "piano",
               "guitare", "fanfare")


@dataclass
class CleanCue:
    #: speaker turns, each one line of speech (empty list: nothing to cue)
    turns: list[str]
    #: non-speech descriptions, as written: "[Musique]", "(rires)", "♪ La vie en rose ♪"
    nonspeech: list[str] = field(default_factory=list)
    #: speaker names found in labels or voice tags
    speakers: list[str] = field(default_factory=list)
    #: the text begins with an ellipsis (it continues the previous cue)
    starts_continued: bool = False
    #: the text ends with an ellipsis or without closing punctuation
    ends_open: bool = False
    #: it ends with an ellipsis precisely
    ends_ellipsis: bool = False

    @property
    def text(self) -> str:
        return " ".join(self.turns)


def event_kind(description: str) -> str:
    """"music" for songs and music descriptions, "non-speech" for the rest."""
    d = description.lower()
    if any(c in description for c in "♪♫") or any(w in d for w in MUSIC_WORDS):
        return "music"
    return "non-speech"


def _is_caps_description(line: str) -> bool:
    """A whole line in capitals made of sound words: "RIRES", "MUSIQUE DOUCE", "SONNERIE DE TÉLÉPHONE"."""
    words = re.findall(r"[^\W\d_]+", line)
    if not words or len(words) > 5 or line != line.upper() or line.rstrip().endswith(tuple("!?.…")):
        return False
    return any(w.lower() in SOUND_WORDS for w in words)


def strip_markup(raw: str) -> tuple[str, list[str]]:
    """Remove SRT/ASS/WebVTT markup and entities; return the text and voice-tag names."""
    speakers = [m.group(1).strip() for m in _VOICE.finditer(raw) if m.group(1)]
    t = _BRACES.sub(r"\1", _ASS.sub("", raw))
    t = t.replace("\\N", "\n").replace("\\n", "\n").replace("\\h", " ")
    t = _RUBY_TEXT.sub("", t)
    t = _VOICE.sub("\n-", t) if len(speakers) > 1 else _VOICE.sub("", t)
    t = _BREAK.sub("\n", t)              # <br>: a line break, not glue between two words
    t = _TAG.sub("", t)
    t = html.unescape(t)
    t = t.replace("\u200e", "").replace("\u200f", "").replace("\ufeff", "").replace("\u00ad", "")
    # control bytes (a NUL, an escape) left inside a line by a damaged file are not text
    t = _CONTROL.sub("", t)
    return t, speakers


def clean_cue_text(raw: str) -> CleanCue:
    """Split a cue's raw text into speech turns and non-speech descriptions."""
    t, speakers = strip_markup(raw)
    nonspeech: list[str] = []

    def keep_desc(m: re.Match) -> str:
        d = m.group(0).strip()
        if d.strip("()[]*♪♫# "):
            nonspeech.append(d)
        return " "

    lines = [ln for ln in (x.strip() for x in t.splitlines()) if ln]
    turns: list[str] = []
    for ln in lines:
        new_turn = bool(_DASH.match(ln))
        ln = _DASH.sub("", ln)
        if _is_caps_description(ln):
            nonspeech.append(ln)
            continue
        ln = _SONG.sub(keep_desc, ln)
        ln = _BRACKETS.sub(keep_desc, ln)
        lab = _LABEL.match(ln)
        if lab and any(ch.isalpha() for ch in lab.group(1)) and len(lab.group(1).strip()) >= 2:
            speakers.append(lab.group(1).strip())
            ln = ln[lab.end():]
            new_turn = True
        ln = re.sub(r"\s+", " ", ln).strip()
        # a line left with only punctuation after its description was removed
        if not re.search(r"[\wÀ-ÿ]", ln):
            continue
        if turns and not new_turn and re.search(r"[^\W\d_]-$", turns[-1]) and ln[:1].islower():
            turns[-1] = f"{turns[-1]}{ln}"       # a word cut at the line's end: "extra-" / "ordinaire"
        elif turns and not new_turn:
            turns[-1] = f"{turns[-1]} {ln}"
        else:
            turns.append(ln)
    text = " ".join(turns)
    starts = text.startswith(ELLIPSIS)
    if starts:
        turns[0] = turns[0].lstrip(".…").lstrip()
    ends_ellipsis = text.endswith(ELLIPSIS)
    ends_open = bool(text) and (ends_ellipsis or not text.rstrip("»\"' ").endswith(TERMINAL))
    return CleanCue(turns=[x for x in turns if x], nonspeech=nonspeech, speakers=speakers,
                    starts_continued=starts, ends_open=ends_open, ends_ellipsis=ends_ellipsis)
