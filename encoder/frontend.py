"""The text front end: subtitles -> breath groups -> phonemes -> LPC keys.

input: French text, or a subtitle file (SRT/WebVTT);
output: breath groups of pronounced words (``Group``), the keys the chart
        gives them (``codec.keys``), and for subtitles one ``CueText`` per
        cue with its times, non-speech events and whether it runs on into
        the next cue without a pause.

Stages: ``textclean`` (markup, speakers, descriptions) -> ``normalize``
(numbers, symbols, abbreviations into words) -> breath groups (split at
. , ? ! ; : … and dashes) -> ``phonetize`` (espeak-ng in context, lexicon,
liaisons) -> ``codec.keys``. A whole file is phonetized in one batch.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

from codec import chart
from codec.keys import Key, Word, keys_for_group, keys_for_groups
from codec.score import CueInfo, Event, KeyGesture, Score

from . import normalize as _norm
from .phonetize import Lexicon, Phonetizer, default_lexicon, phonetizer
from .subtitles import MAX_BYTES, read_subtitles
from .textclean import clean_cue_text, event_kind

#: punctuation that ends a breath group, in the order that wins when several follow each other
PAUSES = ("…", "?", "!", ".", ";", ":", ",")
#: two cues form one breath group across their boundary only if the gap between them is at most this
JOIN_MAX_GAP_MS = 250

_SPLIT = re.compile(r"([.?!;:…,]+|\s[—–-]+\s|[—–]+)")
_LATIN = re.compile(r"[A-Za-zÀ-ÖØ-öø-ÿŒœÆæŸ]")
_TOKEN = re.compile(r"[\wÀ-ÿœŒæÆ'’]+(?:[-‐][\wÀ-ÿœŒæÆ'’]+)*")


@dataclass
class Group:
    """One breath group: the words said between two pauses."""
    words: list[Word]
    text: str
    #: punctuation that ends it: "." "," "?" "!" ";" ":" "…" or ""
    pause_after: str
    #: words the front end was unsure of: {"word": ..., "reason": ..., ...}
    flags: list[dict] = field(default_factory=list)

    def to_json(self) -> dict:
        return {"text": self.text, "pause_after": self.pause_after,
                "words": [{"text": w.text, "phonemes": list(w.phonemes)} for w in self.words],
                "flags": self.flags}


@dataclass
class _Pending:
    text: str
    tokens: list[str]
    pause: str
    flags: list[dict]


def _foreign_words(text: str) -> list[str]:
    """The words of a text written in another script (Arabic, Chinese...): espeak would spell them out."""
    return [t for t in _TOKEN.findall(text) if any(c.isalpha() for c in t) and not _LATIN.search(t)]


def _pause_of(punct: str) -> str:
    p = punct.strip()
    if not p or set(p) <= set("—–-"):
        return ","
    for mark in PAUSES:
        if mark in p:
            return mark
    return ","


def _prepare(text: str) -> list[_Pending]:
    """Normalise one line of speech and cut it into breath groups (not yet phonetized)."""
    spoken, nflags = _norm.normalize(text)
    pieces = _SPLIT.split(spoken)
    out: list[_Pending] = []
    for k in range(0, len(pieces), 2):
        chunk = pieces[k].strip()
        punct = pieces[k + 1] if k + 1 < len(pieces) else ""
        tokens = [t.replace("’", "'").strip("'") for t in _TOKEN.findall(chunk)]
        foreign = _foreign_words(chunk)
        tokens = [t for t in tokens if _LATIN.search(t)]
        for t in foreign:  # another script: espeak would spell it out letter by letter
            nflags.append({"word": t, "reason": "foreign-script", "as": ""})
        if not tokens:
            if out and punct:
                out[-1].pause = _pause_of(punct) if out[-1].pause in ("", ",") else out[-1].pause
            continue
        out.append(_Pending(chunk, tokens, _pause_of(punct) if punct else "", []))
    # each normalisation flag goes with the first group that holds its spoken form
    for f in nflags:
        first = f.get("as", "").split(" ")[0] or f["word"]
        for g in out:
            if first and first in g.text:
                g.flags.append(f)
                break
        else:
            if out and f["reason"] == "foreign-script":
                out[-1].flags.append(f)
    return out


def _finish(pending: Sequence[_Pending], ph: Phonetizer) -> list[Group]:
    prons = ph.phonetize_groups([p.tokens for p in pending])
    return [_group(p, pr) for p, pr in zip(pending, prons)]


def _group(p: _Pending, prons) -> Group:
    flags = list(p.flags) + [f for pr in prons for f in pr.flags]
    return Group([Word(pr.text, pr.phonemes) for pr in prons], p.text, p.pause, flags)


def _phonetizer(lexicon: "Lexicon | str | None") -> Phonetizer:
    if lexicon is None:
        return phonetizer()
    return Phonetizer(default_lexicon(lexicon))


def analyze_text(text: str, lexicon: "Lexicon | str | None" = None) -> list[Group]:
    """Breath groups of a French text, with pronounced phonemes.

    ``lexicon``: a Lexicon or the path of a TSV whose entries go on top of
    the starter lexicon.
    """
    ph = _phonetizer(lexicon)
    pending: list[_Pending] = []
    for turn in clean_cue_text(text).turns:
        pending.extend(_prepare(turn))
        if pending and not pending[-1].pause:
            pending[-1].pause = "."  # a change of speaker is a pause
    if pending and pending[-1].pause == "." and not re.search(r"[.?!;:…,]\s*$", text.strip()):
        pending[-1].pause = ""
    return _finish(pending, ph)


def keys_for(groups: Sequence[Group]) -> list[Key]:
    """Keys of breath groups, with the rest key between groups."""
    return keys_for_groups([g.words for g in groups])


# --------------------------------------------------------------------------
# subtitles


@dataclass
class CueText:
    index: int
    start_ms: int
    end_ms: int
    #: the speech of the cue, clean (what is cued)
    text: str
    groups: list[Group]
    #: non-speech descriptions ([Musique], (rires), ♪ … ♪) at the cue's times
    events: list[Event]
    keys: list[Key]
    #: the cue's last breath group runs on into the next cue's first (no pause between)
    joins_next: bool = False
    #: the cue's text as in the file
    raw: str = ""
    line: int = 0

    def to_json(self) -> dict:
        return {"index": self.index, "start_ms": self.start_ms, "end_ms": self.end_ms,
                "text": self.text, "keys": [k.to_json() for k in self.keys],
                "joins_next": self.joins_next,
                "events": [vars(e).copy() for e in self.events],
                "groups": [g.to_json() for g in self.groups],
                "line": self.line}


@dataclass
class SubtitleAnalysis:
    path: str
    cues: list[CueText]
    warnings: list[str]

    def to_json(self) -> dict:
        return {"path": self.path, "cues": [c.to_json() for c in self.cues], "warnings": self.warnings}

    def flags(self) -> list[dict]:
        return [dict(f, cue=c.index) for c in self.cues for g in c.groups for f in g.flags]

    def shifted(self, ms: int) -> "SubtitleAnalysis":
        """The same cues ``ms`` earlier (never before 0): subtitle times, which count from the start
        of the programme's file, put on the clock of an audio track that starts ``ms`` after it."""
        if not ms:
            return self
        def t(x: int) -> int:
            return max(0, x - ms)
        cues = [replace(c, start_ms=t(c.start_ms), end_ms=t(c.end_ms),
                        events=[replace(e, start_ms=t(e.start_ms), end_ms=t(e.end_ms)) for e in c.events])
                for c in self.cues]
        return SubtitleAnalysis(self.path, cues, self.warnings)

    def to_score(self) -> Score:
        """A score without gesture times yet (the timing stage fills them): keys, events, cues."""
        s = Score()
        for c in self.cues:
            s.cues.append(CueInfo(c.index, c.start_ms, c.end_ms, c.text, "duration"))
            s.events.extend(c.events)
            for k in c.keys:
                s.keys.append(KeyGesture(k.shape, k.placement, k.kind, list(k.phonemes), k.word,
                                         group=k.group))
            s.duration_ms = max(s.duration_ms, c.end_ms)
        return s


#: breath groups phonetized per espeak batch (progress is reported between batches)
BATCH_GROUPS = 2000


def _same_speaker(a, b, ca, cb) -> bool:
    """Whether cue a's last turn and cue b's first are said by the same speaker, as far as the file tells
    (a colour, an agent, an ASS name, a WebVTT voice or a label); unknown counts as the same."""
    sa = a.speakers[-1] if a.speakers else (ca.speakers[-1] if ca.speakers else None)
    sb = b.speakers[0] if b.speakers else (cb.speakers[0] if cb.speakers else None)
    return sa is None or sb is None or sa == sb


def analyze_subtitles(path: str, lexicon: "Lexicon | str | None" = None, *,
                      encoding: str | None = None, max_bytes: int = MAX_BYTES,
                      progress: "Callable[[int, int], None] | None" = None,
                      fps: float | None = None) -> SubtitleAnalysis:
    """Read, clean, normalise and phonetize a subtitle file; keys for every cue.

    ``progress(done, total)`` is called as breath groups are phonetized; ``fps`` is the programme's
    frame rate, for a subtitle format that counts frames (MicroDVD).
    """
    ph = _phonetizer(lexicon)
    cues, warnings = read_subtitles(path, encoding=encoding, max_bytes=max_bytes, fps=fps)
    cleans = [clean_cue_text(c.text) for c in cues]
    pending: list[list[_Pending]] = []
    for cl in cleans:
        pc: list[_Pending] = []
        for turn in cl.turns:
            pc.extend(_prepare(turn))
            if pc and not pc[-1].pause:
                pc[-1].pause = "."
        if pc and cl.ends_open:
            pc[-1].pause = "…" if cl.ends_ellipsis else ""
        pending.append(pc)
    flat = [p for pc in pending for p in pc]
    prons = []
    for b in range(0, len(flat), BATCH_GROUPS):
        prons.extend(ph.phonetize_groups([p.tokens for p in flat[b:b + BATCH_GROUPS]]))
        if progress is not None:
            progress(len(prons), len(flat))
    it = iter(prons)
    groups = [[_group(p, next(it)) for p in pc] for pc in pending]

    out: list[CueText] = []
    for k, (cue, cl, gs) in enumerate(zip(cues, cleans, groups)):
        events = [Event(event_kind(d), cue.start_ms, cue.end_ms, d) for d in cl.nonspeech]
        joins = False
        if gs and k + 1 < len(cues) and cl.ends_open and groups[k + 1]:
            nxt = cleans[k + 1]
            gap = cues[k + 1].start_ms - cue.end_ms
            first = nxt.turns[0] if nxt.turns else ""
            if gap <= JOIN_MAX_GAP_MS and (nxt.starts_continued or first[:1].islower()) \
                    and _same_speaker(cue, cues[k + 1], cl, nxt):   # a new speaker is a new breath group
                joins = True
                gs[-1].pause_after = ""
        foreign = [t for turn in cl.turns for t in _foreign_words(turn)]
        if foreign:
            warnings.append(f"{path}: {cue.where}: words not in the Latin alphabet are "
                            f"not cued: \"{' '.join(foreign)[:60]}\"; write them in French if they are said")
        if not cl.turns and not cl.nonspeech and cue.text.strip():
            warnings.append(f"{path}: {cue.where}: nothing to cue after clean-up "
                            f"(\"{cue.text.strip()[:40]}\")")
        out.append(CueText(cue.index, cue.start_ms, cue.end_ms, cl.text, gs, events, [], joins,
                           cue.text, cue.line))
    _assign_keys(out)
    return SubtitleAnalysis(str(path), out, warnings)


def _assign_keys(cues: list[CueText]) -> None:
    """Keys of every cue; a breath group that runs on across cues is syllabified as one.

    All the groups of the file in order, those joined across a cue boundary
    merged into one; each key goes to the cue of its word (the vowel's word
    for a CV key, as in ``codec.keys``), with a rest key between groups.
    """
    chains: list[list[tuple[int, int]]] = []  # (cue, group in cue) for each breath group said
    for c, cue in enumerate(cues):
        for gi in range(len(cue.groups)):
            if gi == 0 and chains and c > 0 and cues[c - 1].joins_next and cues[c - 1].groups \
                    and chains[-1][-1][0] == c - 1:
                chains[-1].append((c, gi))
            else:
                chains.append([(c, gi)])
    per_cue: list[list[Key]] = [[] for _ in cues]
    last_chain = [-1] * len(cues)
    for n, chain in enumerate(chains):
        owners: list[tuple[int, int, int]] = []
        words: list[Word] = []
        for c, gi in chain:
            for wi, w in enumerate(cues[c].groups[gi].words):
                owners.append((c, gi, wi))
                words.append(w)
        if len(chain) == 1:  # the usual case: a group within one cue, numbered as it is
            c, gi = chain[0]
            ks = keys_for_group(words, gi)
            if ks:
                if last_chain[c] not in (-1, n):
                    per_cue[c].append(Key(chart.REST, chart.REST, (), "", "rest", -1, gi, -1))
                last_chain[c] = n
                per_cue[c].extend(ks)
            continue
        pos: dict[tuple[int, int], int] = {}
        for key in keys_for_group(words, 0):
            c, gi, wi = owners[key.word_index]
            if last_chain[c] not in (-1, n):
                per_cue[c].append(Key(chart.REST, chart.REST, (), "", "rest", -1, gi, -1))
            last_chain[c] = n
            p = pos.get((c, gi), 0)
            per_cue[c].append(replace(key, group=gi, word_index=wi, position=p))
            pos[(c, gi)] = p + 1
    for c, cue in enumerate(cues):
        cue.keys = per_cue[c]
