"""What the picture shows: the hand's finger states as a viewer sees them, from the hand as drawn.

    seen = seen_shape(hand_points)             # or seen_shape_markers(markers (113, 3))
    seen.shape, seen.out, seen.spread           # the chart shape, the digits out (thumb .. little), the V

input:  the hand's joint centres (``handskel.POINTS`` order, mm, codec frame), as the
        models give them through ``hand.MarkerSkeleton``; the camera and the
        picture size of the renderer;
output: ``Seen``: which digits are out *in the picture* and the chart shape they make.

The hand is first posed the way the renderer draws it (``hand.hand_frame``:
the thumb laid against the palm where the models fold it, the fingertips at
the end of the drawn fingers), then its joints are projected by the camera
into the picture, and the chart is read there:

- a finger is out when its projection is straight (tip to knuckle at least
  ``STRAIGHT`` of the length along its phalanges) and reaches out of the
  hand (tip at least ``REACH`` times as far from the wrist as its middle
  joint is);
- the thumb is out when its tip stands away from the index's knuckle by at
  least ``THUMB_FAR`` palm lengths, its direction parts from the index's by
  ``THUMB_ANGLE_DEG``, and its tip is outside the palm's outline: a thumb
  extended straight toward the camera, along the index or behind the palm is
  not out, whatever the markers' distances say;
- the V of shape 8: the index and middle tips apart by ``SPREAD`` palm lengths.

The rules are the chart's (``codec.chart``: which fingers are out), as an
independent reader reads a picture (``bench/legibility_detect.py`` does the
same from mediapipe's landmarks); the thresholds are this module's own.
This is the synthesizer's judge in ``cuecast synth --json`` and the benches
(``shape_seen_accuracy``): the markers' seven distances (``codec.cuer.recognize``)
pass a thumb that the picture hides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .hand import FINGERS, hand_frame
from .scene import Camera

#: a finger is out: straight, and reaching out of the hand
STRAIGHT, REACH = 0.72, 1.18
#: the thumb is out: far from the index's knuckle (palm lengths), apart from the index (degrees)
THUMB_FAR, THUMB_ANGLE_DEG = 0.5, 22.0
#: the V of 8: index and middle tips apart (palm lengths)
SPREAD = 0.42

#: digits out (thumb, index, middle, ring, little; None: either) and the V (None: either), from the chart
SHAPES = {
    1: ((0, 1, 0, 0, 0), None), 2: ((0, 1, 1, 0, 0), 0), 3: ((None, 0, 1, 1, 1), None),
    4: ((0, 1, 1, 1, 1), None), 5: ((1, 1, 1, 1, 1), None), 6: ((1, 1, 0, 0, 0), None),
    7: ((1, 1, 1, 0, 0), None), 8: ((0, 1, 1, 0, 0), 1),
}


@dataclass(frozen=True)
class Seen:
    shape: int                     # the chart shape nearest what is seen (1-8)
    out: tuple[bool, ...]          # thumb, index, middle, ring, little
    spread: bool                   # index and middle apart (a V)
    exact: bool                    # the digits seen are exactly a chart shape's

    def to_json(self) -> dict:
        return {"shape": self.shape, "out": list(self.out), "spread": self.spread, "exact": self.exact}


def project(points: dict, camera: Camera, size: tuple[int, int]) -> dict:
    """Renderer-frame points -> picture pixels (x right, y down)."""
    view, proj, _ = camera.matrices(*size)
    m = proj.astype(float) @ view.astype(float)
    out = {}
    for k, p in points.items():
        c = m @ np.r_[np.asarray(p, float), 1.0]
        ndc = c[:3] / c[3]
        out[k] = np.array([(ndc[0] + 1) * 0.5 * size[0], (1 - ndc[1]) * 0.5 * size[1]])
    return out


def _inside(p, poly) -> bool:
    """Point in polygon (even-odd rule)."""
    x, y = p
    n, hit = len(poly), False
    for i in range(n):
        (x0, y0), (x1, y1) = poly[i], poly[(i + 1) % n]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            hit = not hit
    return hit


def _angle(a, b) -> float:
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-9))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def read(q: dict) -> Seen:
    """Digits out and the shape, from projected drawn joints (``project``)."""
    w = q["wrist"]
    palm = float(np.linalg.norm(q["middle_mcp"] - w)) + 1e-9
    out = []
    for f in FINGERS:
        chain = sum(float(np.linalg.norm(q[f"{f}_{b}"] - q[f"{f}_{a}"]))
                    for a, b in (("mcp", "pip"), ("pip", "dip"), ("dip", "tip"))) + 1e-9
        straight = float(np.linalg.norm(q[f"{f}_tip"] - q[f"{f}_mcp"])) / chain
        reach = float(np.linalg.norm(q[f"{f}_tip"] - w)) / (float(np.linalg.norm(q[f"{f}_pip"] - w)) + 1e-9)
        out.append(straight >= STRAIGHT and reach >= REACH)
    tip = q["thumb_tip"]
    far = float(np.linalg.norm(tip - q["index_mcp"])) / palm
    apart = _angle(tip - q["thumb_mcp"], q["index_mcp"] - w)
    # the palm's outline: wrist, the knuckles, a little beyond them
    c = np.mean([q[f"{f}_mcp"] for f in FINGERS] + [w], 0)
    outline = [c + 1.1 * (p - c) for p in (w, q["index_mcp"], q["middle_mcp"], q["ring_mcp"], q["little_mcp"])]
    thumb = far >= THUMB_FAR and apart >= THUMB_ANGLE_DEG and not _inside(tip, outline)
    spread = float(np.linalg.norm(q["index_tip"] - q["middle_tip"])) / palm >= SPREAD
    seen = (thumb, *out)
    best, cost = None, None
    for s, (tmpl, sp) in SHAPES.items():
        k = sum(1 for v, t in zip(seen, tmpl) if t is not None and bool(v) != bool(t))
        k += 0 if sp is None else (0.5 if bool(spread) != bool(sp) else 0)
        if cost is None or k < cost:
            best, cost = s, k
    return Seen(best, tuple(bool(v) for v in seen), bool(spread), cost == 0)


def seen_shape(hand_points, camera: Camera | None = None, size: tuple[int, int] = (360, 360)) -> Seen:
    """The shape the picture shows of a hand posed by its joint centres (codec frame, mm)."""
    drawn = hand_frame(hand_points).drawn
    return read(project(drawn, camera or Camera(), size))


_SKELETON = None


def seen_shape_markers(markers, camera: Camera | None = None, size: tuple[int, int] = (360, 360)) -> Seen:
    """The same from the models' 113 markers (or the hand's 50)."""
    global _SKELETON
    if _SKELETON is None:
        from .hand import MarkerSkeleton
        _SKELETON = MarkerSkeleton()
    m = np.asarray(markers, float)
    return seen_shape(_SKELETON(m[:50]), camera, size)
