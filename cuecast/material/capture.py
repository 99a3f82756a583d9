"""A motion capture of a cuer cueing a programme, as a live interpreter's would come (test material).

    reference_capture(score, "interpreter.c3d", rate_hz=100, dropped=DROPPED)

The reference cuer (``lab.cuer.performer``) cues the programme's phonemes at their times (the
score the encoder aligned on the sound), with its own timing variability; the capture is recorded
as a Vicon would (``lab.cuer.corpus.record``: noise, occlusion by the hand and fingers, tracking
gaps, neighbouring markers swapping labels for a few frames) at the capture's own rate, some markers
are never captured at all (``dropped``: fallen off, or outside every camera), and the labels are a
capture suite's (``Interpreter:index_tip``). The given keys and the clean markers are kept beside it
(``.truth.npz``, evaluation only).
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np

#: markers a test capture lacks altogether (one of the back of the hand, a fingertip, a lip corner, a cheek)
DROPPED = ("hand:boh_center", "hand:little_tip", "face:cheek_mid_l", "face:jaw_r3")


def groups_of(score) -> tuple[list[list[str]], list]:
    """The score's phonemes as the performer takes them: breath groups of symbols, and their times."""
    groups: list[list[str]] = []
    last = None
    for p in score.phonemes:
        if p.group != last:
            groups.append([])
            last = p.group
        groups[-1].append(p.symbol)
    return groups, list(score.phonemes)


def reference_capture(score, path: str | os.PathLike, rate_hz: int = 100, dropped=DROPPED, seed: int = 25,
                      subject: str = "Interpreter", swap_rate_per_s: float | None = None) -> Path:
    """Write the reference cuer's capture of cueing ``score`` (programme time 0 = its first frame)."""
    from codec.cuer import c3d_io
    from codec.cuer.markers import MARKERS
    from lab.cuer import corpus, performer
    rng = np.random.default_rng(seed)
    groups, ptimes = groups_of(score)
    perf = performer.perform(groups, rng, rate=rate_hz, ptimes=ptimes)
    old = corpus.SWAP_RATE_PER_S
    try:
        if swap_rate_per_s is not None:
            corpus.SWAP_RATE_PER_S = swap_rate_per_s
        rec = corpus.record(perf, rng, name=Path(path).stem)
    finally:
        corpus.SWAP_RATE_PER_S = old
    gone = [MARKERS.index(d) for d in dropped]
    rec.markers[:, gone] = np.nan
    labels = tuple(f"{subject}:{m.split(':', 1)[1]}" for m in rec.labels)
    path = Path(path)
    c3d_io.write_recording(path.parent, replace(rec, labels=labels, name=path.stem))
    return path


def sentence_score(indices, seed: int = 3, gap_ms: int = 600):
    """A score of corpus-3 sentences said one after the other (phoneme times from the reference cuer's
    own speech timing), for a capture without a programme's sound."""
    from lab.cuer import corpus, performer
    from codec.score import PhonemeTime, Score
    rng = np.random.default_rng(seed)
    out, t0, g0 = [], 0, 0
    for i in indices:
        groups = [list(g) for g in corpus.sentences()[i].groups]
        times = performer.phoneme_times(groups, rng)
        for p in times:
            out.append(PhonemeTime(p.symbol, p.start_ms + t0, p.end_ms + t0, p.group + g0))
        t0 = out[-1].end_ms + gap_ms
        g0 = out[-1].group + 1
    return Score(duration_ms=t0, phonemes=out)
