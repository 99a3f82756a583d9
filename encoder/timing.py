"""The timing stage: subtitle cues (and the programme's audio) -> the gestural score.

input:  the front end's analysis of a subtitle file (``encoder.frontend``:
        cues with their times, breath groups of pronounced words, keys), and
        optionally the programme's audio;
output: ``codec.score.Score``: every phoneme with its programme time, every
        key with the onset, target and offset of its hand shape and hand
        placement (``codec.phasing``), the non-speech events, and for each
        cue how it was timed (``CueInfo.alignment`` "audio" or "duration",
        ``note`` saying why a cue fell back).

Per cue, in programme order:
  1. with audio, ``encoder.align`` looks for the cue's speech in its window
     (never before the previous cue's last phoneme) and aligns the phonemes;
  2. if that fails, the duration model (``encoder.durations``) lays the
     phonemes out inside the voice-active span found near the cue, or, with
     no audio or no speech found, from the cue's start, scaled to the cue;
  3. phonemes never go back in time: a cue starts after the previous one's
     last phoneme.
Then all keys of the programme are phased at once, so that the sequence
rules and the rest keys hold across cue boundaries.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from codec import chart, phasing
from codec.keys import Key, keys_for_groups
from codec.score import CueInfo, DEFAULT_TIMING, Event, PhonemeTime, Score

from . import durations

#: the shortest phoneme the stage writes (ms)
MIN_PHONEME_MS = 1
#: a cue may end this much after the programme without a warning (a last cue left on screen)
PAST_END_SLACK_MS = 1000


@dataclass
class CueTiming:
    """How one cue was timed (also in the score's ``cues``)."""
    index: int
    alignment: str
    note: str = ""
    cost_ratio: float | None = None
    confidence: float | None = None
    detail: dict = field(default_factory=dict, repr=False)

    @property
    def aligned_on_audio(self) -> bool:
        return self.alignment == "audio"


@dataclass
class TimingReport:
    cues: list[CueTiming] = field(default_factory=list)

    @property
    def n_audio(self) -> int:
        return sum(c.alignment == "audio" for c in self.cues)

    def to_json(self) -> dict:
        return {"cues": len(self.cues), "aligned_to_audio": self.n_audio,
                "duration_model": len(self.cues) - self.n_audio,
                "fallbacks": [{"cue": c.index, "note": c.note} for c in self.cues if c.alignment != "audio"],
                "per_cue": [{"cue": c.index, "aligned_on_audio": c.aligned_on_audio, "confidence": c.confidence,
                             "note": c.note} for c in self.cues]}


def subtitle_offset_ms(info, stream: int = 0) -> int:
    """How long after the start of the programme's file its audio track ``stream`` starts (ms).

    Subtitle times count from the file's start, as a player shows them; programme time counts from
    the audio's first sample. Nearly always 0 or a few ms; seconds when the sound starts late.
    """
    a = info.audio_stream(stream)
    starts = [s.start_ms for s in info.streams if s.kind in ("audio", "video") and s.start_ms is not None]
    if a.start_ms is None or not starts:
        return 0
    return a.start_ms - min(starts)


def load_audio(path: str, stream: int = 0):
    """The programme's audio track at the aligner's rate, mono (via ffmpeg)."""
    from codec.mediaread import read_audio
    from .align import RATE
    a = read_audio(path, stream, sample_rate=RATE, channels=1)
    return a.samples.reshape(-1), a.sample_rate


def _cue_symbols(cue, group_base: int) -> tuple[list[str], list[int], list[list], list[int], list[bool]]:
    syms: list[str] = []
    grp: list[int] = []
    word_end: list[bool] = []
    for gi, g in enumerate(cue.groups):
        for w in g.words:
            for k, p in enumerate(w.phonemes):
                syms.append(chart.normalize(p))
                grp.append(group_base + gi)
                word_end.append(k == len(w.phonemes) - 1)
    groups = [g.words for g in cue.groups]
    pauses = [durations.pause_for_text(g.pause_after) for g in cue.groups]
    return syms, grp, groups, pauses, word_end


def _duration_times(groups, pauses, grp: list[int], start_ms: int, end_ms: int,
                    span: tuple[int, int] | None) -> tuple[list[PhonemeTime], str]:
    """The duration model's times for one cue, inside ``span`` (speech found) if given."""
    us = durations.units(groups, pauses)
    if not us:
        return [], ""
    if span is not None and span[1] > span[0]:
        nat = durations.natural_ms(us)
        lo, hi = durations.FIT_SCALE
        length = span[1] - span[0]
        if nat * lo // 100 <= length <= nat * hi // 100:
            ph, where = durations.lay_out(us, span[0], span[1]), "the speech found"
        else:
            # the speech found is much longer or shorter than the text: start with it,
            # at a rate the model allows, and stay inside it
            ph = durations.fit(us, span[0], min(span[1], max(end_ms, span[0] + 1)))
            ph = [PhonemeTime(p.symbol, min(p.start_ms, span[1]), min(p.end_ms, span[1]), p.group) for p in ph]
            where = "the start of the speech found"
    else:
        ph, where = durations.fit(us, start_ms, end_ms), "the cue's interval"
    # the model's groups are the cue's groups: give them the programme-wide indices
    ph = [PhonemeTime(p.symbol, p.start_ms, p.end_ms, grp[k]) for k, p in enumerate(ph)]
    return ph, where


def _programme_keys(cues, n_phonemes: Sequence[int], symbols: list[str]) -> list[Key]:
    """The front end's keys in programme order; rebuilt from the groups if they do not cover the phonemes."""
    keys = [k for c in cues for k in c.keys]
    covered = [p for k in keys if k.kind != "rest" for p in k.phonemes]
    if [chart.normalize(p) for p in covered] == symbols:
        return keys
    return keys_for_groups([g.words for c in cues for g in c.groups])


def score_analysis(analysis, audio: np.ndarray | None = None, sample_rate: int | None = None,
                   timing: str = DEFAULT_TIMING, vad_backend: str | None = None,
                   progress: Callable[[int], None] | None = None,
                   aligner: str | None = None) -> tuple[Score, TimingReport]:
    """The gestural score of a subtitle analysis (see the module doc).

    ``aligner``: ``encoder.align.METHODS`` -- "acoustic" (forced alignment on the acoustic model,
    the default when its weights are installed) or "dtw" (espeak-ng references)."""
    phasing.model(timing)  # unknown names fail before any work
    method = resolve_aligner(aligner)
    # the matrices are small: BLAS threads would only spin against each other
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1, user_api="blas"):
        return _score(analysis, audio, sample_rate, timing, vad_backend, progress, method)


def resolve_aligner(name: str | None) -> str:
    from codec.errors import InputError
    from . import acoustic, align
    if name is None:
        return align.DEFAULT_METHOD if acoustic.available() else "dtw"
    if name not in align.METHODS:
        raise InputError(f"unknown aligner {name!r}; use one of {', '.join(align.METHODS)}")
    return name


def _score(analysis, audio, sample_rate, timing, vad_backend, progress, method) -> tuple[Score, TimingReport]:
    prog = None
    if audio is not None:
        from . import align, vad
        prog = align.ProgrammeAudio(audio, sample_rate or align.RATE, vad_backend or vad.DEFAULT)
    report = TimingReport()
    score = Score(timing=timing)
    all_syms: list[str] = []
    phon: list[PhonemeTime] = []
    n_per_cue: list[int] = []
    group_base = 0
    prev_end = 0
    for ci, cue in enumerate(analysis.cues):
        syms, grp, groups, pauses, word_end = _cue_symbols(cue, group_base)
        group_base += len(cue.groups)
        score.events.extend(Event(e.kind, e.start_ms, e.end_ms, e.text) for e in cue.events)
        info = CueInfo(cue.index, cue.start_ms, cue.end_ms, cue.text, "duration", "")
        times: list[PhonemeTime] = []
        ratio = conf = None
        detail: dict = {}
        if syms:
            span = None
            if prog is not None:
                from . import align
                if method == "acoustic":
                    al = align.align_cue_acoustic(prog, syms, word_end, cue.start_ms, cue.end_ms, lo_ms=prev_end,
                                                  groups=grp)
                else:
                    al = align.align_cue(prog, cue.text, syms, cue.start_ms, cue.end_ms, lo_ms=prev_end,
                                         groups=grp)
                ratio = al.cost_ratio if method == "dtw" else None
                conf = al.confidence
                detail = al.detail
                span = al.speech
                if al.phonemes is not None:
                    times, info.alignment = al.phonemes, "audio"
                else:
                    info.note = al.note
            if not times:
                times, where = _duration_times(groups, pauses, grp, max(cue.start_ms, prev_end),
                                               cue.end_ms, span if prog is not None else None)
                if prog is None:
                    info.note = f"no audio given; duration model in {where}"
                else:
                    info.note = f"{info.note}; duration model in {where}" if info.note else \
                        f"duration model in {where}"
            times = _monotonic(times, prev_end)
            if times:
                prev_end = times[-1].end_ms
        if len(times) != len(syms):
            raise AssertionError(f"cue {cue.index}: {len(times)} times for {len(syms)} phonemes")
        all_syms.extend(syms)
        phon.extend(times)
        n_per_cue.append(len(syms))
        score.cues.append(info)
        info.confidence = None if conf is None else round(float(conf), 3)
        report.cues.append(CueTiming(cue.index, info.alignment, info.note, ratio, info.confidence, detail))
        if progress is not None:
            progress(ci + 1)
    keys = _programme_keys(analysis.cues, n_per_cue, all_syms)
    score.phonemes = phon
    score.keys = phasing.phase(keys, phon, timing)
    ends = [p.end_ms for p in phon] + [c.end_ms for c in analysis.cues] + \
        [max(k.shape_offset_ms, k.placement_offset_ms) for k in score.keys]
    if prog is not None:
        ends.append(prog.duration_ms)
    score.duration_ms = max(ends, default=0)
    return score, report


def past_the_end(score: Score, duration_ms: int, name: str) -> list[str]:
    """Warnings for the cues of speech the programme never reaches: starting at or after its end
    (nothing of them is seen) or running past it (their last words are cut).

    Raises InputError when not one cue of speech starts before the end: the subtitles are not this
    programme's, or their times carry an offset (broadcast timecode from 10:00:00).
    """
    from codec.errors import InputError
    from .subtitles import fmt_ms
    speech = [c for c in score.cues if c.text.strip()]
    after = [c for c in speech if c.start_ms >= duration_ms]
    if speech and len(after) == len(speech):
        raise InputError(f"{name}: every cue starts after the end of the programme ({fmt_ms(duration_ms)}); "
                         f"the first at {fmt_ms(after[0].start_ms)}: these subtitles are another programme's, "
                         f"or their times are offset (a timecode from 10:00:00?) — shift them to the "
                         f"programme's time")
    out = []
    if after:
        shown = ", ".join(str(c.index) for c in after[:8]) + (" ..." if len(after) > 8 else "")
        out.append(f"{name}: {len(after)} cue(s) start after the end of the programme ({fmt_ms(duration_ms)}), "
                   f"not cued: cue {shown} (from {fmt_ms(after[0].start_ms)}, \"{after[0].text[:40]}\"); "
                   f"check that the subtitles are this programme's and their times match it")
    cut = [c for c in speech if c.start_ms < duration_ms and c.end_ms - duration_ms > PAST_END_SLACK_MS]
    for c in cut:
        out.append(f"{name}: cue {c.index} ({fmt_ms(c.start_ms)} --> {fmt_ms(c.end_ms)}) runs past the end "
                   f"of the programme ({fmt_ms(duration_ms)}); its last words may not be cued")
    return out


def _monotonic(times: list[PhonemeTime], floor: int) -> list[PhonemeTime]:
    """Phonemes in order, none before ``floor`` nor before the one before it."""
    out = []
    t = floor
    for p in times:
        a = max(p.start_ms, t)
        b = max(p.end_ms, a + MIN_PHONEME_MS)
        out.append(PhonemeTime(p.symbol, a, b, p.group))
        t = a
    # ends may not run past the next start
    for k in range(len(out) - 1):
        if out[k].end_ms > out[k + 1].start_ms:
            nxt = out[k + 1].start_ms
            out[k] = PhonemeTime(out[k].symbol, out[k].start_ms, max(out[k].start_ms, nxt), out[k].group)
    return out


def score_subtitles(subs: str, audio_path: str | None = None, timing: str = DEFAULT_TIMING,
                    lexicon=None, vad_backend: str | None = None,
                    progress: Callable[[int], None] | None = None) -> tuple[Score, TimingReport]:
    """Read a subtitle file (and the programme's audio) and score it."""
    from . import frontend
    analysis = frontend.analyze_subtitles(subs, lexicon)
    audio = sr = None
    if audio_path is not None:
        audio, sr = load_audio(audio_path)
    return score_analysis(analysis, audio, sr, timing, vad_backend, progress)


def score_text(text: str, timing: str = DEFAULT_TIMING, start_ms: int = 600, tempo: int = 100,
               tail_ms: int = 600) -> Score:
    """TEXT -> gestural score: front end, the duration model, phasing (`cuecast score` without audio).

    The speech starts at ``start_ms``; ``tempo`` scales the duration model's durations in percent
    (200 = twice as slow); the score ends ``tail_ms`` after its last phoneme or gesture."""
    from codec.errors import InputError
    from . import frontend
    groups = [g for g in frontend.analyze_text(text) if g.words and any(w.phonemes for w in g.words)]
    if not groups:
        raise InputError(f"{text!r}: no French words to cue in it")
    us = durations.units([g.words for g in groups], [durations.pause_for_text(g.pause_after) for g in groups])
    ph = durations.lay_out(us, start_ms, start_ms + durations.natural_ms(us) * int(tempo) // 100)
    gestures = phasing.phase(frontend.keys_for(groups), ph, timing)
    end = max([ph[-1].end_ms] + [k.placement_offset_ms for k in gestures]) + tail_ms
    return Score(timing=timing, duration_ms=end, phonemes=ph, keys=gestures)
