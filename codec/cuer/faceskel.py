"""The reference cuer's face and head: 63 skin markers moved by articulations.

input:  7 articulations (``ARTICULATIONS`` order: jaw opening in radians,
        jaw protrusion mm, lip rounding 0-1, upper-lip raising mm, lower-lip
        lowering mm, lip closure 0-1, larynx height mm) and the head pose, a
        4x4 transform (mm) from the head frame to the world;
output: the 63 markers (``MARKERS``) in mm in the world.

Head frame: origin in the middle of the head between the ears, x forward
(out of the face), y to the cuer's left, z up. The world is the frame of the
head at rest (identity pose), so the torso is fixed in it.

Rigid markers (forehead, nose bridge and tip) follow the head. The jaw turns
about the temporo-mandibular axis and carries the chin, the jaw line, the
lower lip and, in part, the cheeks and lip corners; the lips round, protrude,
raise, lower and close on top of it; the larynx moves the throat skin. The
throat follows the head only in part: it bends about the lower neck by a
fraction of the head's motion (``THROAT_FOLLOW``).
"""

from __future__ import annotations

import numpy as np

from .geometry import apply, matrix_to_rotvec, rotvec_to_matrix, ry

ARTICULATIONS = ("jaw_open", "jaw_protrude", "lip_round", "upper_lip_raise",
                 "lower_lip_lower", "lip_closure", "larynx")
N_ARTICULATIONS = 7
#: (lo, hi) of each articulation
LIMITS = np.array([(-0.02, 0.40), (-3.0, 6.0), (0.0, 1.0), (-1.5, 4.0), (-1.5, 5.0), (0.0, 1.0), (-10.0, 10.0)])
NEUTRAL = np.array([0.05, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0])


def _curve(x0, y, z, k=0.012):
    return (x0 - k * y * y, y, z)


_M: list[tuple[str, tuple[float, float, float]]] = []
for _y, _n in ((-40, "r2"), (-20, "r1"), (0, "c"), (20, "l1"), (40, "l2")):
    _M.append((f"forehead_{_n}", _curve(92, _y, 62)))
_M += [("nose_bridge", (101.0, 0.0, 25.0)), ("nose_tip", (119.0, 0.0, -4.0)),
       ("nose_ala_r", (101.0, -16.0, -15.0)), ("nose_ala_l", (101.0, 16.0, -15.0))]
for _s, _sg in (("r", -1), ("l", 1)):
    for _i, _y in enumerate((14, 30, 46)):
        _M.append((f"brow_{_s}{_i}", _curve(97, _sg * _y, 38 - 0.05 * _y)))
for _s, _sg in (("r", -1), ("l", 1)):
    _M += [(f"cheekbone_{_s}", (80.0, _sg * 46.0, 4.0)), (f"cheek_mid_{_s}", (86.0, _sg * 42.0, -22.0)),
           (f"cheek_low_{_s}", (81.0, _sg * 43.0, -47.0)), (f"nasolabial_{_s}", (99.0, _sg * 25.0, -26.0))]
_M += [("lip_up_c", (109.0, 0.0, -35.0)), ("lip_up_r1", (107.5, -10.0, -34.0)), ("lip_up_l1", (107.5, 10.0, -34.0)),
       ("lip_up_r2", (104.0, -19.0, -36.5)), ("lip_up_l2", (104.0, 19.0, -36.5)),
       ("lip_corner_r", (98.0, -25.0, -41.0)), ("lip_corner_l", (98.0, 25.0, -41.0)),
       ("lip_lo_c", (106.0, 0.0, -49.0)), ("lip_lo_r1", (104.0, -12.0, -47.5)), ("lip_lo_l1", (104.0, 12.0, -47.5))]
_M += [("inner_up_c", (104.0, 0.0, -39.5)), ("inner_up_r", (102.5, -10.0, -39.8)), ("inner_up_l", (102.5, 10.0, -39.8)),
       ("inner_lo_c", (103.0, 0.0, -42.5)), ("inner_lo_r", (101.5, -10.0, -42.2)), ("inner_lo_l", (101.5, 10.0, -42.2)),
       ("inner_corner_r", (96.5, -21.0, -41.0)), ("inner_corner_l", (96.5, 21.0, -41.0))]
for _s, _sg in (("r", -1), ("l", 1)):
    for _i, (_x, _y, _z) in enumerate(((22, 62, -40), (42, 58, -62), (62, 48, -80), (80, 32, -92), (92, 16, -98))):
        _M.append((f"jaw_{_s}{_i}", (float(_x), _sg * float(_y), float(_z))))
_M += [("chin_top", (103.0, 0.0, -62.0)), ("chin_c", (101.0, 0.0, -78.0)),
       ("chin_r", (97.0, -12.0, -80.0)), ("chin_l", (97.0, 12.0, -80.0))]
_M += [("throat_up_c", (62.0, 0.0, -118.0)), ("throat_up_r", (55.0, -18.0, -121.0)), ("throat_up_l", (55.0, 18.0, -121.0)),
       ("larynx", (60.0, 0.0, -140.0)), ("throat_mid_r", (50.0, -17.0, -152.0)), ("throat_mid_l", (50.0, 17.0, -152.0)),
       ("throat_low_c", (47.0, 0.0, -168.0)), ("sternal_notch", (40.0, 0.0, -192.0))]

MARKERS = tuple(n for n, _ in _M)
assert len(MARKERS) == 63, len(MARKERS)
N_MARKERS = 63
REST = np.array([p for _, p in _M], dtype=float)
_IDX = {n: i for i, n in enumerate(MARKERS)}


def group(prefixes) -> tuple[int, ...]:
    """Indices of the markers whose names start with any of the prefixes."""
    if isinstance(prefixes, str):
        prefixes = (prefixes,)
    return tuple(i for i, n in enumerate(MARKERS) if n.startswith(tuple(prefixes)))


RIGID = group(("forehead", "nose_bridge", "nose_tip"))
THROAT = group(("throat", "larynx", "sternal"))
LIPS = group(("lip_", "inner_"))
JAW = group(("jaw_", "chin"))
#: how much of the head's motion each throat marker follows (the generator's; models fit their own)
THROAT_FOLLOW = {"throat_up_c": 0.75, "throat_up_r": 0.7, "throat_up_l": 0.7, "larynx": 0.6,
                 "throat_mid_r": 0.45, "throat_mid_l": 0.45, "throat_low_c": 0.3, "sternal_notch": 0.08}
_NECK_PIVOT = np.array([-25.0, 0.0, -175.0])
_TMJ = np.array([8.0, 0.0, -18.0])

# how much each marker rides on the mandible
_JAWW = np.zeros(63)
for _n, _w in {"lip_lo": 1.0, "inner_lo": 1.0, "chin": 1.0, "lip_corner": 0.5, "inner_corner": 0.5,
               "cheek_low": 0.55, "cheek_mid": 0.25, "nasolabial": 0.12, "lip_up": 0.04, "inner_up": 0.08,
               "throat_up": 0.3, "larynx": 0.08}.items():
    for _i in group(_n):
        _JAWW[_i] = _w
for _i in group("jaw_"):
    _JAWW[_i] = 0.75 + 0.05 * int(MARKERS[_i][-1])

#: placement points of the hand (where the reference finger tip goes), head frame, mm
PLACEMENT_POINTS = {
    "side": np.array([78.0, -88.0, -52.0]),
    "mouth": np.array([103.0, -31.0, -42.0]),
    "chin": np.array([106.0, -2.0, -73.0]),
    "cheek": np.array([84.0, -52.0, -6.0]),
    "throat": np.array([66.0, -2.0, -124.0]),
    "rest": np.array([70.0, -170.0, -330.0]),
}
#: placement number (chart) -> name
PLACEMENT_BY_NUMBER = {0: "rest", 1: "side", 2: "mouth", 3: "chin", 4: "cheek", 5: "throat"}


def clip(art):
    return np.clip(art, LIMITS[:, 0], LIMITS[:, 1])


def articulate(articulation) -> np.ndarray:
    """Markers in the head frame (no head motion, throat unmoved): (..., 7) -> (..., 63, 3)."""
    a = np.asarray(articulation, dtype=float)
    lead = a.shape[:-1]
    jaw, prot, rnd, up, lo, clo, lar = (a[..., i] for i in range(7))
    p = np.broadcast_to(REST, lead + (63, 3)).copy()
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    lipm = np.zeros(63, bool)
    lipm[list(LIPS)] = True
    # lips: rounding narrows and protrudes them (more at the middle than at the corners)
    prof = np.clip(1 - (y / 27.0) ** 2, 0, 1)
    corner = np.clip(np.abs(y) / 25.0, 0, 1)
    r = rnd[..., None]
    x = np.where(lipm, x + r * (7.5 * prof + 3.0) + 1.5 * r * r * corner, x)
    y = np.where(lipm, y * (1 - 0.32 * r - 0.08 * r * r), y)
    nl = np.zeros(63, bool)
    nl[list(group(("nasolabial", "cheek_mid")))] = True
    y = np.where(nl, y * (1 - 0.06 * r), y)
    x = np.where(nl, x + 1.2 * r, x)
    # upper-lip raising and lower-lip lowering (eversion) on the lip contours
    upm = np.zeros(63, bool)
    upm[list(group(("lip_up", "inner_up")))] = True
    lom = np.zeros(63, bool)
    lom[list(group(("lip_lo", "inner_lo")))] = True
    z = np.where(upm, z + up[..., None] * (0.35 + 0.65 * prof), z)
    x = np.where(upm, x + 0.25 * up[..., None] * prof, x)
    z = np.where(lom, z - lo[..., None] * (0.3 + 0.7 * prof), z)
    x = np.where(lom, x + 0.4 * lo[..., None] * prof, x)
    # the mandible: rotation about the TMJ axis, plus protrusion, weighted per marker
    p = np.stack([x, y, z], -1)
    rj = ry(jaw)    # opening turns the chin down and back (+x toward -z)
    pj = np.einsum("...ij,...nj->...ni", rj, p - _TMJ) + _TMJ
    pj[..., 0] += prot[..., None]
    w = _JAWW[:, None]
    p = p + w * (pj - p)
    # lip closure: the inner contours meet (and the outer lips bulge), whatever the jaw does
    c = clo[..., None]
    pairs = ((_IDX["inner_up_c"], _IDX["inner_lo_c"]), (_IDX["inner_up_r"], _IDX["inner_lo_r"]),
             (_IDX["inner_up_l"], _IDX["inner_lo_l"]), (_IDX["lip_up_c"], _IDX["lip_lo_c"]))
    for iu, il in pairs:
        zu, zl = p[..., iu, 2], p[..., il, 2]
        gap = zu - zl
        k = 1.0 if iu != _IDX["lip_up_c"] else 0.35
        shut = k * c[..., 0]
        target_gap = np.where(iu == _IDX["lip_up_c"], 13.0, 1.0)
        p[..., iu, 2] = zu - shut * np.maximum(gap - target_gap, 0) / 2
        p[..., il, 2] = zl + shut * np.maximum(gap - target_gap, 0) / 2
    for i in group(("lip_up", "lip_lo")):
        p[..., i, 0] += 1.6 * clo * (0.5 + 0.5 * prof[..., i] if prof.ndim else 1.0)
    # larynx height moves the throat skin
    for n, wl in (("larynx", 1.0), ("throat_mid", 0.55), ("throat_up", 0.25), ("throat_low", 0.3)):
        for i in group(n):
            p[..., i, 2] += wl * lar
    return p


def forward(articulation, head_pose=None) -> np.ndarray:
    """World markers: articulation (..., 7), head_pose (..., 4, 4) -> (..., 63, 3) mm."""
    p = articulate(articulation)
    if head_pose is None:
        return p
    h = np.asarray(head_pose, dtype=float)
    h = np.broadcast_to(h, p.shape[:-2] + (4, 4))
    out = apply(h, p)
    # throat: a fraction of the head's rotation about the lower neck, and of its translation
    rv = matrix_to_rotvec(h[..., :3, :3])
    moved_pivot = apply(h, _NECK_PIVOT[None])[..., 0, :]
    tpiv = moved_pivot - _NECK_PIVOT
    for name, w in THROAT_FOLLOW.items():
        i = _IDX[name]
        r = rotvec_to_matrix(w * rv)
        out[..., i, :] = np.einsum("...ij,...j->...i", r, p[..., i, :] - _NECK_PIVOT) + _NECK_PIVOT + w * tpiv
    return out


def placement_point(placement: int | str) -> np.ndarray:
    name = PLACEMENT_BY_NUMBER[placement] if isinstance(placement, (int, np.integer)) else placement
    return PLACEMENT_POINTS[name].copy()


# French visemes: articulation targets per phoneme (chart symbols)
_V = {
    "a": (0.26, 0.0, 0.05, 1.0, 2.0, 0, 0), "i": (0.08, 0.5, 0.0, 1.5, 0.5, 0, 3), "u": (0.08, 2.5, 1.0, 0.5, 0.5, 0, -5),
    "y": (0.07, 2.0, 0.95, 0.5, 0.3, 0, 2), "e": (0.12, 0.5, 0.0, 1.2, 1.0, 0, 2), "ɛ": (0.17, 0.3, 0.05, 1.0, 1.5, 0, 1),
    "o": (0.12, 1.5, 0.85, 0.3, 0.8, 0, -4), "ɔ": (0.18, 1.0, 0.6, 0.5, 1.2, 0, -3), "ø": (0.1, 1.5, 0.85, 0.4, 0.6, 0, -1),
    "œ": (0.16, 1.0, 0.6, 0.6, 1.0, 0, -1), "ə": (0.13, 0.8, 0.5, 0.5, 0.8, 0, -1), "ɑ̃": (0.2, 0.5, 0.35, 0.5, 1.5, 0, -3),
    "ɔ̃": (0.12, 1.5, 0.8, 0.3, 0.6, 0, -4), "ɛ̃": (0.17, 0.3, 0.1, 0.8, 1.3, 0, 0), "œ̃": (0.15, 1.0, 0.5, 0.6, 1.0, 0, -1),
    "p": (0.04, 0.0, None, 0.0, 0.0, 1, None), "b": (0.04, 0.0, None, 0.0, 0.0, 1, None), "m": (0.04, 0.0, None, 0.0, 0.0, 1, None),
    "f": (0.05, -1.0, None, 0.5, -1.2, 0.2, None), "v": (0.05, -1.0, None, 0.5, -1.2, 0.2, None),
    "ʃ": (0.06, 2.0, 0.9, 1.5, 1.5, 0, None), "ʒ": (0.06, 2.0, 0.9, 1.5, 1.5, 0, None),
    "s": (0.05, 0.5, None, 1.0, 0.5, 0, None), "z": (0.05, 0.5, None, 1.0, 0.5, 0, None),
    "w": (0.06, 2.5, 1.0, 0.3, 0.3, 0, -4), "ɥ": (0.06, 2.0, 0.95, 0.3, 0.3, 0, 1),
}
#: consonants whose lips are free (take the neighbouring vowels' rounding)
_DEFAULT_C = (0.08, 0.3, None, 0.6, 0.8, 0, None)


def viseme(symbol: str) -> tuple:
    """Target articulation for a phoneme; None marks a free dimension (coarticulated)."""
    return _V.get(symbol, _DEFAULT_C)
