"""Phasing: phoneme times -> the hand's gestures for each key.

input:  LPC keys (``codec.keys.Key``, in order) and the times of the phonemes
        they cover (``codec.score.PhonemeTime``, one per phoneme of the
        non-rest keys, in the same order); a phasing model's name;
output: ``codec.score.KeyGesture`` per key, with onset, target and offset of
        the hand shape and of the hand placement in integer ms, and rest keys
        (0, 0) where the hand has time to go back to rest.

The decoder's synthesizer resynthesizes the motion from the key layer (keys
and phoneme times), so both sides run this code: it is integer arithmetic
only, and the models are tables.

Each key has an acoustic onset A1 (the start of its first phoneme: the
consonant of a CV or C key, the vowel of a V key) and a duration D (start of
its first phoneme to end of its last).

``gibert2005`` -- Table II of Gibert, Bailly et al. (2005): mean delays (ms)
from A1, by key kind::

                 shape                    placement
               onset target offset      onset target offset
        CV     -191   -24    174        -189   -24    218
        C      -234  -110     24        -386  -110    248
        V      -517  -177     62        -324  -177     15

  onset/offset bound the interval where the key dominates its neighbours,
  target is the middle of the hold.

``attina`` -- Attina et al. (2004), in proportion to D:
  placement  CV (and C): from A1 - 0.62 D to A1 + 0.10 D;
             V:          from A1 - 0.46 D to A1 + 0.21 D;
  shape      every kind: from A1 - 0.54 D to A1.
  onset = start of the transition, target = its end; the hand holds the key
  until the next key's transition starts (offset = next onset), and until
  A1 + D for the last key of a stretch. Products are rounded half away from
  zero to the ms: ``(62 * D + 50) // 100``. C keys (not in Attina's data)
  follow the CV rule with D the consonant's duration.

Sequence rules, per articulator (shape, placement), so that no two gestures
overlap impossibly:
  1. nothing before programme time 0;
  2. a target comes at least ``MIN_TARGET_GAP_MS`` after the previous one;
  3. a transition starts no earlier than the previous target is reached;
  4. a key stops dominating once the next key's target is reached
     (offset <= next target);
  5. onset <= target <= offset.
Where the model's times already satisfy them (normal speaking rates) they are
the model's to the millisecond.

Rest keys: between two keys the hand goes to rest (0, 0) when, for both
articulators, the next onset comes at least ``REST_MIN_GAP_MS`` after the
previous offset; the rest gesture starts at the previous offset, reaches rest
``REST_MOVE_MS`` later and leaves at the next onset. After the last key the
hand goes to rest the same way. Before the first key the hand is at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from . import chart
from .keys import Key
from .score import DEFAULT_TIMING, KeyGesture, PhonemeTime, TIMINGS

MIN_TARGET_GAP_MS = 40
REST_MIN_GAP_MS = 500
REST_MOVE_MS = 200

#: Table II (ms from the acoustic onset): kind -> articulator -> (onset, target, offset)
TABLE_II: dict[str, dict[str, tuple[int, int, int]]] = {
    "CV": {"shape": (-191, -24, 174), "placement": (-189, -24, 218)},
    "C": {"shape": (-234, -110, 24), "placement": (-386, -110, 248)},
    "V": {"shape": (-517, -177, 62), "placement": (-324, -177, 15)},
}

#: Attina's proportions of D, in hundredths: kind -> articulator -> (onset, target)
ATTINA: dict[str, dict[str, tuple[int, int]]] = {
    "CV": {"shape": (-54, 0), "placement": (-62, 10)},
    "C": {"shape": (-54, 0), "placement": (-62, 10)},
    "V": {"shape": (-54, 0), "placement": (-46, 21)},
}

ARTICULATORS = ("shape", "placement")


@dataclass(frozen=True)
class Gesture:
    """One articulator's gesture for one key: integer ms of programme time."""
    onset: int
    target: int
    offset: int | None  # None: until the next key's onset (set by the sequence pass)


def hundredths(c: int, d: int) -> int:
    """c/100 * d rounded half away from zero, in integers."""
    p = c * d
    return (p + 50) // 100 if p >= 0 else -((-p + 50) // 100)


class PhasingModel:
    """A phasing model: key kind, A1 and D -> one gesture per articulator."""
    name = ""

    def gestures(self, kind: str, a1: int, d: int) -> dict[str, Gesture]:
        raise NotImplementedError


class Gibert2005(PhasingModel):
    name = "gibert2005"

    def gestures(self, kind: str, a1: int, d: int) -> dict[str, Gesture]:
        t = TABLE_II[kind]
        return {a: Gesture(a1 + t[a][0], a1 + t[a][1], a1 + t[a][2]) for a in ARTICULATORS}


class Attina(PhasingModel):
    name = "attina"

    def gestures(self, kind: str, a1: int, d: int) -> dict[str, Gesture]:
        t = ATTINA[kind]
        return {a: Gesture(a1 + hundredths(t[a][0], d), a1 + hundredths(t[a][1], d), None)
                for a in ARTICULATORS}


MODELS: dict[str, PhasingModel] = {m.name: m for m in (Gibert2005(), Attina())}
assert set(MODELS) == set(TIMINGS)


def model(name: str) -> PhasingModel:
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"unknown phasing model {name!r}; use one of {', '.join(MODELS)}") from None


def phase(keys: Sequence[Key], phonemes: Sequence[PhonemeTime], timing: str = DEFAULT_TIMING,
          rests: bool = True) -> list[KeyGesture]:
    """Gestures for ``keys`` given the times of their phonemes (see the module doc)."""
    m = model(timing)
    speech_keys = [k for k in keys if k.kind != "rest"]
    n_ph = sum(len(k.phonemes) for k in speech_keys)
    if n_ph != len(phonemes):
        raise ValueError(f"{len(speech_keys)} keys cover {n_ph} phonemes but {len(phonemes)} phoneme times were given")
    # one row per key: kind, a1, end, first phoneme, and its gestures
    rows: list[tuple[Key, int, int, int, dict[str, list[int | None]]]] = []
    i = 0
    for k in speech_keys:
        ps = phonemes[i:i + len(k.phonemes)]
        for sym, p in zip(k.phonemes, ps):
            if chart.normalize(p.symbol) != chart.normalize(sym):
                raise ValueError(f"phoneme {i} is {p.symbol!r} but key {k.code} covers {sym!r}")
        a1, end = int(ps[0].start_ms), int(ps[-1].end_ms)
        g = m.gestures(k.kind, a1, max(0, end - a1))
        rows.append((k, a1, end, i, {a: [g[a].onset, g[a].target, g[a].offset] for a in ARTICULATORS}))
        i += len(k.phonemes)

    for a in ARTICULATORS:
        # offsets "until the next onset" (Attina): take the model's next onset before any rule
        for j, (_, _, end, _, g) in enumerate(rows):
            if g[a][2] is None:
                nxt = rows[j + 1][4][a][0] if j + 1 < len(rows) else None
                g[a][2] = end if nxt is None or nxt - end > REST_MIN_GAP_MS else nxt
        prev = None
        for _, _, _, _, g in rows:
            on, tg, off = (max(0, v) for v in g[a])
            if prev is not None:
                tg = max(tg, prev[1] + MIN_TARGET_GAP_MS)  # rule 2
                on = max(on, prev[1])                      # rule 3
                prev[2] = min(prev[2], tg)                 # rule 4
            on = min(on, tg)
            off = max(off, tg)
            g[a][0], g[a][1], g[a][2] = on, tg, off
            prev = g[a]

    out: list[KeyGesture] = []
    for j, (k, _a1, _end, first, g) in enumerate(rows):
        out.append(KeyGesture(k.shape, k.placement, k.kind, list(k.phonemes), k.word, first,
                              phonemes[first].group if phonemes else k.group,
                              g["shape"][0], g["shape"][1], g["shape"][2],
                              g["placement"][0], g["placement"][1], g["placement"][2]))
        if not rests:
            continue
        nxt = rows[j + 1][4] if j + 1 < len(rows) else None
        if nxt is None or all(nxt[a][0] - g[a][2] >= REST_MIN_GAP_MS for a in ARTICULATORS):
            t = {a: (g[a][2], g[a][2] + REST_MOVE_MS,
                     nxt[a][0] if nxt is not None else g[a][2] + REST_MOVE_MS) for a in ARTICULATORS}
            grp = phonemes[rows[j + 1][3]].group if nxt is not None else out[-1].group
            out.append(KeyGesture(chart.REST, chart.REST, "rest", [], "", -1, grp,
                                  *t["shape"], *t["placement"]))
    return out


def check(gestures: Sequence[KeyGesture]) -> list[str]:
    """The sequence rules a list of gestures breaks (empty when it is sound)."""
    bad: list[str] = []
    for a in ARTICULATORS:
        prev = None
        for i, k in enumerate(gestures):
            on, tg, off = (getattr(k, f"{a}_{x}_ms") for x in ("onset", "target", "offset"))
            if on < 0 or not (on <= tg <= off):
                bad.append(f"key {i}: {a} times out of order ({on}, {tg}, {off})")
            if prev is not None:
                if tg < prev[1] + (MIN_TARGET_GAP_MS if k.kind != "rest" and prev[3] != "rest" else 0):
                    bad.append(f"key {i}: {a} target {tg} too close to the previous one ({prev[1]})")
                if on < prev[1]:
                    bad.append(f"key {i}: {a} leaves before the previous target ({on} < {prev[1]})")
                if prev[2] > tg:
                    bad.append(f"key {i - 1}: {a} still dominates after the next target ({prev[2]} > {tg})")
            prev = (on, tg, off, k.kind)
    return bad
