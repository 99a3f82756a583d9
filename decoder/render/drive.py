"""The renderer's own preview path: a gestural score straight to poses.

input: a ``codec.score.Score`` (keys with shape/placement onset, target and
       offset times; phonemes with times) and a frame time in ms;
output: per frame the 63 face markers and the hand's joint centres (codec
       frame, mm) that ``Renderer.render`` draws.

This is NOT the paper's synthesizer (dikey concatenation with anticipatory
smoothing, issue 7): it interpolates between key targets with minimum-jerk
transitions, the hand shape from ``shape_onset_ms`` to ``shape_target_ms``
and the hand's position from ``placement_onset_ms`` to
``placement_target_ms``; the lips go from viseme to viseme
(``faceskel.viseme``) through the phonemes' middles. It uses the reference
performer's shape targets (``codec.cuer.shapes``) and placement points
(``codec.cuer.faceskel.PLACEMENT_POINTS``). Use it to preview a score before
the models exist, and for the renderer's own checks (contact sheet,
legibility). Hand orientation at each placement (back of the hand toward the
viewer, fingers toward the face) is this module's choice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codec import chart
from codec.cuer import faceskel, handskel, shapes
from codec.cuer.geometry import minimum_jerk

#: fingertip used to point at the placement: handskel point name per shape
REF_TIP = {s: ("index" if chart.REFERENCE_FINGER[s] == 1 else "middle") for s in range(0, 9)}

#: where the reference fingertip's marker stands off the placement point (the performer's choice:
#: the finger touches the skin, its tip marker stands off it), codec head frame, mm
TOUCH_MM = np.array([6.0, 0.0, 0.0])


def orientation(placement: int) -> np.ndarray:
    """Palm frame at a placement (columns: fingers, thumb side, back of the hand), head frame.

    The reference performer's (``codec.cuer.performer._orient``), so that the
    preview holds the hand as the corpora and the models do.
    """
    from codec.cuer.performer import _orient
    return _orient(int(placement))


@dataclass(frozen=True)
class HandTarget:
    angles: np.ndarray     # (23,)
    rot: np.ndarray        # (3,3) palm frame in the head frame
    tip: np.ndarray        # (3,) where the reference fingertip goes


def hand_target(shape: int, placement: int, angles=None, head_pose=None) -> HandTarget:
    a = shapes.target(shape) if angles is None else np.asarray(angles, float)
    rot = orientation(placement)
    tip = faceskel.placement_point(placement) + TOUCH_MM
    if head_pose is not None:
        hp = np.asarray(head_pose, float)
        rot = hp[:3, :3] @ rot
        tip = hp[:3, :3] @ tip + hp[:3, 3]
    return HandTarget(a, rot, tip)


def hand_points(shape: int, placement: int, angles=None, head_pose=None, ref_shape: int | None = None) -> np.ndarray:
    """Joint centres of the hand holding `shape` at `placement` (codec frame, mm)."""
    t = hand_target(shape, placement, angles, head_pose)
    return place(t.angles, t.rot, t.tip, REF_TIP[shape if ref_shape is None else ref_shape])


def place(angles, rot, tip, tip_name) -> np.ndarray:
    """Pose the hand so that the tip marker of finger `tip_name` lands on `tip`, palm frame `rot`.

    tip_name may be a (finger_a, finger_b, w) blend while the reference finger changes.
    """
    fk = handskel.forward(angles)
    local, mk = fk["points"], fk["markers"]
    if isinstance(tip_name, tuple):
        fa, fb, w = tip_name
        anchor = (1 - w) * mk[handskel.tip_of(fa)] + w * mk[handskel.tip_of(fb)]
    else:
        anchor = mk[handskel.tip_of(tip_name)]
    trans = tip - rot @ anchor
    return local @ rot.T + trans


# --------------------------------------------------------------------------
# the face

_JAW_SIGN = None


def _jaw_sign() -> float:
    """+1 if faceskel's jaw_open lowers the chin as documented, -1 if it raises it.

    Work-around for a sign slip in the early faceskel (opening turned the chin
    up); remove once faceskel is fixed (the check then always gives +1).
    """
    global _JAW_SIGN
    if _JAW_SIGN is None:
        i = faceskel.MARKERS.index("chin_c")
        a0, a1 = faceskel.NEUTRAL.copy(), faceskel.NEUTRAL.copy()
        a0[0], a1[0] = 0.0, 0.2
        dz = faceskel.articulate(a1)[i, 2] - faceskel.articulate(a0)[i, 2]
        _JAW_SIGN = 1.0 if dz < 0 else -1.0
    return _JAW_SIGN


def face_markers(articulation, head_pose=None) -> np.ndarray:
    a = np.array(articulation, float)
    a[..., 0] *= _jaw_sign()
    return faceskel.forward(a, head_pose)


def viseme_articulation(symbol: str, prev: np.ndarray | None = None) -> np.ndarray:
    v = faceskel.viseme(chart.normalize(symbol))
    base = faceskel.NEUTRAL if prev is None else prev
    return np.array([base[i] if x is None else x for i, x in enumerate(v)], float)


def mouth_markers(symbol: str) -> np.ndarray:
    """Face markers holding the viseme of one phoneme (for the mouth picture)."""
    return face_markers(viseme_articulation(symbol))


# --------------------------------------------------------------------------
# a score -> tracks


class ScoreDriver:
    """Poses at any time of a score: ``frame(t_ms) -> (face_markers, hand_points)``."""

    def __init__(self, score, rest_ms: int = 400):
        self.score = score
        keys = [k for k in score.keys]
        self.keys = keys
        # face keyframes: one per phoneme at its middle, closed lips at the ends
        times, arts = [], []
        prev = faceskel.NEUTRAL.copy()
        for p in score.phonemes:
            a = viseme_articulation(p.symbol, prev)
            times.append((p.start_ms + p.end_ms) // 2)
            arts.append(a)
            prev = a
        if not times:
            times, arts = [0], [faceskel.NEUTRAL.copy()]
        self.f_times = np.array(times, np.int64)
        self.f_arts = np.array(arts)
        # hand keyframes: rest, then each key's target held from target to offset
        self.rest = hand_target(0, 0)
        self.targets = [hand_target(k.shape, k.placement) for k in keys]
        done = [max(k.shape_target_ms, k.placement_target_ms) for k in keys]
        self._done = np.maximum.accumulate(np.array(done, np.int64)) if done else np.zeros(0, np.int64)

    def _face(self, t: int) -> np.ndarray:
        ft, fa = self.f_times, self.f_arts
        if t <= ft[0]:
            w = minimum_jerk((t - (ft[0] - 200)) / 200.0)
            return face_markers(faceskel.NEUTRAL + w * (fa[0] - faceskel.NEUTRAL))
        if t >= ft[-1]:
            w = minimum_jerk((t - ft[-1]) / 200.0)
            return face_markers(fa[-1] + w * (faceskel.NEUTRAL - fa[-1]))
        i = int(np.searchsorted(ft, t, side="right")) - 1
        s = (t - ft[i]) / max(1, ft[i + 1] - ft[i])
        s = 0.5 - 0.5 * np.cos(np.pi * s)
        return face_markers(fa[i] + s * (fa[i + 1] - fa[i]))

    def _hand_state(self, t: int):
        """(angles, rot, tip, ref tip name) at t by interpolating between key targets."""
        cur_a, cur_r, cur_p, name = self.rest.angles, self.rest.rot, self.rest.tip, REF_TIP[0]
        # every key up to j has reached both its targets: the hand is at key j's, start there
        j = int(np.searchsorted(self._done, t, side="right")) - 1
        if j >= 0:
            tj = self.targets[j]
            cur_a, cur_r, cur_p, name = tj.angles, tj.rot, tj.tip, REF_TIP[self.keys[j].shape]
        for k, tgt in zip(self.keys[j + 1:], self.targets[j + 1:]):
            if t < k.shape_onset_ms and t < k.placement_onset_ms:
                break
            ws = minimum_jerk((t - k.shape_onset_ms) / max(1, k.shape_target_ms - k.shape_onset_ms))
            wp = minimum_jerk((t - k.placement_onset_ms) / max(1, k.placement_target_ms - k.placement_onset_ms))
            cur_a = cur_a + ws * (tgt.angles - cur_a)
            # the position moves the reference fingertip; its name switches halfway through the shape change
            cur_p = cur_p + wp * (tgt.tip - cur_p)
            cur_r = _slerp(cur_r, tgt.rot, wp)
            new = REF_TIP[k.shape]
            base = name if isinstance(name, str) else (name[1] if name[2] >= 0.5 else name[0])
            name = new if (ws >= 1 or new == base) else (base, new, float(ws))
        # back to rest after the last key
        if self.keys:
            end = max(k.placement_offset_ms for k in self.keys)
            w = minimum_jerk((t - end) / 400.0)
            if w > 0:
                cur_a = cur_a + w * (self.rest.angles - cur_a)
                cur_p = cur_p + w * (self.rest.tip - cur_p)
                cur_r = _slerp(cur_r, self.rest.rot, w)
        return cur_a, cur_r, cur_p, name

    def frame(self, t_ms: int) -> tuple[np.ndarray, np.ndarray]:
        a, r, p, name = self._hand_state(int(t_ms))
        return self._face(int(t_ms)), place(a, r, p, name)

    @staticmethod
    def blink(t_ms: int) -> float:
        """Eyelid closure at t: a 160 ms blink every 2.6 to 4.4 s (a fixed, irregular rhythm)."""
        period = (2600, 4400, 3100, 3700)
        t = int(t_ms) % sum(period)
        start = 0
        for p in period:
            if t < start + p:
                s = (t - start - (p - 160)) / 160.0
                return float(np.sin(np.pi * s)) if 0.0 <= s <= 1.0 else 0.0
            start += p
        return 0.0

    @property
    def duration_ms(self) -> int:
        ends = [self.score.duration_ms] + [k.placement_offset_ms + 600 for k in self.keys] + \
               [p.end_ms + 300 for p in self.score.phonemes]
        return int(max(ends))


def _slerp(r0: np.ndarray, r1: np.ndarray, w: float) -> np.ndarray:
    from codec.cuer.geometry import matrix_to_rotvec, rotvec_to_matrix
    d = matrix_to_rotvec(r0.T @ r1)
    return r0 @ rotvec_to_matrix(w * d)
