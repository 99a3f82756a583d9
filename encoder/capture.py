"""A human interpreter's motion capture as the programme's cuer: C3D in, the P track and the keys out.

    cap = read_capture("interpreter.c3d")                        # markers (T, 113, 3), rate, labels found
    track, fit = p_track(cap, models, fps=25, n_frames=900)      # the models' 29 parameters per picture frame
    keys, rec = recognize_keys(cap, models, recognizer)          # the paper's recognizer: shapes, placements, times
    check = compare(score.keys, keys)                            # against the subtitles' keys, where both exist

input:  a C3D file of a cuer (Vicon or any suite: markers in mm, at the capture's own rate), its
        markers named as cuecast names them (``hand:index_tip``, ``face:chin_l``), with a subject
        prefix (``Interpreter:index_tip``), or through a name map (TSV: recording name, cuecast
        name); the programme time its first frame is at;
output: the parameter track (frames, 29) at the P layer's rate: the hand and face models fitted to
        the visible markers of each picture frame (Levenberg-Marquardt, mislabelled markers rejected
        by their residual, a weak prior where few are seen); the keys recognized from the capture
        (``codec.cuer.recognize``: shape and placement probabilities per frame; a key where the
        hand holds still between two moves, its shape and placement the most probable there, its
        six times where its classes start and stop dominating the neighbouring keys'); and, where
        the subtitles give keys too, how far the two agree.

Markers the capture lacks altogether are named in a warning (the fit goes on with the others);
a capture without hand or without face markers is refused naming the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from codec.errors import InputError
from codec.score import KeyGesture

#: a key's hold: the hand's speed (reference finger tip in the head frame, plus the shape's
#: distances) has a local minimum this prominent (mm/s) between two moves
HOLD_PROMINENCE_MM_S = 100.0
#: two holds closer than this are one (ms)
MIN_KEY_GAP_MS = 60
#: a key's hold: the probability of its shape and of its placement there, at least
MIN_HOLD_PROBABILITY = 0.8
#: speed smoothing (ms, Gaussian sigma)
SPEED_SIGMA_MS = 8
#: a key of the subtitles and one of the capture are matched only within this (ms)
MATCH_WINDOW_MS = 1000


@dataclass
class Capture:
    path: str
    markers: np.ndarray                    # (T, 113, 3) mm, NaN where not seen, in cuecast's marker order
    rate_hz: int
    start_ms: int = 0                      # programme time of the first frame
    missing: list[str] = field(default_factory=list)      # cuecast markers the capture never has
    unknown: list[str] = field(default_factory=list)      # capture labels cuecast does not know
    truth: dict = field(default_factory=dict)             # evaluation only (a reference cuer's capture)
    given_keys: list = field(default_factory=list)        # evaluation only: the keys the reference cuer was given

    @property
    def duration_ms(self) -> int:
        return len(self.markers) * 1000 // self.rate_hz


def _cuecast_label(label: str, names: dict[str, str]) -> str | None:
    """A capture's label as cuecast's ("hand:x"/"face:x"), from "hand:x", "Subject:x" or "x"."""
    if label in names.values():
        return label
    bare = label.split(":")[-1].strip()
    return names.get(bare) or names.get(bare.lower())


def read_capture(path, name_map=None, start_ms: int = 0) -> Capture:
    """Read a cuer's C3D capture into cuecast's 113 markers (see the module's doc)."""
    from codec.cuer import c3d_io
    from codec.cuer.markers import FACE, HAND, MARKERS
    markers, labels, rate = c3d_io.read(path, name_map)
    names = {m.split(":", 1)[1]: m for m in MARKERS}
    mapped = [_cuecast_label(lab, names) for lab in labels]
    unknown = [lab for lab, m in zip(labels, mapped) if m is None]
    sel = c3d_io.select(markers, [m or f"?{i}" for i, m in enumerate(mapped)], MARKERS)
    seen = np.isfinite(sel).all(-1).any(0)
    missing = [m for m, s in zip(MARKERS, seen) if not s]
    if not seen[HAND].any() or not seen[FACE].any():
        part = "hand" if not seen[HAND].any() else "face"
        raise InputError(f"{path}: no {part} marker of the cuer is named as cuecast knows them "
                         f"({len(unknown)} labels unknown, e.g. {', '.join(unknown[:4])}); name them "
                         f"hand:<marker>/face:<marker> or give --capture-names with a name map")
    if rate < 20:
        raise InputError(f"{path}: captured at {rate} Hz; a cuer's hand needs at least 20 frames a second")
    cap = Capture(str(path), sel, int(rate), int(start_ms), missing, unknown)
    truth = _truth(path)
    if truth:
        cap.truth, cap.given_keys = truth
    return cap


def _truth(path):
    """The ground truth a reference cuer's capture keeps beside it (evaluation only), or None."""
    import pathlib
    p = pathlib.Path(path)
    if not (p.parent / (p.stem + ".truth.npz")).is_file():
        return None
    from codec.cuer import c3d_io
    r = c3d_io.read_recording(p)
    return r.truth, r.keys


# --- the P track ------------------------------------------------------------------------------

@dataclass
class FitReport:
    frames: int                  # picture frames fitted
    markers_used_share: float    # of the markers expected, those the fit used (seen and not rejected)
    rejected_share: float        # of the markers seen, those rejected as mislabelled
    outside_capture: int         # picture frames before or after the capture (held at its ends)


def p_track(cap: Capture, models, fps: int, n_frames: int) -> tuple[np.ndarray, FitReport]:
    """The models' parameters at each of ``n_frames`` picture frames (``fps``): the capture frame
    nearest each picture frame's time, fitted; frames outside the capture hold its first or last."""
    t_ms = np.arange(n_frames) * 1000.0 / fps - cap.start_ms
    idx = np.rint(t_ms * cap.rate_hz / 1000).astype(int)
    inside = (idx >= 0) & (idx < len(cap.markers))
    idx_c = np.clip(idx, 0, len(cap.markers) - 1)
    uniq, inv = np.unique(idx_c, return_inverse=True)
    obs = cap.markers[uniq].astype(float)
    params = models.fit(obs)
    seen = np.isfinite(obs).all(-1)
    pred = models.generate(params)
    err = np.linalg.norm(pred - np.where(seen[..., None], obs, 0.0), axis=-1)
    med = np.array([np.median(e[s]) if s.any() else 0.0 for e, s in zip(err, seen)])
    rejected = seen & (err > np.maximum(5.0, 5.0 * med[:, None]))          # the fit's own rejection rule
    rep = FitReport(len(uniq), float((seen & ~rejected).mean()), float(rejected.sum() / max(seen.sum(), 1)),
                    int((~inside).sum()))
    return params[inv].astype(np.float64), rep


# --- the keys ---------------------------------------------------------------------------------

def _speed(x: np.ndarray, rate: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter1d
    v = np.linalg.norm(np.gradient(x, axis=0), axis=-1) * rate
    return gaussian_filter1d(v, max(0.5, SPEED_SIGMA_MS * rate / 1000), mode="nearest")


def _dominance(prob: np.ndarray, cls: int, i: int, lo: int, hi: int, prev: int | None, nxt: int | None):
    """[start, end) around frame i where class ``cls`` dominates the previous key's class before i
    and the next key's after it (the paper's gesture extension), within [lo, hi)."""
    a = i
    while a > lo and (prev is None or prev == cls or prob[a - 1, cls] > prob[a - 1, prev]):
        a -= 1
    b = i + 1
    while b < hi and (nxt is None or nxt == cls or prob[b, cls] > prob[b, nxt]):
        b += 1
    return a, b


def recognize_keys(cap: Capture, models, recognizer, stride: int | None = None) -> list[KeyGesture]:
    """The keys the captured cuer makes, on the programme's clock (see the module's doc)."""
    from scipy.signal import find_peaks
    rate = cap.rate_hz
    stride = stride or max(1, round(rate / 60))
    ps, pp, tips, feats = recognizer.probabilities(cap.markers, models, stride, features=True)
    ref = np.where((ps[:, [1, 6]].sum(1) > 0.5)[:, None], tips[:, 0], tips[:, 1])
    speed = _speed(ref, rate) + _speed(feats, rate)
    holds, _ = find_peaks(-speed, prominence=HOLD_PROMINENCE_MM_S, distance=max(1, MIN_KEY_GAP_MS * rate // 1000))
    cls, sure = [], []
    for i in holds:
        sl = slice(max(0, i - 1), i + 2)
        a, b = ps[sl].mean(0), pp[sl].mean(0)
        cls.append((int(a.argmax()), int(b.argmax())))
        sure.append(min(a.max(), b.max()))
    # a key's hold is sure of both its shape and its placement; one where the hand has taken the rest
    # shape and not the rest placement (or the reverse) is on its way to or from rest, not a key
    ok = [k for k in range(len(holds)) if sure[k] >= MIN_HOLD_PROBABILITY and (cls[k][0] == 0) == (cls[k][1] == 0)]
    holds, cls = holds[ok], [cls[k] for k in ok]
    keep = [k for k in range(len(holds)) if k == 0 or cls[k] != cls[k - 1]]   # a hold held twice is one key
    holds, cls = holds[keep], [cls[k] for k in keep]
    ms = lambda f: int(round(f * 1000 / rate)) + cap.start_ms
    out = []
    for k, (i, (s, p)) in enumerate(zip(holds, cls)):
        lo = holds[k - 1] if k else 0
        hi = holds[k + 1] + 1 if k + 1 < len(holds) else len(ps)
        ps_prev = cls[k - 1][0] if k else None
        ps_next = cls[k + 1][0] if k + 1 < len(cls) else None
        pp_prev = cls[k - 1][1] if k else None
        pp_next = cls[k + 1][1] if k + 1 < len(cls) else None
        sa, sb = _dominance(ps, s, i, lo, hi, ps_prev, ps_next)
        pa, pb = _dominance(pp, p, i, lo, hi, pp_prev, pp_next)
        kind = "rest" if (s, p) == (0, 0) else "CV"
        out.append(KeyGesture(s, p, kind, [], "", -1, 0, ms(sa - 0.5), ms(i), ms(sb - 0.5),
                              ms(pa - 0.5), ms(i), ms(pb - 0.5)))
    return out


# --- the capture against the subtitles --------------------------------------------------------

@dataclass
class Agreement:
    """Keys of a reference (the subtitles', or a reference cuer's given keys) against the capture's."""
    reference_keys: int
    capture_keys: int
    matched: int
    shapes_equal: int
    placements_equal: int
    missed: int                  # reference keys with no capture key matched
    extra: int                   # capture keys with no reference key
    pairs: list = field(default_factory=list, repr=False)   # (reference index, capture index)

    @property
    def shape_share(self) -> float:
        return self.shapes_equal / max(1, self.matched)

    @property
    def placement_share(self) -> float:
        return self.placements_equal / max(1, self.matched)

    def to_json(self) -> dict:
        return {"reference_keys": self.reference_keys, "capture_keys": self.capture_keys, "matched": self.matched,
                "shapes_equal": self.shapes_equal, "placements_equal": self.placements_equal,
                "shape_share": round(self.shape_share, 4), "placement_share": round(self.placement_share, 4),
                "missed": self.missed, "extra": self.extra}


def speech_keys(keys, distinct: bool = True) -> list[KeyGesture]:
    """The keys that are gestures: no rest keys and (``distinct``) none that repeats the key before it
    (a hand that holds a key twice makes no movement to find the second by)."""
    out = []
    for k in keys:
        if k.kind == "rest":
            continue
        if distinct and out and (out[-1].shape, out[-1].placement) == (k.shape, k.placement):
            continue
        out.append(k)
    return out


def compare(reference, capture, window_ms: int = MATCH_WINDOW_MS) -> Agreement:
    """Align two key sequences (edit distance; keys more than ``window_ms`` apart never pair) and count."""
    a, b = speech_keys(reference), speech_keys(capture)
    ta = [k.placement_target_ms for k in a]
    tb = [k.placement_target_ms for k in b]
    n, m = len(a), len(b)
    INF = float("inf")
    cost = np.full((n + 1, m + 1), INF)
    move = np.zeros((n + 1, m + 1), np.int8)
    cost[0, :] = np.arange(m + 1)
    cost[:, 0] = np.arange(n + 1)
    move[0, 1:], move[1:, 0] = 2, 1
    j0 = 0
    for i in range(1, n + 1):
        while j0 < m and tb[j0] < ta[i - 1] - window_ms:
            j0 += 1
        for j in range(1, m + 1):
            best, mv = cost[i - 1, j] + 1, 1                          # reference key missed
            if cost[i, j - 1] + 1 < best:
                best, mv = cost[i, j - 1] + 1, 2                      # capture key extra
            if abs(ta[i - 1] - tb[j - 1]) <= window_ms:
                sub = 0.5 * (a[i - 1].shape != b[j - 1].shape) + 0.5 * (a[i - 1].placement != b[j - 1].placement) \
                    + 0.25 * abs(ta[i - 1] - tb[j - 1]) / window_ms          # of two alike, the nearer
                if cost[i - 1, j - 1] + sub <= best:
                    best, mv = cost[i - 1, j - 1] + sub, 3
            cost[i, j], move[i, j] = best, mv
    pairs = []
    i, j = n, m
    while i > 0 or j > 0:
        mv = move[i, j]
        if mv == 3:
            pairs.append((i - 1, j - 1))
            i, j = i - 1, j - 1
        elif mv == 1:
            i -= 1
        else:
            j -= 1
    pairs.reverse()
    se = sum(a[x].shape == b[y].shape for x, y in pairs)
    pe = sum(a[x].placement == b[y].placement for x, y in pairs)
    return Agreement(n, m, len(pairs), se, pe, n - len(pairs), m - len(pairs), pairs)


def merged_keys(subtitle_keys, capture_keys, window_ms: int = MATCH_WINDOW_MS) -> list[KeyGesture]:
    """The K layer's keys: the capture's, each matched one keeping what the subtitles know of it (its
    phonemes, word, kind and group, which the K layer predicts it from); the subtitles' keys the
    interpreter did not make are left out, the interpreter's own keys kept."""
    ref = speech_keys(subtitle_keys, distinct=False)
    cap = [k for k in capture_keys if k.kind != "rest"]
    ag = compare(ref, cap, window_ms)
    ref_d, cap_d = speech_keys(ref), speech_keys(cap)
    by_cap = {id(cap_d[y]): ref_d[x] for x, y in ag.pairs}
    out, group = [], 0
    for k in capture_keys:
        s = by_cap.get(id(k))
        if s is not None:
            group = s.group
            out.append(replace(k, kind=s.kind, phonemes=list(s.phonemes), word=s.word,
                               first_phoneme=s.first_phoneme, group=s.group))
        else:
            out.append(replace(k, group=group))
    return out


#: the phonemes a key recognized without subtitles is written with: the chart's first consonant of its
#: shape and first vowel of its placement (any of the shape's and placement's would give the same key)
KEY_CONSONANT = {1: "p", 2: "k", 3: "s", 4: "b", 5: "t", 6: "l", 7: "ɡ", 8: "j"}
KEY_VOWEL = {1: "a", 2: "i", 3: "ɛ", 4: "ɛ̃", 5: "œ̃"}
#: a CV key's target comes this long before its consonant's acoustic onset (Table II, CV: -24 ms)
CV_TARGET_BEFORE_MS = 24
CONSONANT_MS, MAX_VOWEL_MS = 60, 200
#: holds further apart than this are in two breath groups
GROUP_GAP_MS = 700


def score_of_keys(keys, duration_ms: int):
    """A score for keys recognized without subtitles: each key with the phonemes the chart makes it
    from and phoneme times its gesture times follow (the K layer codes keys as what the phonemes
    predict, and splits its windows by phonemes), breath groups split at rests and long holds."""
    from codec.score import PhonemeTime, Score
    out_keys, phonemes, group, last_t = [], [], 0, None
    for k in keys:
        if k.kind == "rest" or k.shape == 0 or k.placement == 0:
            if phonemes and out_keys and out_keys[-1].kind != "rest":
                group += 1
            out_keys.append(replace(k, kind="rest", group=group))
            last_t = None
            continue
        a1 = k.placement_target_ms + CV_TARGET_BEFORE_MS
        if last_t is not None and k.placement_target_ms - last_t > GROUP_GAP_MS:
            group += 1
        if phonemes:
            a1 = max(a1, phonemes[-1].start_ms + 20)
            if phonemes[-1].group == group:
                phonemes[-1] = replace(phonemes[-1], end_ms=min(phonemes[-1].end_ms, a1) if
                                       phonemes[-1].end_ms > a1 else phonemes[-1].end_ms)
        c, v = KEY_CONSONANT[k.shape], KEY_VOWEL[k.placement]
        first = len(phonemes)
        phonemes += [PhonemeTime(c, a1, a1 + CONSONANT_MS, group),
                     PhonemeTime(v, a1 + CONSONANT_MS, a1 + CONSONANT_MS + MAX_VOWEL_MS, group)]
        out_keys.append(replace(k, kind="CV", phonemes=[c, v], first_phoneme=first, group=group))
        last_t = k.placement_target_ms
    for i in range(len(phonemes) - 1):                 # a vowel ends where the next phoneme starts
        if phonemes[i + 1].group == phonemes[i].group and phonemes[i].end_ms > phonemes[i + 1].start_ms:
            phonemes[i] = replace(phonemes[i], end_ms=max(phonemes[i].start_ms + 10, phonemes[i + 1].start_ms))
    return Score(duration_ms=duration_ms, phonemes=phonemes, keys=out_keys)
