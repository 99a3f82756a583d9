"""The reference cuer performs French: phonemes in, hand and face motion out.

input:  the phonemes of a sentence (chart symbols; "|" between breath
        groups), a random generator, the frame rate;
output: a Performance: per frame (at 120 Hz) the 23 joint angles, the palm
        pose, the 7 facial articulations and the head pose, the clean 113
        markers (50 hand then 63 face), and what was *given* to the cuer: the
        phoneme times, the keys with the onset/target of each shape and
        placement gesture (after the cuer's own timing variability), the
        head's share of each approach.

Keys come from the chart rules (codec.keys) and their times from Table II
(codec.phasing, "gibert2005"); the cuer then departs from them by some tens
of milliseconds, as a person does. Between targets each articulator moves
along a minimum-jerk path whose half-way point is the gesture onset (where the
new key starts to dominate). The hand travels between placements relative to
the face, arching away from it; the head moves toward the hand for part of
each approach (about 7.7 % of the distance on average, as measured in the
paper) and drifts slowly. The face follows French viseme targets with
coarticulation (free lip rounding anticipates the next vowel).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from codec import chart
from codec.cuer import RATE_HZ, faceskel, handskel, shapes
from codec.cuer.geometry import matrix_to_rotvec, minimum_jerk, pose, rotvec_to_matrix
from codec.cuer.shapes import orientation as _orient
from codec.keys import keys_for_group, Word
from codec.phasing import phase
from codec.score import DEFAULT_TIMING, KeyGesture, PhonemeTime

HEAD_SHARE_MEAN = 0.077
TIMING_SD_MS = 22          # the cuer's departure from Table II, per gesture
PLACE_SD_MM = {0: 25.0, 1: 7.0, 2: 3.0, 3: 3.5, 4: 4.0, 5: 4.0}


@dataclass
class Performance:
    rate_hz: int
    angles: np.ndarray          # (T, 23)
    palm: np.ndarray            # (T, 4, 4) palm frame -> world
    articulation: np.ndarray    # (T, 7)
    head: np.ndarray            # (T, 4, 4) head frame -> world
    markers: np.ndarray         # (T, 113, 3) clean
    phonemes: list[PhonemeTime]
    keys: list[KeyGesture]
    head_share: list[float] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return len(self.angles)


def frame_times_ms(n: int, rate: int = RATE_HZ) -> np.ndarray:
    """Time of each frame in integer ms (frame i at round(i * 1000 / rate))."""
    return (np.arange(n) * 1000 + rate // 2) // rate


def _warped(t, T, M, V, H=None):
    """Values V[k] held around times T[k] (from H[0][k] to H[1][k]); between two holds a
    minimum-jerk move whose half-way point is M[k] (k >= 1), where key k starts to dominate."""
    t = np.asarray(t, float)
    arr, dep = (T, T) if H is None else (np.asarray(H[0], float), np.asarray(H[1], float))
    out = np.empty((len(t),) + V.shape[1:])
    # segment k: moving from V[k-1] (left at dep[k-1]) to V[k] (reached at arr[k])
    k = np.searchsorted(T, t, side="right")          # T[k-1] <= t < T[k]
    out[k == 0] = V[0]
    out[k == len(T)] = V[-1]
    mid = (k > 0) & (k < len(T))
    kk = k[mid]
    t0, t1, m = dep[kk - 1], arr[kk], M[kk]
    tt = t[mid]
    s = np.where(tt < m, 0.5 * (tt - t0) / np.maximum(m - t0, 1e-9), 0.5 + 0.5 * (tt - m) / np.maximum(t1 - m, 1e-9))
    s = minimum_jerk(np.clip(s, 0.0, 1.0))
    s = s.reshape(s.shape + (1,) * (V.ndim - 1))
    out[mid] = V[kk - 1] + s * (V[kk] - V[kk - 1])
    return out, k, s


def _holds(T, M, share: float = 0.35):
    """(start, end) of the hold centred on each target, within the moves on either side."""
    T, M = np.asarray(T, float), np.asarray(M, float)
    before = np.r_[np.inf, T[1:] - M[1:]]
    after = np.r_[M[1:] - T[:-1], np.inf]
    h = share * np.minimum(before, after)
    h[~np.isfinite(h)] = 60.0
    h = np.clip(h, 0.0, 120.0)
    return T - h, T + h


def _smooth_noise(rng, n, dims, rate, amp, fmin=0.1, fmax=0.6, n_sin=4):
    t = np.arange(n) / rate
    out = np.zeros((n, dims))
    for d in range(dims):
        f = rng.uniform(fmin, fmax, n_sin)
        ph = rng.uniform(0, 2 * np.pi, n_sin)
        a = rng.normal(0, 1, n_sin)
        out[:, d] = (a[None] * np.sin(2 * np.pi * f[None] * t[:, None] + ph[None])).sum(1) * amp / np.sqrt(n_sin)
    return out


def phoneme_times(groups: list[list[str]], rng, lead_ms: int = 900, tail_ms: int = 800,
                  pause_ms=(300, 550)) -> list[PhonemeTime]:
    """Durations drawn for cued speech (slower than conversation), integer ms."""
    rate = rng.uniform(0.85, 1.2)
    t = lead_ms
    out = []
    for g, group in enumerate(groups):
        if g:
            t += int(rng.integers(*pause_ms))
        for i, p in enumerate(group):
            v = chart.is_vowel(p)
            d = rng.normal(165, 38) if v else rng.normal(108, 24)
            if i == len(group) - 1:
                d *= 1.35            # final lengthening
            d = int(np.clip(d * rate, 50 if not v else 70, 320))
            out.append(PhonemeTime(p, t, t + d, g))
            t += d
    return out


def _gestures(groups, ptimes, rng) -> list[KeyGesture]:
    keys = []
    for g, group in enumerate(groups):
        keys += keys_for_group([Word("", tuple(group))], g)
    gs = phase(keys, ptimes, DEFAULT_TIMING, rests=True)
    first = min(k.shape_target_ms for k in gs)
    rest0 = KeyGesture(0, 0, "rest", [], "", -1, 0, 0, max(0, min(150, first - 400)), 0, 0,
                       max(0, min(150, first - 400)), 0)
    gs = [rest0] + gs
    # the cuer's own timing: a common shift for the key and independent jitter per gesture
    prev = {"shape": (0, 0), "placement": (0, 0)}
    for i, k in enumerate(gs):
        if i == 0:
            continue
        common = rng.normal(0, TIMING_SD_MS * 0.6)
        for a in ("shape", "placement"):
            on, tg, off = (getattr(k, f"{a}_{x}_ms") for x in ("onset", "target", "offset"))
            tg2 = tg + common + rng.normal(0, TIMING_SD_MS * 0.5)
            on2 = on + common + rng.normal(0, TIMING_SD_MS * 0.8)
            ptg = prev[a][1]
            tg2 = max(tg2, ptg + 60)
            span = tg2 - ptg
            on2 = float(np.clip(on2, ptg + 0.12 * span, tg2 - 0.12 * span))
            setattr(k, f"{a}_onset_ms", int(round(on2)))
            setattr(k, f"{a}_target_ms", int(round(tg2)))
            prev[a] = (int(round(on2)), int(round(tg2)))
    # shape and placement targets coincide in Table II; the hold centre is the placement's
    for i in range(len(gs) - 1):
        for a in ("shape", "placement"):
            setattr(gs[i], f"{a}_offset_ms", getattr(gs[i + 1], f"{a}_onset_ms"))
    last = gs[-1]
    for a in ("shape", "placement"):
        setattr(last, f"{a}_offset_ms", getattr(last, f"{a}_target_ms") + 300)
    return gs


def _viseme_track(ptimes, t_ms, rng, n):
    """Articulation per frame from viseme targets at phoneme centres, with coarticulation."""
    if not ptimes:
        return np.tile(faceskel.NEUTRAL, (n, 1))
    tg = []
    for i, p in enumerate(ptimes):
        v = list(faceskel.viseme(p.symbol))
        for d in range(7):
            if v[d] is None:            # free: take the next vowel's value (anticipation)
                nxt = next((faceskel.viseme(q.symbol)[d] for q in ptimes[i + 1:]
                            if chart.is_vowel(q.symbol) and faceskel.viseme(q.symbol)[d] is not None), None)
                v[d] = faceskel.NEUTRAL[d] if nxt is None else nxt
        tg.append(v)
    tg = np.array(tg, float)
    span = faceskel.LIMITS[:, 1] - faceskel.LIMITS[:, 0]
    tg = tg + rng.normal(0, 0.04, tg.shape) * span
    tg[:, 5] = np.array([faceskel.viseme(p.symbol)[5] for p in ptimes], float)  # closure is categorical
    centres = np.array([(p.start_ms + p.end_ms) / 2 for p in ptimes])
    times = np.concatenate([[centres[0] - 350], centres, [centres[-1] + 350]])
    vals = np.concatenate([faceskel.NEUTRAL[None], tg, faceskel.NEUTRAL[None]])
    from scipy.interpolate import PchipInterpolator
    art = PchipInterpolator(times, vals, axis=0, extrapolate=False)(t_ms)
    art = np.where(np.isnan(art), faceskel.NEUTRAL, art)
    from scipy.ndimage import gaussian_filter1d
    art = gaussian_filter1d(art, sigma=0.018 * RATE_HZ, axis=0, mode="nearest")
    return faceskel.clip(art)


def perform(groups: list[list[str]], rng: np.random.Generator, rate: int = RATE_HZ,
            ptimes: list[PhonemeTime] | None = None) -> Performance:
    """The reference cuer cueing and saying one sentence (breath groups of phonemes)."""
    groups = [[chart.normalize(p) for p in g] for g in groups if g]
    if ptimes is None:
        ptimes = phoneme_times(groups, rng)
    gs = _gestures(groups, ptimes, rng)
    end_ms = max(ptimes[-1].end_ms + 800, gs[-1].placement_target_ms + 400)
    n = int(end_ms * rate // 1000)
    t = frame_times_ms(n, rate).astype(float)

    nk = len(gs)
    shp = np.array([k.shape for k in gs])
    plc = np.array([k.placement for k in gs])
    ang_k = shapes.realize(shp, rng)
    # head drift (slow), and the head's approach to the hand at each target
    drift_r = _smooth_noise(rng, n, 3, rate, 0.03)
    drift_t = _smooth_noise(rng, n, 3, rate, 4.0)
    Tp = np.array([k.placement_target_ms for k in gs], float)
    Mp = np.array([k.placement_onset_ms for k in gs], float)
    Ts = np.array([k.shape_target_ms for k in gs], float)
    Ms = np.array([k.shape_onset_ms for k in gs], float)
    fi = np.clip(np.searchsorted(t, Tp), 0, n - 1)

    head_off = np.zeros((nk, 3))
    nod = np.zeros((nk, 3))
    palm_R = np.zeros((nk, 3, 3))
    palm_t = np.zeros((nk, 3))
    shares = []
    prev_tip = None
    for k in range(nk):
        p = plc[k]
        name = faceskel.PLACEMENT_BY_NUMBER[int(p)]
        pt = faceskel.PLACEMENT_POINTS[name] + rng.normal(0, PLACE_SD_MM[int(p)], 3)
        pt = pt + np.array([6.0, 0, 0])                 # the finger touches the skin, its tip marker stands off it
        if p == 1 and prev_tip is not None and rng.random() < 0.5:
            pass  # undershoot handled below, once the world position is known
        nod[k] = {0: (0, 0, 0), 1: (0, 0, 0.01), 2: (0, 0.01, 0), 3: (0, 0.03, 0), 4: (0.02, 0, 0),
                  5: (0, 0.05, 0)}[int(p)] + rng.normal(0, 0.01, 3)
        Rh = rotvec_to_matrix(drift_r[fi[k]] + nod[k])
        base_off = head_off[k - 1] if k else np.zeros(3)
        head_t = drift_t[fi[k]] + base_off
        world_pt = Rh @ pt + head_t
        share = 0.0
        if prev_tip is not None and p != 0 and plc[k - 1] != p:
            share = float(np.clip(rng.normal(HEAD_SHARE_MEAN, 0.045), 0.0, 0.3))
            head_off[k] = base_off + share * (prev_tip - world_pt)
            world_pt = world_pt + share * (prev_tip - world_pt)
        else:
            head_off[k] = base_off * (0.5 if p == 0 else 1.0)
            world_pt = Rh @ pt + drift_t[fi[k]] + head_off[k]
        if p == 1 and prev_tip is not None and rng.random() < 0.45:
            # side targets are short and often undershot
            world_pt = world_pt + rng.uniform(0.05, 0.3) * (prev_tip - world_pt)
        shares.append(share)
        noise = rotvec_to_matrix(rng.normal(0, 0.035, 3))   # the forearm ties orientation to position
        Rp = Rh @ _orient(int(p)) @ noise
        ref = "index" if chart.REFERENCE_FINGER[int(shp[k])] == 1 else "middle"
        tip_local = handskel.forward(ang_k[k])["markers"][handskel.tip_of(ref)]
        palm_R[k] = Rp
        palm_t[k] = world_pt - Rp @ tip_local
        prev_tip = world_pt

    Hs, Hp = _holds(Ts, Ms), _holds(Tp, Mp)
    ang, _, _ = _warped(t, Ts, Ms, ang_k, Hs)
    ang = ang + _smooth_noise(rng, n, 23, rate, 0.012, 1.0, 4.0)
    ang = handskel.clip(ang)
    pos, kseg, s = _warped(t, Tp, Mp, palm_t, Hp)
    # arch the path away from the face (toward the camera, +x) in proportion to the distance
    kk = np.clip(kseg, 1, nk - 1)
    dist = np.linalg.norm(palm_t[kk] - palm_t[kk - 1], axis=-1)
    ss = np.zeros(n)
    mid = (kseg > 0) & (kseg < nk)
    ss[mid] = s[:, 0] if s.ndim > 1 else s
    pos[:, 0] += np.where(mid, np.sin(np.pi * ss) * 0.25 * dist, 0.0)
    # interpolate rotations relative to the previous key (no wrap-around)
    rot = np.empty((n, 3, 3))
    Rk = palm_R
    for k in range(nk + 1):
        sel = kseg == k
        if not np.any(sel):
            continue
        if k == 0:
            rot[sel] = Rk[0]
        elif k == nk:
            rot[sel] = Rk[-1]
        else:
            d = matrix_to_rotvec(Rk[k - 1].T @ Rk[k])
            sk = ss[sel]
            rot[sel] = Rk[k - 1] @ rotvec_to_matrix(sk[:, None] * d)
    palm = pose(rot, pos)
    ho, _, _ = _warped(t, Tp, Mp, head_off, Hp)
    hn, _, _ = _warped(t, Tp, Mp, nod, Hp)
    head = pose(rotvec_to_matrix(drift_r + hn), drift_t + ho)

    art = _viseme_track(ptimes, t, rng, n)
    hand_m = handskel.forward(ang, palm)["markers"]
    face_m = faceskel.forward(art, head)
    markers = np.concatenate([hand_m, face_m], 1)
    return Performance(rate, ang, palm, art, head, markers, ptimes, gs, shares)


def perform_shapes(sequence, rng, rate: int = RATE_HZ, hold_ms=(120, 260), move_ms=(180, 320)) -> Performance:
    """Corpus 1: the hand alone going through a sequence of shapes in free space."""
    seq = np.asarray(sequence, int)
    nk = len(seq)
    T = np.zeros(nk)
    t0 = 300.0
    for i in range(nk):
        T[i] = t0
        t0 += rng.uniform(*hold_ms) + rng.uniform(*move_ms)
    M = np.concatenate([[0.0], (T[:-1] + T[1:]) / 2 + rng.normal(0, 15, nk - 1)])
    n = int((T[-1] + 400) * rate // 1000)
    t = frame_times_ms(n, rate).astype(float)
    ang_k = shapes.realize(seq, rng)
    ang, _, _ = _warped(t, T, M, ang_k)
    ang = handskel.clip(ang + _smooth_noise(rng, n, 23, rate, 0.012, 1.0, 4.0))
    rv = _smooth_noise(rng, n, 3, rate, 0.5, 0.05, 0.4) + matrix_to_rotvec(_orient(4))
    tr = _smooth_noise(rng, n, 3, rate, 60.0, 0.05, 0.3) + np.array([300.0, -120.0, -150.0])
    palm = pose(rotvec_to_matrix(rv), tr)
    hand_m = handskel.forward(ang, palm)["markers"]
    gs = [KeyGesture(int(s), 0, "shape", [], "", -1, 0, int(M[i]), int(T[i]), int(M[i + 1]) if i + 1 < nk else int(T[i]) + 300,
                     0, 0, 0) for i, s in enumerate(seq)]
    head = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    return Performance(rate, ang, palm, np.tile(faceskel.NEUTRAL, (n, 1)), head, hand_m, [], gs, [])


def perform_face(phonemes: list[str], rng, rate: int = RATE_HZ) -> Performance:
    """Corpus 2: the face alone saying an item (no cueing), with free head motion."""
    ph = [chart.normalize(p) for p in phonemes]
    ptimes = phoneme_times([ph], rng, lead_ms=400, tail_ms=400)
    end = ptimes[-1].end_ms + 450
    n = int(end * rate // 1000)
    t = frame_times_ms(n, rate).astype(float)
    art = _viseme_track(ptimes, t, rng, n)
    head = pose(rotvec_to_matrix(_smooth_noise(rng, n, 3, rate, 0.06)), _smooth_noise(rng, n, 3, rate, 6.0))
    face_m = faceskel.forward(art, head)
    return Performance(rate, np.zeros((n, 23)), np.broadcast_to(np.eye(4), (n, 4, 4)).copy(), art, head,
                       face_m, ptimes, [], [])


def key_pose(shape: int, placement: int, angles=None, head_pose=None):
    """The nominal target of a key: (joint angles (23,), palm pose (4, 4)) with the reference
    finger tip on the placement point, the head at `head_pose` (default: at rest)."""
    ang = shapes.target(shape) if angles is None else np.asarray(angles, float)
    h = np.eye(4) if head_pose is None else np.asarray(head_pose, float)
    name = faceskel.PLACEMENT_BY_NUMBER[int(placement)]
    pt = h[:3, :3] @ (faceskel.PLACEMENT_POINTS[name] + np.array([6.0, 0, 0])) + h[:3, 3]
    R = h[:3, :3] @ _orient(int(placement))
    ref = "index" if chart.REFERENCE_FINGER[int(shape)] == 1 else "middle"
    tip = handskel.forward(ang)["markers"][handskel.tip_of(ref)]
    return ang, pose(R, pt - R @ tip)
