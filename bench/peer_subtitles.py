"""Other parsers' test files against cuecast's subtitle reader: nothing the peer reads lost silently.

input: the subtitle files the tests of pysrt 1.1.2 (11) and webvtt-py 0.6.0 (38) ship
(``tests/encoder/data/peers/``, their sources and licences in the README there), each read by its
own peer (pysrt; webvtt-py's ``read``, ``from_srt``, ``from_sbv``) and by cuecast (the front end
``cuecast cues`` runs, or the score ``cuecast encode`` sends);
output: per file, what cuecast made of it -- cues, or a refusal (a ``CuecastError``: its message
must name the file), or an internal error (anything else) -- and the words the peer reads that
cuecast neither cues nor names in a warning (``unaccounted``).

A word is what a player shows of the peer's text: the peer's text without its tags, ASS override
blocks (``{\\an8}``) and MicroDVD control codes (``{y:i}``) taken out, ``\\N``, ``\\h`` read as
spaces (pysrt's capability tester asks players to do so) and entities as what they stand for, split
into runs of letters. A
caption's words are accounted for when they are in the text or the events of the cuecast cue(s)
at its start, or in a warning that names it (its number, its start time) or quotes them; with a
programme's end, a caption starting after it is accounted for by the warning that says so.
"""

from __future__ import annotations

import html
import os
import pathlib
import re
from dataclasses import dataclass, field

ROOT = pathlib.Path(__file__).resolve().parents[1]
PEERS = ROOT / "tests" / "encoder" / "data" / "peers"
#: pysrt's own test opens this one with its encoding; the peer is given it, cuecast is not
PEER_ENCODINGS = {"windows-1252.srt": "windows-1252"}
_HIDDEN = re.compile(r"\{\\[^}]*\}|\{[A-Za-z]:[^}]*\}")
_BREAKS = re.compile(r"\\[Nnh]")
_WORD = re.compile(r"[^\W\d_]+")


def files() -> list[pathlib.Path]:
    """The 49 files: pysrt's 11 .srt, then webvtt-py's 38 samples."""
    return (sorted((PEERS / "pysrt-1.1.2").glob("*.srt"))
            + sorted(p for p in (PEERS / "webvtt-py-0.6.0").iterdir() if p.suffix in (".vtt", ".srt", ".sbv")))


def words(text: str) -> list[str]:
    """The runs of letters a player shows (an entity such as &lt; shown as what it stands for)."""
    return _WORD.findall(html.unescape(_BREAKS.sub(" ", _HIDDEN.sub("", text))).lower())


@dataclass
class Caption:
    n: int                      #: its place in the file, from 1
    ident: str | None           #: its number or identifier in the file
    start_ms: int
    words: list[str]


def peer_captions(path: pathlib.Path) -> list[Caption] | None:
    """The captions the file's own peer reads (None: the peer refuses the file)."""
    if path.parent.name.startswith("pysrt"):
        import pysrt
        try:
            subs = pysrt.open(str(path), encoding=PEER_ENCODINGS.get(path.name))
        except (UnicodeError, pysrt.Error):
            return None
        return [Caption(k + 1, str(s.index), s.start.ordinal, words(s.text_without_tags)) for k, s in enumerate(subs)]
    import webvtt
    read = {".vtt": webvtt.read, ".srt": webvtt.from_srt, ".sbv": webvtt.from_sbv}[path.suffix]
    try:
        caps = read(str(path))
    except (webvtt.errors.MalformedFileError, webvtt.errors.MalformedCaptionError, UnicodeError):
        return None
    return [Caption(k + 1, c.identifier, int(c.start_time.in_milliseconds()), words(c.text))
            for k, c in enumerate(caps)]


@dataclass
class CuecastCue:
    index: int
    start_ms: int
    end_ms: int
    words: set[str]


@dataclass
class Reading:
    """What cuecast made of a file."""
    cues: list[CuecastCue] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    refusal: str | None = None          #: a CuecastError's message
    internal_error: str | None = None
    end_ms: int | None = None           #: the programme's end (encode), after which cues are cut


def _fmt(ms: int) -> str:
    from encoder.subtitles import fmt_ms
    return fmt_ms(ms)


def unaccounted(path: pathlib.Path, peer: list[Caption], got: Reading) -> list[dict]:
    """The peer's captions with words cuecast neither cues nor warns of: [{caption, start, missing}]."""
    out = []
    after_end = got.end_ms is not None and any("after the end of the programme" in w for w in got.warnings)
    quoted = set(words(" ".join(w for w in got.warnings if '"' in w)))
    for cap in peer:
        if not cap.words or (after_end and cap.start_ms >= got.end_ms):
            continue
        have: set[str] = set()
        for c in got.cues:
            if abs(c.start_ms - cap.start_ms) <= 1 or c.start_ms <= cap.start_ms < c.end_ms:
                have |= c.words
        names = {str(cap.n)} | ({cap.ident} if cap.ident and cap.ident.isdigit() else set())
        for w in got.warnings:
            if any(re.search(rf"\bcue {re.escape(n)}\b", w) for n in names) or _fmt(cap.start_ms) in w:
                have |= set(words(w))
        missing = [x for x in cap.words if x not in have and x not in quoted]
        if missing:
            out.append({"file": path.name, "caption": cap.n, "start": _fmt(cap.start_ms),
                        "missing": " ".join(dict.fromkeys(missing))})
    return out


def read_by_front_end(path: pathlib.Path) -> Reading:
    """The file through what ``cuecast cues --subs FILE`` runs (the front end), in this process."""
    from codec.errors import CuecastError
    from encoder import frontend
    r = Reading()
    try:
        a = frontend.analyze_subtitles(str(path))
    except CuecastError as e:
        r.refusal = str(e)
        return r
    except Exception as e:             # noqa: BLE001 -- what this hunts
        r.internal_error = f"{type(e).__name__}: {e}"
        return r
    r.warnings = list(a.warnings)
    r.cues = [CuecastCue(c.index, c.start_ms, c.end_ms,
                         set(words(c.text)) | set(words(" ".join(e.text for e in c.events)))) for c in a.cues]
    return r


def read_from_score(score, warnings: list[str], end_ms: int) -> Reading:
    """What ``cuecast encode`` sent: the score's cues and events, its warnings."""
    r = Reading(warnings=list(warnings), end_ms=end_ms)
    for c in score.cues:
        ev = " ".join(e.text for e in score.events if c.start_ms <= e.start_ms < max(c.end_ms, c.start_ms + 1))
        r.cues.append(CuecastCue(c.index, c.start_ms, c.end_ms, set(words(c.text)) | set(words(ev))))
    return r


def names_the_file(path: pathlib.Path, message: str) -> bool:
    return path.name in message or os.fspath(path) in message
