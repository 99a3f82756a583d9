"""Unit selection: which dikey for each pair of keys, which diphone for each pair of phonemes.

input:  the wanted sequence (key pairs with the score's durations between
        targets; phoneme pairs with their durations), the dictionary;
output: one unit per pair, and what was replaced.

Replacement (the paper, §V A): when the dictionary has no dikey for a key
pair, the second key's placement is replaced by the closest placement that
has one (closest as recorded: the mean hand motion at the targets). Where
that is not enough, the first key's placement too (at ten times the price), and
as a last resort the shapes. Diphones missing from the dictionary take the
nearest pair of phonemes by articulatory class (same lip/jaw gesture first).

Among the units of the chosen pair, Hunt & Black (1996): a target cost (the
log ratio of the unit's duration to the wanted one) and a join cost (the
distance between the end of one unit and the start of the next, in
parameter standard deviations), minimised over the whole sequence by
Viterbi. Ties go to the lower unit index: the choice is the same everywhere.
A unit whose own track is jerky (its largest second difference between 25 ms
samples, in parameter s.d.: a fit glitch the cleaning left) pays extra.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import chart
from .dictionary import FACE, SILENCE, Dictionary, sample_row

#: units considered per position, best by target cost
BEAM = 12
DURATION_WEIGHT = 12.0
JOIN_WEIGHT = 1.0
#: prices of replacing a key's parts (placement distances are added in parameter s.d.)
FIRST_PLACEMENT_FACTOR = 10.0
SHAPE_PRICE = (60.0, 120.0)            # first shape, second shape
HAND_COLS = np.r_[0:22]                # hand motion, hand shape, head motion
#: price of a jerky unit (a fit glitch left in the recording): per s.d. of its largest second
#: difference beyond ROUGH_FREE (Dictionary.dikey_roughness)
ROUGH_WEIGHT = 2.0
ROUGH_FREE = 1.0
#: price of targets the recorded cuer only passed through (Dictionary.dikey_motion_at_targets)
HOLD_WEIGHT = 25.0

#: articulatory classes for diphone replacement (lips and jaw alike within a class)
PHONE_CLASSES = (
    ("p", "b", "m"), ("f", "v"), ("t", "d", "n", "l"), ("s", "z"), ("ʃ", "ʒ"), ("k", "ɡ", "ʁ", "ŋ"),
    ("ɲ", "j"), ("w", "ɥ"), ("i", "e", "ɛ"), ("y", "ø", "œ", "ə"), ("u", "o", "ɔ"), ("a",), ("ɑ̃", "ɔ̃"),
    ("ɛ̃", "œ̃"), (SILENCE,),
)
_CLASS = {p: i for i, c in enumerate(PHONE_CLASSES) for p in c}


@dataclass(frozen=True)
class Choice:
    unit: int                 # index into Dictionary.dikeys or .diphones
    wanted: tuple
    used: tuple

    @property
    def replaced(self) -> bool:
        return self.wanted != self.used


def _phone_cost(a: str, b: str) -> float:
    if a == b:
        return 0.0
    if _CLASS.get(a) == _CLASS.get(b):
        return 1.0
    if a == SILENCE or b == SILENCE:
        return 8.0
    return 3.0 if chart.is_vowel(a) == chart.is_vowel(b) else 8.0


class Selector:
    def __init__(self, dictionary: Dictionary):
        self.d = dictionary
        self._pair_cache: dict = {}
        self._phone_cache: dict = {}
        self._ends: dict[str, dict] = {"dikey": {}, "diphone": {}}      # unit -> (start row, end row)

    # --- which pair --------------------------------------------------------
    def key_pair(self, first: tuple[int, int], second: tuple[int, int]) -> tuple[tuple[int, int], tuple[int, int]]:
        """The key pair to take units from for the wanted (shape, placement) pair."""
        want = (tuple(first), tuple(second))
        if want in self.d.by_keys:
            return want
        if want in self._pair_cache:
            return self._pair_cache[want]
        d = self.d
        best, best_cost = None, math.inf
        for pair in sorted(d.by_keys):
            (s1, p1), (s2, p2) = pair
            c = d.placement_distance(second[1], p2) + FIRST_PLACEMENT_FACTOR * d.placement_distance(first[1], p1)
            c += SHAPE_PRICE[0] * (s1 != first[0]) + SHAPE_PRICE[1] * (s2 != second[0])
            if c < best_cost:
                best, best_cost = pair, c
        if best is None:
            from ..errors import ModelError
            raise ModelError("the synthesis dictionary has no dikeys; rebuild it with `cuecast synth build`")
        self._pair_cache[want] = best
        return best

    def phone_pair(self, a: str, b: str) -> tuple[str, str]:
        want = (a, b)
        if want in self.d.by_phones:
            return want
        if want in self._phone_cache:
            return self._phone_cache[want]
        best, best_cost = None, math.inf
        for pair in sorted(self.d.by_phones):
            c = _phone_cost(a, pair[0]) + _phone_cost(b, pair[1])
            c -= 1e-3 * min(len(self.d.by_phones[pair]), 100) / 100      # prefer the better-covered pair
            if c < best_cost:
                best, best_cost = pair, c
        if best is None:
            from ..errors import ModelError
            raise ModelError("the synthesis dictionary has no diphones; rebuild it with `cuecast synth build`")
        self._phone_cache[want] = best
        return best

    # --- which unit --------------------------------------------------------
    def dikeys(self, wanted: list[tuple[tuple[int, int], tuple[int, int]]], durations_ms: list[float]) -> list[Choice]:
        d = self.d
        pairs = [self.key_pair(a, b) for a, b in wanted]
        cands = [d.by_keys[p] for p in pairs]
        units = d.dikeys

        def ends(i):
            u = units[i]
            tk = d.takes[u.take].params
            return sample_row(tk, u.place_ms[0])[HAND_COLS], sample_row(tk, u.place_ms[2])[HAND_COLS]

        rough = d.dikey_roughness()
        hold = d.dikey_motion_at_targets()
        extra = [[ROUGH_WEIGHT * max(0.0, float(rough[i]) - ROUGH_FREE) + HOLD_WEIGHT * float(hold[i]) for i in c]
                 for c in cands]
        path = self._viterbi(cands, [[units[i].duration_ms for i in c] for c in cands], durations_ms, ends,
                             d.param_sd[HAND_COLS], extra, self._ends["dikey"])
        return [Choice(u, w, p) for u, w, p in zip(path, wanted, pairs)]

    def diphones(self, wanted: list[tuple[str, str]], durations_ms: list[float]) -> list[Choice]:
        d = self.d
        pairs = [self.phone_pair(a, b) for a, b in wanted]
        cands = [d.by_phones[p] for p in pairs]
        units = d.diphones

        def ends(i):
            u = units[i]
            tk = d.takes[u.take].params
            return sample_row(tk, u.times_ms[0])[FACE], sample_row(tk, u.times_ms[2])[FACE]

        path = self._viterbi(cands, [[units[i].duration_ms for i in c] for c in cands], durations_ms, ends,
                             d.param_sd[FACE], None, self._ends["diphone"])
        return [Choice(u, w, p) for u, w, p in zip(path, wanted, pairs)]

    def _viterbi(self, cands, unit_durs, want_durs, ends, sd, extra=None, cache=None) -> list[int]:
        beams = []
        for n, (c, ud, wd) in enumerate(zip(cands, unit_durs, want_durs)):
            wd = max(float(wd), 1.0)
            tc = [DURATION_WEIGHT * abs(math.log(max(u, 1.0) / wd)) for u in ud]
            if extra is not None:
                tc = [a + b for a, b in zip(tc, extra[n])]
            order = sorted(range(len(c)), key=lambda j: (tc[j], c[j]))[:BEAM]
            beams.append([(c[j], tc[j]) for j in order])
        if not beams:
            return []
        cache = {} if cache is None else cache       # unit -> (start, end): kept for the selector's life

        def e(i):
            if i not in cache:
                cache[i] = ends(i)
            return cache[i]

        cost = np.array([tc for _, tc in beams[0]])
        back: list[np.ndarray] = []
        prev_end = np.stack([e(v)[1] for v, _ in beams[0]])
        for t in range(1, len(beams)):
            starts = np.stack([e(u)[0] for u, _ in beams[t]])
            diff = (prev_end[None, :, :] - starts[:, None, :]) / sd          # (new, old, d)
            join = np.sqrt(np.sum(diff * diff, -1) / len(sd))
            total = cost[None, :] + JOIN_WEIGHT * join
            arg = np.argmin(total, 1)                                         # first minimum: lowest index
            cost = total[np.arange(len(arg)), arg] + np.array([tc for _, tc in beams[t]])
            back.append(arg)
            prev_end = np.stack([e(u)[1] for u, _ in beams[t]])
        cost = cost.tolist()
        j = min(range(len(cost)), key=lambda k: (cost[k], k))
        path = [j]
        for bk in reversed(back):
            j = int(bk[j])
            path.append(j)
        path.reverse()
        return [beams[t][j][0] for t, j in enumerate(path)]
