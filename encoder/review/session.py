"""One programme under review: its cues, keys, flags, score and the user lexicon.

input:  the programme (a media file: its audio is what the cues are timed
        against), its subtitle file, the user lexicon TSV (created on the
        first correction if missing);
output: the review as JSON-ready dicts (``cues_json``, ``score_json``), and
        ``set_pronunciation(word, phonemes)``: checks the phonemes against the
        chart's inventory, writes the lexicon file atomically, re-cues every
        cue (front end, keys, timing) and says which cues use the word and
        which changed.

The programme's audio is decoded once, mono at the aligner's rate
(``encoder.align.RATE``): it times the cues, draws the waveform and is what
the page plays (``audio.Programme``).
"""

from __future__ import annotations

import os
import threading
import time
import unicodedata
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from codec import chart
from codec.errors import InputError, PhonemeError
from codec.score import DEFAULT_TIMING, Score

from ..phonetize import Lexicon

#: the longest word the editor takes (characters)
MAX_WORD_CHARS = 64
#: the most phonemes one entry may hold
MAX_PHONEMES = 40
#: how far around a cue's speech its preview runs (ms)
PREVIEW_MARGIN_MS = 300


def word_key(word: str) -> str:
    """How the lexicon compares words (case-insensitive, NFC, typographic apostrophe folded)."""
    return unicodedata.normalize("NFC", word.strip().replace("’", "'")).lower()


def check_word(word: object) -> str:
    """A word the lexicon can hold, or an InputError saying why not."""
    if not isinstance(word, str) or not word.strip():
        raise InputError("give the word to correct")
    w = unicodedata.normalize("NFC", word.strip())
    if len(w) > MAX_WORD_CHARS:
        raise InputError(f"{w[:20]}…: a word has at most {MAX_WORD_CHARS} characters")
    if any(c in w for c in "\t\r\n#") or not any(c.isalpha() for c in w):
        raise InputError(f"{w!r}: a lexicon word has letters and no tab, line break or #")
    return w


def check_phonemes(text: object) -> tuple[str, ...]:
    """Phonemes written with or without spaces -> chart symbols; PhonemeError naming the bad ones."""
    if not isinstance(text, str):
        raise PhonemeError("give the phonemes as text, e.g. kɔvalʃik")
    try:
        syms = chart.split_phonemes(text.strip())
    except PhonemeError as e:
        raise PhonemeError(f"/{text.strip()}/: {e}") from None
    if len(syms) > MAX_PHONEMES:
        raise PhonemeError(f"{len(syms)} phonemes: an entry has at most {MAX_PHONEMES}")
    return tuple(syms)


def write_lexicon_entry(path: Path, word: str, phonemes: tuple[str, ...]) -> None:
    """Set (or with no phonemes remove) ``word`` in the TSV at ``path``, atomically.

    Comments and the other entries stay as they are; the file is written
    beside itself and renamed over the old one, so a reader never sees half.
    """
    lines: list[str] = []
    if path.exists():
        try:
            lines = path.read_text("utf-8-sig").splitlines()
        except (OSError, UnicodeDecodeError) as e:
            raise InputError(f"{path}: cannot read the lexicon ({e})") from None
    else:
        lines = ["# cuecast user lexicon: word<TAB>phonemes (LPC chart symbols), written by cuecast review"]
    key = word_key(word)
    entry = f"{word}\t{' '.join(phonemes)}" if phonemes else None
    out: list[str] = []
    done = False
    for line in lines:
        head = line.split("#", 1)[0]
        if "\t" in head and word_key(head.split("\t", 1)[0]) == key:
            if entry is not None and not done:
                out.append(entry)
            done = True
            continue
        out.append(line)
    if entry is not None and not done:
        out.append(entry)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.part")
    try:
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.write("\n".join(out) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise InputError(f"{path}: cannot write the lexicon ({e.strerror}); check the folder is writable") from None


@dataclass
class Edit:
    word: str
    phonemes: tuple[str, ...]
    cues_using: list[int]
    changed: list[int]
    version: int
    #: wall-clock time of the write and the re-cueing (ms)
    elapsed_ms: int = 0

    def to_json(self) -> dict:
        return {"word": self.word, "phonemes": list(self.phonemes), "cues_using": self.cues_using,
                "changed": self.changed, "version": self.version, "elapsed_ms": self.elapsed_ms}


class ReviewSession:
    """The review of one programme: settings in the constructor, edits through ``set_pronunciation``.

    ``audio``: an ``audio.Programme`` (decoded audio) or None to time the cues
    by the duration model alone.
    """

    def __init__(self, programme: str | os.PathLike, subs: str | os.PathLike,
                 lexicon: str | os.PathLike | None = None, *, audio=None, timing: str = DEFAULT_TIMING,
                 progress: Callable[[str], None] | None = None):
        self.programme = Path(programme).resolve()
        self.folder = self.programme.parent
        self.subs = Path(subs).resolve()
        self.lexicon_path = Path(lexicon).resolve() if lexicon else \
            self.folder / f"{self.programme.stem}.lexicon.tsv"
        self.audio = audio
        self.timing = timing
        self._progress = progress or (lambda what: None)
        self._lock = threading.RLock()
        self.version = 0
        self.user = Lexicon.load(str(self.lexicon_path)) if self.lexicon_path.exists() else \
            Lexicon({}, str(self.lexicon_path))
        self._recue()

    # -- analysis ---------------------------------------------------------------------------

    def _recue(self) -> None:
        from .. import frontend, timing
        self._progress("reading the subtitles")
        analysis = frontend.analyze_subtitles(str(self.subs), self.user)
        self._progress("timing the cues against the audio" if self.audio is not None else "timing the cues")
        samples = self.audio.samples if self.audio is not None else None
        rate = self.audio.sample_rate if self.audio is not None else None
        score, report = timing.score_analysis(analysis, samples, rate, self.timing)
        self.analysis, self.score, self.report = analysis, score, report
        # each cue's phonemes in the score, by count (the score keeps the cues' order)
        self._phon_span: dict[int, tuple[int, int]] = {}
        k = 0
        for c in analysis.cues:
            n = sum(len(w.phonemes) for g in c.groups for w in g.words)
            self._phon_span[c.index] = (k, k + n)
            k += n

    def cue(self, index: int):
        for c in self.analysis.cues:
            if c.index == index:
                return c
        raise InputError(f"there is no cue {index} in {self.subs.name}")

    def cues_using(self, word: str) -> list[int]:
        key = word_key(word)
        return [c.index for c in self.analysis.cues
                if any(word_key(w.text) == key for g in c.groups for w in g.words)
                or any(word_key(f.get("word", "")) == key for g in c.groups for f in g.flags)]

    # -- JSON views -------------------------------------------------------------------------

    def _cue_json(self, c) -> dict:
        info = next((ci for ci in self.score.cues if ci.index == c.index), None)
        a, b = self._phon_span.get(c.index, (0, 0))
        ph = self.score.phonemes[a:b]
        groups = []
        for g in c.groups:
            words = []
            used: set[int] = set()
            for w in g.words:
                wk = word_key(w.text)
                fl = []
                for i, f in enumerate(g.flags):
                    fw = word_key(f.get("word", ""))
                    spoken = [word_key(s) for s in str(f.get("as", "")).split()]
                    if fw == wk or wk in spoken:
                        fl.append({k: v for k, v in f.items()})
                        used.add(i)
                words.append({"text": w.text, "phonemes": list(w.phonemes), "flags": fl,
                              "in_user_lexicon": self.user.lookup(w.text) is not None})
            other = [f for i, f in enumerate(g.flags) if i not in used]
            groups.append({"text": g.text, "pause_after": g.pause_after, "words": words, "flags": other})
        return {"index": c.index, "start_ms": c.start_ms, "end_ms": c.end_ms, "line": c.line,
                "text": c.text, "raw": c.raw, "joins_next": c.joins_next,
                "events": [vars(e).copy() for e in c.events],
                "keys": [{"shape": k.shape, "placement": k.placement, "kind": k.kind,
                          "phonemes": list(k.phonemes), "word": k.word} for k in c.keys],
                "groups": groups,
                "speech_ms": [ph[0].start_ms, ph[-1].end_ms] if ph else None,
                "alignment": info.alignment if info else "duration", "note": info.note if info else "",
                "n_flags": sum(len(w["flags"]) for g in groups for w in g["words"]) +
                sum(len(g["flags"]) for g in groups)}

    def cues_json(self) -> dict:
        with self._lock:
            return {"version": self.version, "programme": self.programme.name, "subtitles": self.subs.name,
                    "lexicon": str(self.lexicon_path), "duration_ms": self.score.duration_ms,
                    "warnings": list(self.analysis.warnings), "timing": self.report.to_json(),
                    "cues": [self._cue_json(c) for c in self.analysis.cues]}

    def score_json(self) -> dict:
        with self._lock:
            return dict(self.score.to_json(), version=self.version)

    def lexicon_json(self) -> dict:
        with self._lock:
            return {"path": str(self.lexicon_path),
                    "entries": {w: list(p) for w, p in sorted(self.user.entries.items())}}

    def preview_window(self, index: int) -> tuple[int, int]:
        """Programme times (ms) a cue's preview runs between: its speech, and a margin."""
        with self._lock:
            c = self.cue(index)
            a, b = self._phon_span[c.index]
            ph = self.score.phonemes[a:b]
            lo = (ph[0].start_ms if ph else c.start_ms) - PREVIEW_MARGIN_MS
            hi = (ph[-1].end_ms if ph else c.end_ms) + PREVIEW_MARGIN_MS
            return max(0, lo), hi

    def preview_score(self, index: int) -> Score:
        """The part of the score around one cue's speech, shifted to start at 0."""
        with self._lock:
            lo, hi = self.preview_window(index)
            a, b = self._phon_span[index]
            ph = self.score.phonemes[a:b]
            keys = [k for k in self.score.keys if k.kind != "rest" and lo <= k.placement_target_ms <= hi]
            return shifted(Score(timing=self.score.timing, duration_ms=hi - lo, phonemes=list(ph),
                                 keys=keys), lo)

    # -- the editor -------------------------------------------------------------------------

    def set_pronunciation(self, word: object, phonemes: object) -> Edit:
        """Write ``word``'s phonemes into the user lexicon (empty: remove it) and re-cue."""
        w = check_word(word)
        syms = check_phonemes(phonemes) if isinstance(phonemes, str) and phonemes.strip() else ()
        if not isinstance(phonemes, str):
            raise PhonemeError("give the phonemes as text, e.g. kɔvalʃik (empty to remove the entry)")
        t0 = time.monotonic()
        with self._lock:
            before = {c.index: [(k.shape, k.placement) for k in c.keys] for c in self.analysis.cues}
            write_lexicon_entry(self.lexicon_path, w, syms)
            self.user = Lexicon.load(str(self.lexicon_path))
            self._recue()
            self.version += 1
            after = {c.index: [(k.shape, k.placement) for k in c.keys] for c in self.analysis.cues}
            changed = [i for i in after if after[i] != before.get(i)]
            return Edit(w, syms, self.cues_using(w), changed, self.version,
                        int((time.monotonic() - t0) * 1000))


def shifted(score: Score, lo: int) -> Score:
    """``score`` with every time moved back by ``lo`` ms."""
    from dataclasses import replace
    ph = [replace(p, start_ms=p.start_ms - lo, end_ms=p.end_ms - lo) for p in score.phonemes]
    keys = [replace(k, shape_onset_ms=k.shape_onset_ms - lo, shape_target_ms=k.shape_target_ms - lo,
                    shape_offset_ms=k.shape_offset_ms - lo, placement_onset_ms=k.placement_onset_ms - lo,
                    placement_target_ms=k.placement_target_ms - lo,
                    placement_offset_ms=k.placement_offset_ms - lo) for k in score.keys]
    return Score(timing=score.timing, duration_ms=score.duration_ms, phonemes=ph, keys=keys)
