"""Score -> parameter tracks: dikeys for the hand and head, diphones for the lips.

    Synthesizer(models, dictionary).synthesize(score, fps) -> Tracks

input:  a ``codec.score.Score`` (keys with shape and placement onset/target
        times; phonemes with times), an output frame rate (120 for analysis,
        25/30/50/60 for video);
output: ``Tracks``: (n, 29) parameters at frames i * 1000 / fps ms, in the
        order of ``codec.cuer.PARAM_SLICES`` (pmH 5, paH 12, pmF 5, paF 7),
        the units used (and which were replacements), and the markers
        through the models on demand.

Steps: the key sequence gets the rest key at both ends (the hand starts and
ends at rest); each successive pair of keys takes a dikey (select.py), each
successive pair of phonemes (with silences) a diphone; every unit is warped
(warp.py) so that its first and second targets fall on the score's previous
and current targets (hand shape on the shape times, hand and head motion on
the placement times; diphones: middle of a phoneme to the middle of the
next), stretched uniformly in between by default, or with its transition
middle pulled ``onset_weight`` of the way toward the score's onset; the
units are concatenated at the targets and, unless ``smooth=False``, smoothed
by the anticipatory procedure (smooth.py) and a short cross-fade at each
join. A key that neither of its two units realizes (both replacements)
takes a recorded target of that key from another dikey.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import chart
from ..cuer import N_PARAMS, PARAM_SLICES, RATE_HZ, handskel
from ..errors import InputError
from ..score import KeyGesture, Score
from . import dictionary as D
from .select import Selector
from .limit import Report, limit as kinematic_limit
from .smooth import anticipatory, jumps, path_progress, ramp
from . import targets as T
from .warp import anchors, monotone_map, resample_grid, spread_map, spread_weight

#: the hand leaves rest this long before the first key's onset, and rests this long after the end
LEAD_REST_MS = 350
TAIL_MS = 400
#: half-width of the cross-fade at every join (at most a quarter of either unit)
JOIN_FADE_MS = 40.0
SHAPE_COLS = np.r_[5:17]
MOTION_COLS = np.r_[0:5, 17:22]
FACE_COLS = np.r_[22:29]
#: the markers the hand's travel and the head carry (the back of the hand, the face): what the kinematic
#: limit watches when it smooths only them
TRAVEL_MARKERS = np.r_[np.asarray(handskel.BACK), 50:113]


@dataclass
class Tracks:
    fps: int
    params: np.ndarray                       # (n, 29) float64
    keys: list[KeyGesture] = field(default_factory=list)       # the key sequence synthesized (rests included)
    dikeys: list[tuple[str, str]] = field(default_factory=list)    # (wanted, used) codes per dikey
    diphones: list[tuple[str, str]] = field(default_factory=list)  # (wanted, used) per diphone
    #: per dikey: (score ms of its first placement target, of its second, the unit's own duration ms)
    dikey_spans: list[tuple[int, int, float]] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return len(self.params)

    @property
    def times_ms(self) -> np.ndarray:
        """Frame times rounded to the ms (frame i at i * 1000 / fps)."""
        return (np.arange(self.n_frames) * 1000 + self.fps // 2) // self.fps

    def part(self, name: str) -> np.ndarray:
        return self.params[:, PARAM_SLICES[name]]

    def markers(self, models) -> np.ndarray:
        """(n, 113, 3) markers: hand (50) then face (63), mm."""
        from ..cuer.fitting import single_thread
        with single_thread():
            return models.generate(self.params)

    @property
    def replacements(self) -> list[tuple[str, str]]:
        return [(w, u) for w, u in self.dikeys if w != u]


def key_sequence(score: Score) -> list[KeyGesture]:
    """The score's keys with a rest key before the first and after the last (if missing)."""
    ks = [k for k in score.keys]
    if not ks:
        return []
    out = list(ks)
    first = ks[0]
    if first.kind != "rest":
        on = min(first.shape_onset_ms, first.placement_onset_ms)
        t = max(0, on - LEAD_REST_MS)
        out.insert(0, KeyGesture(chart.REST, chart.REST, "rest", [], "", -1, first.group, 0, t, on, 0, t, on))
    last = out[-1]
    if last.kind != "rest":
        t0 = max(last.shape_offset_ms, last.placement_offset_ms, last.placement_target_ms + 100)
        out.append(KeyGesture(chart.REST, chart.REST, "rest", [], "", -1, last.group,
                              last.shape_offset_ms, t0 + 200, t0 + 400, last.placement_offset_ms, t0 + 200, t0 + 400))
    return out


class Synthesizer:
    """Settings in the constructor, data to the method (see the module doc)."""

    def __init__(self, models=None, dictionary: D.Dictionary | None = None, ramp: str = "path",
                 onset_weight: float = 0.0, spread: bool = True, limit: bool = True, hold: bool = True):
        if dictionary is None:
            dictionary = D.load()
        D.check_models(dictionary, models)
        self.models = models
        self.d = dictionary
        self.sel = Selector(dictionary)
        self.ramp = ramp
        self.onset_weight = float(onset_weight)
        self.spread = bool(spread)
        self.limit = bool(limit)
        self.hold = bool(hold)
        self.last_limit: Report | None = None

    def synthesize(self, score: Score, fps: int = 120, smooth: bool = True, end_ms: int | None = None,
                   picture_fps: int | None = None) -> Tracks:
        """The cuer's tracks at ``fps``; the shapes and lips held over the picture a viewer sees at each
        target (``targets.on_picture``) when the track is drawn at ``picture_fps`` (default: ``fps``
        when it is below the analysis rate, i.e. a picture rate; the tracks then depend on it)."""
        if not isinstance(fps, (int, np.integer)) or fps <= 0 or fps > 1000:
            raise InputError(f"frame rate {fps!r}: give a whole number of frames per second (25, 30, 50, 60, 120)")
        keys = key_sequence(score)
        last_ph = score.phonemes[-1].end_ms if score.phonemes else 0
        if end_ms is None:
            end_ms = max([score.duration_ms, last_ph + TAIL_MS] + [k.placement_target_ms + TAIL_MS for k in keys[-1:]]
                         + [k.shape_target_ms + TAIL_MS for k in keys[-1:]])
        n = int(end_ms) * int(fps) // 1000 + 1
        t = np.arange(n, dtype=float) * (1000.0 / fps)
        limits = self._limits() if smooth else None
        if (limits is not None or (smooth and self.hold)) and fps != RATE_HZ:
            # the kinematic limit and the held targets are made at the analysis rate; other rates read
            # that motion (so every frame rate shows the same)
            ref = self.synthesize(score, RATE_HZ, smooth, end_ms, picture_fps=picture_fps or (int(fps) if fps < RATE_HZ else None))
            params = resample_grid(ref.params, t, 1000.0 / RATE_HZ)
            return Tracks(int(fps), params, ref.keys, ref.dikeys, ref.diphones, ref.dikey_spans)
        params = np.zeros((n, N_PARAMS))
        dk_log: list[tuple[str, str]] = []
        spans: list[tuple[int, int, float]] = []
        if len(keys) >= 2:
            wanted = [((a.shape, a.placement), (b.shape, b.placement)) for a, b in zip(keys, keys[1:])]
            durs = [max(1, b.placement_target_ms - a.placement_target_ms) for a, b in zip(keys, keys[1:])]
            choices = self.sel.dikeys(wanted, durs)
            units = [self.d.dikeys[c.unit] for c in choices]
            spans = [(int(a.placement_target_ms), int(b.placement_target_ms), float(u.duration_ms))
                     for a, b, u in zip(keys, keys[1:], units)]
            dk_log = [(D.key_code(*c.wanted[0]) + "-" + D.key_code(*c.wanted[1]),
                       D.key_code(*c.used[0]) + "-" + D.key_code(*c.used[1])) for c in choices]
            for cols, which in ((SHAPE_COLS, "shape"), (MOTION_COLS, "placement")):
                tg = [float(getattr(k, f"{which}_target_ms")) for k in keys]
                on = [float(getattr(k, f"{which}_onset_ms")) for k in keys]
                segs = [(u.take, u.shape_ms if which == "shape" else u.place_ms, (tg[i], on[i + 1], tg[i + 1]),
                         c.used[0] == c.wanted[0], c.used[1] == c.wanted[1]) for i, (u, c) in enumerate(zip(units, choices))]
                # a key that neither of its units realizes: its recorded realization from another dikey
                targets = []
                for i in range(1, len(units)):
                    if segs[i][3] or segs[i - 1][4]:
                        targets.append(None)
                        continue
                    r = self._realization(choices[i].wanted[0], which)
                    targets.append(None if r is None else resample_grid(self.d.takes[r[0]].params[:, cols], np.array([r[1]]))[0])
                params[:, cols] = self._concatenate(segs, cols, t, smooth, targets, spread=self.spread)
            if smooth and self.hold:
                params[:, SHAPE_COLS] = self._hold_shapes(params[:, SHAPE_COLS], t, keys, picture_fps)
        else:                       # no keys: the hand and head hold the rest position
            params[:, np.r_[0:22]] = self.d.placement_rest_row()[np.r_[0:22]]
        params[:, FACE_COLS], dp_log = self._face(score, t, float(end_ms), smooth, picture_fps)
        if limits is not None:
            from ..cuer.fitting import single_thread
            rep = Report()
            # the hand's travel and the head give way, never the hand shape or the lips: where the tempo
            # does not allow both the placement and the shape, the shape wins (the lips cannot give it)
            cols, watch = (MOTION_COLS, TRAVEL_MARKERS) if self.hold else (None, None)
            with single_thread():
                params = kinematic_limit(params, RATE_HZ, self.models.generate, limits[0], limits[1], report=rep,
                                         cols=cols, watch=watch)
            self.last_limit = rep
        return Tracks(int(fps), params, keys, dk_log, dp_log, spans)

    def _face(self, score: Score, t: np.ndarray, end_ms: float, smooth: bool, picture_fps: int | None):
        """The face's columns at times ``t``: diphones between phoneme middles (the lips held with
        ``hold``), and the diphones wanted and used."""
        ph = [(chart.normalize(p.symbol), p.start_ms, p.end_ms, p.group) for p in score.phonemes]
        if not ph:
            return self.d.neutral_face(), []
        cs = D.phone_centres(ph, end_ms)
        wanted = [(a[0], b[0]) for a, b in zip(cs, cs[1:])]
        durs = [max(1.0, b[2] - a[2]) for a, b in zip(cs, cs[1:])]
        choices = self.sel.diphones(wanted, durs)
        segs = []
        for (a, b), c in zip(zip(cs, cs[1:]), choices):
            u = self.d.diphones[c.unit]
            segs.append((u.take, u.times_ms, (a[2], (a[3] + b[1]) / 2, b[2]), c.used[0] == c.wanted[0],
                         c.used[1] == c.wanted[1]))
        face = self._concatenate(segs, FACE_COLS, t, smooth)
        if smooth and self.hold:
            face = self._hold_lips(face, t, ph, picture_fps)
        return face, [(f"{c.wanted[0]}{c.wanted[1]}", f"{c.used[0]}{c.used[1]}") for c in choices]

    def _hold_shapes(self, x: np.ndarray, t: np.ndarray, keys, picture_fps: int | None = None) -> np.ndarray:
        """Every key's shape fully formed (the recordings' mean) and held at its shape target (and on
        the picture shown at it, with ``picture_fps``)."""
        st = self.d.shape_targets()
        ks = [k for k in keys if k.shape in st]
        c, w = T.on_picture([float(k.shape_target_ms) for k in ks], T.SHAPE_HOLD_MS, picture_fps)
        return T.hold(x, t, c, T.half_widths(c, w), [st[k.shape] for k in ks])

    def _hold_lips(self, x: np.ndarray, t: np.ndarray, ph, picture_fps: int | None = None) -> np.ndarray:
        """The lips shut on [p b m] over the middle of the consonant, rounded at the middle of [u o y]
        (the recordings' mean face at those phonemes' middles)."""
        pt = self.d.phone_targets()
        c, want, tg = [], [], []
        for sym, a, b, _ in ph:
            if sym in T.LIP_SHUT and sym in pt:
                w = min(T.LIP_HOLD_MS, T.LIP_SHARE * (b - a))
            elif sym in T.LIP_ROUND and sym in pt:
                w = min(T.LIP_HOLD_MS, T.ROUND_SHARE * (b - a))
            else:
                continue
            c.append((a + b) / 2.0)
            want.append(w)
            tg.append(pt[sym])
        if not c:
            return x
        c, want = T.on_picture(c, want, picture_fps)
        return T.hold(x, t, c, T.half_widths(c, want), tg)

    def _limits(self) -> tuple[float, float] | None:
        """(speed, acceleration) the markers must stay within, or None (no models, no corpus figures,
        or the limit switched off)."""
        if not self.limit or self.models is None:
            return None
        sp, ac = self.d.meta.get("corpus_speed_p999_mm_s"), self.d.meta.get("corpus_accel_p999_mm_s2")
        if not sp or not ac:
            return None
        return float(sp), float(ac)

    def _realization(self, key, which: str):
        """(take, ms) of a recorded target of `key`: the start of the first dikey leaving it, else the
        end of the first one reaching it; None if the dictionary never has it."""
        key = tuple(key)
        for (a, _b), idx in sorted(self.d.by_keys.items()):
            if a == key:
                u = self.d.dikeys[idx[0]]
                return u.take, (u.shape_ms if which == "shape" else u.place_ms)[0]
        for (_a, b), idx in sorted(self.d.by_keys.items()):
            if b == key:
                u = self.d.dikeys[idx[0]]
                return u.take, (u.shape_ms if which == "shape" else u.place_ms)[2]
        return None

    def _concatenate(self, segs, cols, t, smooth: bool, targets=None, spread: bool = False) -> np.ndarray:
        """Warp each unit onto its score span, put them end to end at the targets, smooth the joins.

        Smoothing is the anticipatory correction (smooth.py), then a short cross-fade of
        JOIN_FADE_MS on either side of every join between the two units, each read on past its
        end in its own take: the join value is kept, the speed no longer jumps there."""
        k = len(segs)
        bounds = np.array([s[2][0] for s in segs] + [segs[-1][2][2]], float)
        # keep the score's spans increasing (targets at the same ms: one ms apart)
        for i in range(1, len(bounds)):
            bounds[i] = max(bounds[i], bounds[i - 1] + 1.0)
        seg = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, k - 1)
        prog = np.clip((t - bounds[seg]) / (bounds[seg + 1] - bounds[seg]), 0.0, 1.0)
        out = np.empty((len(t), len(cols)))
        starts = np.empty((k, len(cols)))
        ends = np.empty((k, len(cols)))
        warps = []
        sd = self.d.param_sd[cols]
        for i, (take, u_ms, s_ms, _, _) in enumerate(segs):
            tk = self.d.takes[take].params[:, cols]
            ua, sa = anchors(u_ms, (bounds[i], s_ms[1], bounds[i + 1]), self.onset_weight)
            beta = spread_weight(ua[-1] - ua[0], sa[-1] - sa[0]) if spread else 0.0
            g, g0, g1 = spread_map(tk, ua[0], ua[-1], sd, beta)
            sel = np.arange(np.searchsorted(seg, i, "left"), np.searchsorted(seg, i, "right"))
            rd = resample_grid(tk, np.concatenate([g(monotone_map(ua, sa, t[sel])) if len(sel) else np.zeros(0),
                                                   [ua[0], ua[-1]]]))
            out[sel] = rd[:-2]
            starts[i], ends[i] = rd[-2], rd[-1]
            warps.append((tk, ua, sa, g0, g1))
        if not smooth:
            return out
        ej, sj = jumps(starts, ends, [s[3] for s in segs], [s[4] for s in segs], targets)
        if self.ramp == "path":
            sd = self.d.param_sd[cols]
            prog = path_progress(out, seg, prog, starts, ends, sd)
            out = anticipatory(out, seg, prog, ej, sj, "linear")
        else:
            out = anticipatory(out, seg, prog, ej, sj, self.ramp)
        for i in range(1, k):
            b = bounds[i]
            w = min(JOIN_FADE_MS, 0.25 * (b - bounds[i - 1]), 0.25 * (bounds[i + 1] - b))
            if w < 1.0:
                continue
            lo, hi = np.searchsorted(t, b - w, side="right"), np.searchsorted(t, b + w, side="left")
            if hi <= lo:
                continue
            tt = t[lo:hi]
            tp, up, sp, _, gp = warps[i - 1]
            tn, un, sn, gn, _ = warps[i]
            slope_p = gp * (up[-1] - up[-2]) / (sp[-1] - sp[-2])
            slope_n = gn * (un[1] - un[0]) / (sn[1] - sn[0])
            before = tt < b
            prev = out[lo:hi].copy()
            nxt = out[lo:hi].copy()
            after = ~before
            if np.any(after):          # the previous unit read on past its end, fully corrected
                prev[after] = resample_grid(tp, up[-1] + (tt[after] - b) * slope_p) + ej[i - 1]
            if np.any(before):         # the next unit read from before its start, with its start correction
                nxt[before] = resample_grid(tn, un[0] + (tt[before] - b) * slope_n) + sj[i]
            c = ramp((tt - (b - w)) / (2.0 * w), "smooth")[:, None]
            out[lo:hi] = (1.0 - c) * prev + c * nxt
        return out
