"""The hand rig: joint centres in, capsules and a palm slab out.

input: the joint centres of ``codec.cuer.handskel`` (``POINTS`` order, mm,
       codec frame), as ``handskel.forward(...)["points"]`` gives them;
output: ``HandFrame``: one row per capsule (start, end, radii, the back-of-hand
       direction, material) and the palm's 4x4 affine, in the renderer's frame,
       plus the arm (forearm, sleeve, upper arm) up to the right shoulder.

Radii are an adult woman's (middle finger ~16 mm wide at the knuckle). The
distal capsule is shortened so that its rounded end is the fingertip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codec.cuer import handskel

from .face import to_render

P = {n: i for i, n in enumerate(handskel.POINTS)}
FINGERS = handskel.FINGERS
#: finger radii at MCP, PIP, DIP, tip (mm)
_R = {"index": (9.8, 9.0, 8.1, 7.1), "middle": (10.0, 9.2, 8.3, 7.3),
      "ring": (9.4, 8.7, 7.8, 6.9), "little": (8.4, 7.6, 6.9, 6.2)}
_R_THUMB = (15.5, 12.0, 10.8, 9.4)
#: the right shoulder (renderer frame)
SHOULDER = np.array([-172.0, -236.0, -30.0])
FOREARM_MM = 245.0
#: the knuckles: a ball of this fraction of the finger's radius, its centre this far (mm) behind the
#: knuckle's joint centre on the back of the hand, and this much further when the finger bends down at a
#: right angle: inside a straight finger, out of the back of a fist (measured by ``python -m
#: bench.bench_render --fine`` and the main sweep: standing out on straight fingers too, 3 mm + 2 mm when
#: bent, read a folded thumb into the fist more often)
KNUCKLE_R, KNUCKLE_MM, KNUCKLE_FIST_MM = 0.78, 0.0, 5.0

MAT_SKIN, MAT_SHIRT, MAT_NAIL, MAT_BROW, MAT_PHALANX = 0.0, 1.0, 2.0, 3.0, 4.0


@dataclass
class HandFrame:
    capsules: np.ndarray   # (N, 12) float32: p0(3) p1(3) r0 r1 up(3) material; the hand's first, the arm's last
    n_hand: int            # how many come first and are outlined (fingers, thumb)
    palm: np.ndarray       # (4,4) float32: palm template -> renderer frame
    palm_normal: np.ndarray  # (3,3) float32: inverse-transpose for normals
    #: the joints as drawn (renderer frame, mm): "wrist", "<finger>_<mcp|pip|dip|tip>", "thumb_<cmc|mcp|ip|tip>"
    #: (tips at the end of the drawn finger, the thumb where it is drawn: tucked or not)
    drawn: dict = None


def _row(p0, p1, r0, r1, up, mat):
    return np.concatenate([p0, p1, [r0, r1], up, [mat]])


UPPER_ARM_MM = 290.0
#: the elbow hangs down and out to the cuer's right
_POLE = np.array([-0.55, -1.0, 0.15])


def _elbow(wrist: np.ndarray, forearm_pt: np.ndarray) -> np.ndarray:
    """Elbow of a two-bone arm from the right shoulder to the wrist (law of cosines, pole vector).

    Where the wrist's own forearm direction gives a plausible elbow (below
    the wrist), it is blended in, so the forearm follows the hand's wrist angles."""
    d = wrist - SHOULDER
    L = float(np.linalg.norm(d))
    a, b = UPPER_ARM_MM, FOREARM_MM
    L = min(max(L, abs(a - b) + 1.0), a + b - 1.0)
    u = d / np.linalg.norm(d)
    x = (a * a - b * b + L * L) / (2 * L)          # along the shoulder-wrist line
    h = np.sqrt(max(a * a - x * x, 0.0))
    pole = _POLE - (_POLE @ u) * u
    pole /= np.linalg.norm(pole) + 1e-9
    ik = SHOULDER + x * u + h * pole
    fa = forearm_pt - wrist
    fa /= np.linalg.norm(fa) + 1e-9
    own = wrist + FOREARM_MM * fa
    w = float(np.clip(-fa[1] * 1.5, 0.0, 0.6))     # trust the wrist when the forearm points down
    return (1 - w) * ik + w * own


#: a folded thumb is drawn lying against the palm or across the folded fingers: its tip this far (mm) from
#: the wrist along the palm and toward the thumb (negative: toward the little finger), resting on what is
#: under it (the palm's skin, or the folded fingers' middle phalanges)
TUCK_TIP_MM = (50.0, -15.0)
#: the palm's palmar skin (mm along the back-of-hand normal, from the plane of the knuckles' joint centres)
PALM_SKIN_MM = -14.0
#: the folded thumb's metacarpal head no deeper than this (mm) under what its tip rests on
TUCK_MCP_MM = 14.0
#: the folded thumb's metacarpal this far (mm) toward the thumb's side and its head this far toward the
#: knuckles: the thumb lies along the index's side, its outline ending at the index's knuckle (measured by
#: ``python -m bench.bench_render --legibility``; with the metacarpal where the models put it, or pulled
#: inside the palm's edge, the thumb's outline was read as a thumb out of the fist: shape 8 as 7)
TUCK_OUT_MM, TUCK_UP_MM = 6.0, 14.0


def _tuck_thumb(t, g, wrist, x, yv, z):
    """The thumb's cmc, mcp, ip, tip as drawn: where the models fold it (shapes 1, 2, 4, 8: its tip
    far out of the palm's side, 60-70 mm under the back of the hand, toward the face), its phalanges
    are drawn lying against the palm or across the folded fingers (the way a cuer holds them), its
    metacarpal along the index's side: seen from the back of the hand, the thumb's outline runs along
    the hand's edge up to the index's knuckle instead of standing out of the palm's side, where it
    read as a thumb out of the fist. An extended thumb (shapes 5, 6, 7), and a thumb that the folded
    index holds (shape 3, the fist at rest), are drawn where they are.

    Returns the four points and how far the thumb was tucked (0 .. 1)."""
    loc = lambda q: np.array([(q - wrist) @ x, (q - wrist) @ yv, (q - wrist) @ z])
    world = lambda l: wrist + l[0] * x + l[1] * yv + l[2] * z
    lt = [loc(q) for q in t]
    folded = float(np.clip((-lt[3][2] - 45.0) / 20.0, 0.0, 1.0))       # its tip deep on the palm's side
    index_out = float(np.clip((loc(g("index_tip"))[0] - 90.0) / 30.0, 0.0, 1.0))   # the index not folded
    w = folded * index_out
    if w <= 0.0:
        return t, 0.0
    # what the thumb rests on: the palm's skin, or the folded middle and ring fingers' middle phalanges
    under = PALM_SKIN_MM
    for f in ("middle", "ring"):
        for k, rr in (("pip", _R[f][1]), ("dip", _R[f][2])):
            under = min(under, loc(g(f"{f}_{k}"))[2] - rr)
    tip = np.array([TUCK_TIP_MM[0], TUCK_TIP_MM[1], under - _R_THUMB[3]])
    cmc, mcp = lt[0].copy(), lt[1].copy()
    mcp[2] = max(mcp[2], under - TUCK_MCP_MM)
    mcp[0] += TUCK_UP_MM
    cmc[1] += TUCK_OUT_MM
    mcp[1] += TUCK_OUT_MM
    ip = mcp + 0.55 * (tip - mcp)
    ip[2] -= 4.0
    new = [cmc, mcp, ip, tip]
    return [world((1 - w) * a + w * b) for a, b in zip(lt, new)], w


def _thumb(g, wrist, x, yv, z, rows: list, inner: list, drawn: dict) -> None:
    """The thumb's capsules (tucked against the fingers when it folds in), its web spaces and the
    thenar eminence, added to ``rows`` (outlined) and ``inner``; its joints as drawn to ``drawn``."""
    t, tuck = _tuck_thumb([g(f"thumb_{k}") for k in ("cmc", "mcp", "ip", "tip")], g, wrist, x, yv, z)
    drawn.update({f"thumb_{k}": q for k, q in zip(("cmc", "mcp", "ip", "tip"), t)})
    # the thumb is turned about its own axis against the fingers: its nail faces away from the palm,
    # between the back of the hand and the radial side
    ax = t[3] - t[1]
    ax /= np.linalg.norm(ax) + 1e-9
    radial = yv - (yv @ ax) * ax
    tz = 0.45 * z + 0.9 * radial / (np.linalg.norm(radial) + 1e-9)
    tz -= (tz @ ax) * ax
    tz /= np.linalg.norm(tz) + 1e-9
    rows.append(_row(t[0], t[1], _R_THUMB[0], _R_THUMB[1], tz, MAT_SKIN))
    rows.append(_row(t[1], t[2], _R_THUMB[1], _R_THUMB[2], tz, MAT_PHALANX))
    d = t[3] - t[2]
    L = np.linalg.norm(d)
    rows.append(_row(t[2], t[2] + d * max(0.2, (L - 0.7 * _R_THUMB[3]) / max(L, 1e-6)),
                     _R_THUMB[2], _R_THUMB[3], tz, MAT_NAIL))
    # the first web space, between the thumb and the index: it makes the thumb read as a thumb
    imcp, icmc = g("index_mcp"), g("index_cmc")
    inner.append(_row(t[0] + 0.45 * (t[1] - t[0]), icmc + 0.45 * (imcp - icmc) - 3.0 * z, 13.0, 12.0, z, MAT_SKIN))
    inner.append(_row(t[0] + 0.8 * (t[1] - t[0]), icmc + 0.8 * (imcp - icmc) - 3.0 * z, 10.0, 9.5, z, MAT_SKIN))
    # the thenar eminence: from the palm's base to the thumb's metacarpal head
    base = wrist + 14 * x + (14 + TUCK_OUT_MM * tuck) * yv - 8 * z
    rows.append(_row(base, 0.6 * t[1] + 0.4 * t[0], 15.0, 12.0, z, MAT_SKIN))


def _palm(g, wrist, x, yv, z) -> np.ndarray:
    """The palm slab's 4x4 affine: template x toward the thumb, y from the wrist to the knuckles, z dorsal."""
    width = float(np.linalg.norm(g("index_mcp") - g("little_mcp"))) + 19.0
    length = float(np.linalg.norm(g("middle_mcp") - wrist)) + 2.0
    centre_y = 0.5 * ((g("index_mcp") + g("little_mcp")) / 2 - wrist) @ yv
    m = np.eye(4)
    m[:3, 0] = -yv * width      # template x toward the little finger: keeps the frame right-handed
    m[:3, 1] = x * length
    m[:3, 2] = z * 24.0
    m[:3, 3] = wrist + yv * centre_y - 2.0 * z - 6.0 * x
    return m


def hand_frame(points) -> HandFrame:
    p = to_render(np.asarray(points, float))
    g = lambda n: p[P[n]]
    wrist = g("wrist")
    x = g("middle_mcp") - wrist
    x /= np.linalg.norm(x)
    yv = g("index_mcp") - g("little_mcp")
    yv -= (yv @ x) * x
    yv /= np.linalg.norm(yv)
    z = np.cross(x, yv)            # out of the back of the hand (the codec's hand frame is right-handed)
    rows, inner = [], []
    drawn = {"wrist": wrist}
    for f in FINGERS:
        r = _R[f]
        j = [g(f"{f}_{k}") for k in ("cmc", "mcp", "pip", "dip", "tip")]
        inner.append(_row(j[0], j[1], 8.5 if f != "little" else 7.5, r[0], z, MAT_SKIN))
        rows.append(_row(j[1], j[2], r[0], r[1], z, MAT_SKIN))
        rows.append(_row(j[2], j[3], r[1], r[2], z, MAT_PHALANX))
        d = j[4] - j[3]
        L = np.linalg.norm(d)
        end = j[3] + d * max(0.2, (L - 0.75 * r[3]) / max(L, 1e-6))
        rows.append(_row(j[3], end, r[2], r[3], z, MAT_NAIL))
        drawn.update({f"{f}_mcp": j[1], f"{f}_pip": j[2], f"{f}_dip": j[3],
                      f"{f}_tip": end + r[3] * d / max(L, 1e-6)})
    # the knuckles: the metacarpal heads stand out of the back of the hand as the finger bends down
    # (a fist); with the nails, what tells the back of a right hand from the palm of a left
    for f in FINGERS:
        mcp, pip = g(f"{f}_mcp"), g(f"{f}_pip")
        d = pip - mcp
        d /= np.linalg.norm(d) + 1e-9
        flex = float(np.clip(-(d @ z), 0.0, 1.0))          # 0 straight on, 1 bent down at a right angle
        k = mcp + (KNUCKLE_MM + KNUCKLE_FIST_MM * flex) * z - 3.0 * x
        r = KNUCKLE_R * _R[f][0]
        inner.append(_row(k, k + 0.01 * x, r, r, z, MAT_SKIN))
    # the webs between neighbouring fingers, near the knuckles
    for fa, fb in zip(FINGERS[:-1], FINGERS[1:]):
        pa = g(f"{fa}_mcp") + 0.22 * (g(f"{fa}_pip") - g(f"{fa}_mcp"))
        pb = g(f"{fb}_mcp") + 0.22 * (g(f"{fb}_pip") - g(f"{fb}_mcp"))
        inner.append(_row(pa - 2.0 * z, pb - 2.0 * z, 6.5, 6.5, z, MAT_SKIN))
    _thumb(g, wrist, x, yv, z, rows, inner, drawn)
    n_hand = len(rows)              # outlined: the fingers, the thumb and its eminence
    rows += inner                   # the metacarpals' knuckles, mostly inside the palm
    # the arm: forearm (wrist -> elbow along the forearm's axis), sleeve, upper arm
    elbow = _elbow(wrist, g("forearm"))
    fa = elbow - wrist
    fa /= np.linalg.norm(fa)
    rows.append(_row(wrist + 4 * x, elbow, 25.0, 33.0, z, MAT_SKIN))
    rows.append(_row(wrist + 0.45 * FOREARM_MM * fa, elbow, 34.0, 40.0, z, MAT_SHIRT))
    rows.append(_row(elbow, SHOULDER, 42.0, 52.0, z, MAT_SHIRT))
    caps = np.array(rows, np.float32)
    m = _palm(g, wrist, x, yv, z)
    nm = np.linalg.inv(m[:3, :3]).T
    return HandFrame(caps, n_hand, m.astype(np.float32), nm.astype(np.float32), drawn)


# --------------------------------------------------------------------------
# from the 50 markers (what the models give) back to joint centres

class MarkerSkeleton:
    """The hand's joint centres from its 50 skin markers (``handskel.MARKERS`` order, mm).

    input: (50, 3) markers, e.g. ``codec.cuer.models.load().generate(params)[:50]``;
    output: (26, 3) joint centres in ``handskel.POINTS`` order, for ``hand_frame``.

    The palm's pose comes from the 11 back-of-hand markers (Kabsch onto the
    skeleton's own, which ride on the rigid palm); the joint angles from the
    markers' segment directions (``handmodel.measure_angles``), mapped onto
    the skeleton's angles by a per-angle linear fit made once from poses of
    the skeleton itself (the skin slides over the knuckles, so measured and
    true angles differ by a few degrees); then ``handskel.forward``.
    """

    def __init__(self, n_fit: int = 1500, seed: int = 7):
        from codec.cuer import handmodel, shapes
        self._measure = handmodel.measure_angles
        rest = handskel.forward(handskel.NEUTRAL)["markers"]
        self.back0 = rest[list(handskel.BACK)]
        rng = np.random.default_rng(seed)
        lo, hi = handskel.LIMITS[:, 0], handskel.LIMITS[:, 1]
        a = np.concatenate([rng.uniform(lo, hi, (n_fit // 2, 23)),
                            shapes.realize(rng.integers(0, 9, n_fit - n_fit // 2), rng, sd=0.12)])
        m = handskel.forward(a)["markers"]
        meas = self._measure(m)
        # true = c0 + c1 * measured, per angle (least squares); the thumb's five angles, whose
        # skeleton turns about its own oblique axes, from a quadratic in its five measured angles
        x = np.stack([np.ones_like(meas), meas], -1)
        self.coef = np.array([np.linalg.lstsq(x[:, j], a[:, j], rcond=None)[0] for j in range(23)])
        self.thumb = np.linalg.lstsq(self._thumb_design(meas), a[:, 2:7], rcond=None)[0]

    @staticmethod
    def _thumb_design(meas):
        t = meas[:, 2:7]
        iu = np.triu_indices(5)
        quad = (t[:, :, None] * t[:, None, :])[:, iu[0], iu[1]]
        return np.concatenate([np.ones((len(t), 1)), t, quad, np.sin(t), np.cos(t)], 1)

    def angles_and_pose(self, markers):
        from codec.cuer.geometry import kabsch
        m = np.asarray(markers, float)
        r, t = kabsch(self.back0, m[list(handskel.BACK)])
        local = (m - t) @ r
        meas = self._measure(local)
        ang = self.coef[:, 0] + self.coef[:, 1] * meas
        ang[2:7] = self._thumb_design(meas[None])[0] @ self.thumb
        ang = handskel.clip(ang)
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = r, t
        return ang, pose

    def __call__(self, markers) -> np.ndarray:
        ang, pose = self.angles_and_pose(markers)
        return handskel.forward(ang, pose)["points"]
