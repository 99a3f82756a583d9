"""The gestural score: keys with gesture times, phonemes with times, events.

It is the hinge of cuecast: the timing stage writes it, the stream's key layer
carries it losslessly (times at 1 ms here, 10 ms on air), the synthesizer turns
it into motion on both sides. All times are integer milliseconds of programme
time. The JSON form is documented in ``docs/stream.md`` ("The gestural score").

    {"format": "cuecast-score", "version": 1, "timing": "gibert2005",
     "duration_ms": 61000,
     "phonemes": [{"symbol": "b", "start_ms": 1200, "end_ms": 1265, "group": 0}, ...],
     "keys": [{"shape": 4, "placement": 2, "kind": "CV", "phonemes": ["b", "ɔ̃"],
               "word": "bonjour", "first_phoneme": 0, "group": 0,
               "shape_onset_ms": 1009, "shape_target_ms": 1176, "shape_offset_ms": 1374,
               "placement_onset_ms": 1011, "placement_target_ms": 1176,
               "placement_offset_ms": 1418}, ...],
     "events": [{"kind": "non-speech", "text": "[Musique]", "start_ms": 0, "end_ms": 900}],
     "cues": [{"index": 1, "start_ms": 1000, "end_ms": 3500, "text": "Bonjour !",
               "alignment": "audio"}]}

Rest keys (shape 0, placement 0, kind "rest") have no phonemes and
``first_phoneme`` -1.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from . import chart
from .errors import InputError

FORMAT = "cuecast-score"
VERSION = 1
TIMINGS = ("gibert2005", "attina")
DEFAULT_TIMING = TIMINGS[0]      #: the paper's Table II
EVENT_KINDS = ("non-speech", "pause", "music", "gap")


@dataclass
class PhonemeTime:
    symbol: str
    start_ms: int
    end_ms: int
    group: int = 0


@dataclass
class KeyGesture:
    shape: int
    placement: int
    kind: str
    phonemes: list[str]
    word: str = ""
    first_phoneme: int = -1
    group: int = 0
    shape_onset_ms: int = 0
    shape_target_ms: int = 0
    shape_offset_ms: int = 0
    placement_onset_ms: int = 0
    placement_target_ms: int = 0
    placement_offset_ms: int = 0

    @property
    def target_ms(self) -> int:
        return self.placement_target_ms


@dataclass
class Event:
    kind: str
    start_ms: int
    end_ms: int
    text: str = ""


@dataclass
class CueInfo:
    index: int
    start_ms: int
    end_ms: int
    text: str
    alignment: str = "duration"  # "audio" or "duration"
    note: str = ""
    #: the aligner's confidence in the cue's times, 0-1 (None: no audio, or an aligner without one)
    confidence: float | None = None


@dataclass
class Score:
    timing: str = DEFAULT_TIMING
    duration_ms: int = 0
    phonemes: list[PhonemeTime] = field(default_factory=list)
    keys: list[KeyGesture] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    cues: list[CueInfo] = field(default_factory=list)

    # --- JSON -------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION, "timing": self.timing,
                "duration_ms": self.duration_ms,
                "phonemes": [asdict(p) for p in self.phonemes],
                "keys": [asdict(k) for k in self.keys],
                "events": [asdict(e) for e in self.events],
                "cues": [asdict(c) for c in self.cues]}

    def dumps(self) -> str:
        return json.dumps(self.to_json(), ensure_ascii=False, indent=1)

    def save(self, path: str) -> None:
        import os
        tmp = f"{path}.part"
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(self.dumps())
        os.replace(tmp, path)

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str = "score") -> "Score":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise InputError(f"{where}: not a cuecast score (no \"format\": \"{FORMAT}\")")
        if d.get("version") != VERSION:
            raise InputError(f"{where}: score version {d.get('version')!r} is not supported (this cuecast reads {VERSION})")
        try:
            s = cls(timing=str(d.get("timing", DEFAULT_TIMING)), duration_ms=int(d.get("duration_ms", 0)),
                    phonemes=[_build(PhonemeTime, p) for p in d.get("phonemes", [])],
                    keys=[_build(KeyGesture, k) for k in d.get("keys", [])],
                    events=[_build(Event, e) for e in d.get("events", [])],
                    cues=[_build(CueInfo, c) for c in d.get("cues", [])])
        except (TypeError, ValueError, KeyError) as e:
            raise InputError(f"{where}: malformed score ({e})") from None
        s.validate(where)
        return s

    @classmethod
    def load(cls, path: str) -> "Score":
        try:
            with open(path, encoding="utf-8") as f:
                d = json.load(f)
        except OSError as e:
            raise InputError(f"{path}: cannot read the score ({e.strerror})") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise InputError(f"{path}: not valid JSON ({e}); write it with `cuecast score`") from None
        return cls.from_json(d, path)

    # --- checks -----------------------------------------------------------
    def validate(self, where: str = "score") -> None:
        for i, p in enumerate(self.phonemes):
            chart.normalize(p.symbol)
            if p.end_ms < p.start_ms:
                raise InputError(f"{where}: phoneme {i} ({p.symbol}) ends before it starts")
        for i, k in enumerate(self.keys):
            if not (0 <= k.shape <= chart.N_SHAPES and 0 <= k.placement <= chart.N_PLACEMENTS):
                raise InputError(f"{where}: key {i} has shape {k.shape} / placement {k.placement} outside the chart")
            if k.kind not in ("CV", "C", "V", "rest"):
                raise InputError(f"{where}: key {i} has unknown kind {k.kind!r}")
            if not (k.shape_onset_ms <= k.shape_target_ms <= k.shape_offset_ms) or \
               not (k.placement_onset_ms <= k.placement_target_ms <= k.placement_offset_ms):
                raise InputError(f"{where}: key {i} has gesture times out of order")


def _build(cls, d: dict[str, Any]):
    names = {f.name for f in fields(cls)}
    unknown = set(d) - names
    kw = {k: v for k, v in d.items() if k in names}
    obj = cls(**kw)
    for f in fields(cls):
        v = getattr(obj, f.name)
        if f.name.endswith("_ms") or f.type in ("int",):
            setattr(obj, f.name, int(v))
    del unknown
    return obj


def syllables_per_second(score: Score) -> float:
    """Syllables (vowels) per second of speech (phoneme time, pauses inside breath groups included)."""
    n = sum(1 for p in score.phonemes if chart.is_vowel(p.symbol))
    speech = 0
    by_group: dict[int, list[PhonemeTime]] = {}
    for p in score.phonemes:
        by_group.setdefault(p.group, []).append(p)
    for ps in by_group.values():
        speech += ps[-1].end_ms - ps[0].start_ms
    return 1000.0 * n / speech if speech else 0.0
