"""The synthesizer's front for the renderer: a gestural score (or a parameter track) -> the cuer per frame.

input: a ``codec.score.Score`` (keys with shape/placement onset, target and
       offset times; phonemes with times), or the 29-parameter track the P
       layer carried, and a frame time in ms;
output: per frame the models' 113 markers (50 hand, then 63 face) that
       ``Renderer.render_markers`` draws, and the eyelids' closure (``blink``).

One motion path: ``cuecast render --score``, the review page's preview and
``cuecast decode`` all draw ``ScoreDriver``: the parameters of the
synthesizer (``codec.synth``, dikey concatenation and anticipatory smoothing,
the encoder's own, through ``decoder.pipeline.cuer_track``), or of the P layer
that the encoder made with it, through the trained models
(``codec.cuer.models``). For the same score, reviewers and viewers see the
same cuer.

The module also keeps the poses of single keys for pictures of the chart
(``hand_points``, ``face_markers``, ``mouth_markers``: the reference
performer's shape targets, placement points and palm orientations), which the
contact sheet and the renderer's own checks draw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codec import chart
from codec.cuer import faceskel, handskel, shapes

#: fingertip used to point at the placement: handskel point name per shape
REF_TIP = {s: ("index" if chart.REFERENCE_FINGER[s] == 1 else "middle") for s in range(0, 9)}

#: where the reference fingertip's marker stands off the placement point (the performer's choice:
#: the finger touches the skin, its tip marker stands off it), codec head frame, mm
TOUCH_MM = np.array([6.0, 0.0, 0.0])


def orientation(placement: int) -> np.ndarray:
    """Palm frame at a placement (columns: fingers, thumb side, back of the hand), head frame.

    The reference performer's (``codec.cuer.shapes.orientation``), so that the
    preview holds the hand as the corpora and the models do.
    """
    return shapes.orientation(int(placement))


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
# a score -> the synthesizer's cuer, frame by frame

#: a 160 ms blink every 2.6 to 4.4 s (a fixed, irregular rhythm)
BLINK_PERIODS_MS = (2600, 4400, 3100, 3700)
BLINK_MS = 160


class ScoreDriver:
    """The cuer of a score: ``markers(times_ms) -> (n, 113, 3)``, ``draw(renderer, t_ms) -> RGBA``.

    The parameters are the synthesizer's for ``score`` at ``fps`` (what a
    decoder draws without a P layer), or ``params`` when given (the P
    layer's track at ``fps``); frame time t shows the parameter frame
    nearest t, as ``cuecast decode`` does."""

    def __init__(self, score=None, fps: int = 25, models=None, params=None, synthesizer=None,
                 n_frames: int | None = None):
        if models is None:
            from codec.cuer import models as cmodels
            models = cmodels.load()
        self.models = models
        self.fps = int(fps)
        self.score = score
        if params is None:
            import dataclasses
            from decoder.pipeline import cuer_track
            from codec.score import Score
            sc = score if score is not None else Score()
            # synthesized up to the hand's return to rest (the frames past a score's end hold the last)
            sc = dataclasses.replace(sc, duration_ms=max(sc.duration_ms, _ends(sc)))
            params = cuer_track(sc, self.fps, n_frames, models=models, synthesizer=synthesizer)
        self.params = np.asarray(params, float)

    def index(self, t_ms: int) -> int:
        return int(min(len(self.params) - 1, max(0, (int(t_ms) * self.fps + 500) // 1000)))

    def markers(self, times_ms) -> np.ndarray:
        """(n, 113, 3) markers at the given programme times (ms)."""
        from codec.cuer.fitting import single_thread
        idx = np.array([self.index(t) for t in times_ms], np.int64)
        with single_thread():
            return self.models.generate(self.params[idx])

    def draw(self, renderer, t_ms: int, **kw) -> np.ndarray:
        """RGBA of the cuer at t_ms (eyelids from ``blink``)."""
        return renderer.render_markers(self.markers([t_ms])[0], blink=self.blink(t_ms), **kw)

    def frames(self, renderer, times_ms, chunk: int = 100, stats: dict | None = None):
        """RGBA frames at the given times, the markers generated ``chunk`` frames at a time;
        ``stats`` counts "frames" and "render_s" (the drawing's wall time)."""
        import time
        times_ms = list(times_ms)
        for a in range(0, len(times_ms), chunk):
            part = times_ms[a:a + chunk]
            for t, m in zip(part, self.markers(part)):
                t0 = time.perf_counter()
                img = renderer().render_markers(m, blink=self.blink(t)) if callable(renderer) else \
                    renderer.render_markers(m, blink=self.blink(t))
                if stats is not None:
                    stats["render_s"] = stats.get("render_s", 0.0) + time.perf_counter() - t0
                    stats["frames"] = stats.get("frames", 0) + 1
                yield img

    @staticmethod
    def blink(t_ms: int) -> float:
        """Eyelid closure at t: a 160 ms blink every 2.6 to 4.4 s (a fixed, irregular rhythm)."""
        t = int(t_ms) % sum(BLINK_PERIODS_MS)
        start = 0
        for p in BLINK_PERIODS_MS:
            if t < start + p:
                s = (t - start - (p - BLINK_MS)) / BLINK_MS
                return float(np.sin(np.pi * s)) if 0.0 <= s <= 1.0 else 0.0
            start += p
        return 0.0

    @property
    def duration_ms(self) -> int:
        """The score's length with the hand's return to rest (or the track's length)."""
        track = len(self.params) * 1000 // self.fps
        return int(track) if self.score is None else _ends(self.score)


def _ends(score) -> int:
    ends = [score.duration_ms] + [k.placement_offset_ms + 600 for k in score.keys] + \
           [p.end_ms + 300 for p in score.phonemes]
    return int(max(ends))
