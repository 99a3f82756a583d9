"""The reference cuer's right hand: an adult woman's hand skeleton with 50 markers.

input:  23 joint angles (radians, order ``JOINTS``) and the pose of the hand
        (palm) frame, a 4x4 transform in mm whose origin is the wrist joint
        centre, x toward the fingers along the middle metacarpal, y toward the
        thumb (radial), z out of the back of the hand (dorsal);
output: joint centres (``POINTS``) and the 50 markers (``MARKERS``, the 11
        back-of-hand markers first), in mm, in the frame of the pose.

The palm and metacarpals are one rigid carrier; the wrist angles turn the
forearm (and its two markers) relative to it. Markers sit on the skin, not on
the bones: each slides along its segment and lifts off it as the joints next
to it bend (the skin over a knuckle is pulled over the joint), which changes
the distances between markers of one phalanx by several millimetres, as the
paper notes for real data. Everything accepts leading batch axes.

Flexion is positive toward the palm, spread positive toward the thumb.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import apply, ry, rz

FINGERS = ("index", "middle", "ring", "little")

JOINTS = (
    ("wrist_flex", "wrist_dev")
    + ("thumb_cmc_flex", "thumb_cmc_abd", "thumb_mcp_flex", "thumb_mcp_abd", "thumb_ip")
    + tuple(f"{f}_{j}" for f in FINGERS for j in ("mcp_flex", "mcp_spread", "pip", "dip"))
)
assert len(JOINTS) == 23

#: joint limits (lo, hi) in radians, same order as JOINTS
LIMITS = np.array(
    [(-1.0, 1.0), (-0.45, 0.35)]
    + [(-0.5, 1.0), (-0.3, 0.9), (-0.2, 1.0), (-0.3, 0.3), (-0.3, 1.4)]
    + [(-0.35, 1.6), (-0.35, 0.35), (0.0, 1.9), (-0.1, 1.4)] * 4
)

#: rest (neutral) angles: a relaxed, slightly flexed hand
NEUTRAL = np.array([0.0, 0.0, 0.1, 0.2, 0.2, 0.0, 0.2] + [0.25, 0.0, 0.35, 0.2] * 4)


@dataclass(frozen=True)
class Bone:
    """One rigid segment: its parent, its length (mm) and the joints that move it."""
    name: str
    parent: str | None
    length: float
    joints: tuple[str, ...]


# --- anatomy (adult woman, mm) ----------------------------------------------
_MCP = {"index": (68.0, 22.0, 0.0), "middle": (66.0, 3.0, 0.0),
        "ring": (61.0, -14.0, -2.0), "little": (55.0, -29.0, -5.0)}
_CMC = {"index": (8.0, 14.0, 0.0), "middle": (6.0, 2.0, 0.0),
        "ring": (6.0, -9.0, -1.0), "little": (8.0, -18.0, -3.0)}
_REST_SPREAD = {"index": 0.06, "middle": 0.0, "ring": -0.06, "little": -0.14}
_LEN = {"index": (38.0, 22.0, 18.0), "middle": (43.0, 26.0, 19.0),
        "ring": (40.0, 25.0, 19.0), "little": (31.0, 18.0, 17.0)}
_THICK = (8.0, 7.0, 6.0)          # dorsal skin above the phalanx axis
_THUMB_CMC = np.array([16.0, 20.0, -14.0])
_THUMB_LEN = (40.0, 29.0, 23.0)


def _thumb_rest_frame() -> np.ndarray:
    x = np.array([0.55, 0.62, -0.45])
    x /= np.linalg.norm(x)
    n = np.array([0.0, 0.55, 1.0])
    z = n - (n @ x) * x
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    return np.stack([x, y, z], -1)


_THUMB_R0 = _thumb_rest_frame()

BONES: dict[str, Bone] = {"palm": Bone("palm", None, 66.0, ()),
                          "forearm": Bone("forearm", "palm", 60.0, ("wrist_flex", "wrist_dev"))}
for _f in FINGERS:
    BONES[f"{_f}_mc"] = Bone(f"{_f}_mc", "palm", float(np.linalg.norm(np.subtract(_MCP[_f], _CMC[_f]))), ())
    BONES[f"{_f}_pp"] = Bone(f"{_f}_pp", f"{_f}_mc", _LEN[_f][0], (f"{_f}_mcp_flex", f"{_f}_mcp_spread"))
    BONES[f"{_f}_mp"] = Bone(f"{_f}_mp", f"{_f}_pp", _LEN[_f][1], (f"{_f}_pip",))
    BONES[f"{_f}_dp"] = Bone(f"{_f}_dp", f"{_f}_mp", _LEN[_f][2], (f"{_f}_dip",))
BONES["thumb_mc"] = Bone("thumb_mc", "palm", _THUMB_LEN[0], ("thumb_cmc_flex", "thumb_cmc_abd"))
BONES["thumb_pp"] = Bone("thumb_pp", "thumb_mc", _THUMB_LEN[1], ("thumb_mcp_flex", "thumb_mcp_abd"))
BONES["thumb_dp"] = Bone("thumb_dp", "thumb_pp", _THUMB_LEN[2], ("thumb_ip",))

#: joint centres returned by forward(), for drawing the skeleton
POINTS = (("wrist", "forearm")
          + tuple(f"{f}_{p}" for f in FINGERS for p in ("cmc", "mcp", "pip", "dip", "tip"))
          + ("thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip"))
#: segments as pairs of POINTS, for drawing
SEGMENTS = (("wrist", "forearm"),
            *[(f"{f}_{a}", f"{f}_{b}") for f in FINGERS
              for a, b in (("cmc", "mcp"), ("mcp", "pip"), ("pip", "dip"), ("dip", "tip"))],
            ("wrist", "thumb_cmc"), ("thumb_cmc", "thumb_mcp"), ("thumb_mcp", "thumb_ip"), ("thumb_ip", "thumb_tip"),
            *[("wrist", f"{f}_cmc") for f in FINGERS])

# --- markers ------------------------------------------------------------------
# (name, segment, u along the segment, lateral y mm, height z mm above the axis)
_BACK = [("boh_radial", "palm", None, (12.0, 20.0, 10.0)),
         ("boh_center", "palm", None, (14.0, 2.0, 11.0)),
         ("boh_ulnar", "palm", None, (14.0, -18.0, 9.0))]
for _f in FINGERS:
    for _u, _tag in ((0.35, "base"), (0.85, "head")):
        _BACK.append((f"{_f}_mc_{_tag}", f"{_f}_mc", _u, (0.0, 0.0, 9.0)))

_FINGER_MARKERS = []
for _f in FINGERS:
    _FINGER_MARKERS += [(f"{_f}_pp_prox", f"{_f}_pp", 0.22, 0.0, _THICK[0]),
                        (f"{_f}_pp_dist", f"{_f}_pp", 0.78, 0.0, _THICK[0]),
                        (f"{_f}_pp_side", f"{_f}_pp", 0.5, 7.0 if _f != "little" else -7.0, 2.0),
                        (f"{_f}_mp_prox", f"{_f}_mp", 0.3, 0.0, _THICK[1]),
                        (f"{_f}_mp_dist", f"{_f}_mp", 0.75, 0.0, _THICK[1])]
    if _f in ("index", "middle"):
        _FINGER_MARKERS += [(f"{_f}_dp_nail", f"{_f}_dp", 0.55, 0.0, _THICK[2]),
                            (f"{_f}_dp_pad", f"{_f}_dp", 0.6, 0.0, -5.5),
                            (f"{_f}_tip", f"{_f}_dp", 1.0, 0.0, 1.0)]
    else:
        _FINGER_MARKERS += [(f"{_f}_dp_nail", f"{_f}_dp", 0.55, 0.0, _THICK[2]),
                            (f"{_f}_tip", f"{_f}_dp", 1.0, 0.0, 1.0)]
_FINGER_MARKERS += [("thumb_mc_prox", "thumb_mc", 0.35, 0.0, 9.0),
                    ("thumb_mc_dist", "thumb_mc", 0.8, 0.0, 8.0),
                    ("thumb_pp_prox", "thumb_pp", 0.3, 0.0, 7.5),
                    ("thumb_pp_dist", "thumb_pp", 0.75, 0.0, 7.0),
                    ("thumb_dp_nail", "thumb_dp", 0.55, 0.0, 6.0),
                    ("thumb_dp_side", "thumb_dp", 0.5, -7.0, 0.0),
                    ("thumb_tip", "thumb_dp", 1.0, 0.0, 1.0)]
_WRIST_MARKERS = [("wrist_radial", "forearm", (-22.0, 24.0, 2.0)), ("wrist_ulnar", "forearm", (-22.0, -22.0, 4.0))]

MARKERS = tuple([m[0] for m in _BACK] + [m[0] for m in _WRIST_MARKERS] + [m[0] for m in _FINGER_MARKERS])
assert len(MARKERS) == 50, len(MARKERS)
#: indices of the 11 back-of-hand markers (the rigid carrier)
BACK = tuple(range(11))
N_MARKERS = 50


def _joint(a, name):
    return a[..., JOINTS.index(name)]


def clip(angles):
    """Angles clipped to the joint limits."""
    return np.clip(angles, LIMITS[:, 0], LIMITS[:, 1])


def _seg(o, r, u_len, y, z, slide, lift):
    """Point on a segment frame (origin o, rotation r) at (u_len + slide, y, z + lift)."""
    loc = np.stack(np.broadcast_arrays(u_len + slide, y, z + lift), -1)
    return o + np.einsum("...ij,...j->...i", r, loc)


def _finger(a, f: str, lead: tuple, frames: dict, pts: dict, mk: dict) -> None:
    """One finger's segment frames, joint centres and markers (with the back of the hand over its
    metacarpal), into ``frames``, ``pts`` and ``mk``."""
    cmc, mcp = np.array(_CMC[f]), np.array(_MCP[f])
    d = mcp - cmc
    r_mc = np.broadcast_to(rz(np.arctan2(d[1], d[0])) @ ry(np.arctan2(-d[2], np.hypot(d[0], d[1]))), lead + (3, 3))
    frames[f"{f}_mc"] = (np.broadcast_to(cmc, lead + (3,)), r_mc)
    pts[f"{f}_cmc"] = np.broadcast_to(cmc, lead + (3,))
    pts[f"{f}_mcp"] = np.broadcast_to(mcp, lead + (3,))
    fl, sp = _joint(a, f"{f}_mcp_flex"), _joint(a, f"{f}_mcp_spread")
    pip, dip = _joint(a, f"{f}_pip"), _joint(a, f"{f}_dip")
    r_pp = rz(_REST_SPREAD[f] + sp) @ ry(fl)
    l1, l2, l3 = _LEN[f]
    o_pp = pts[f"{f}_mcp"]
    o_mp = o_pp + r_pp[..., :, 0] * l1
    r_mp = r_pp @ ry(pip)
    o_dp = o_mp + r_mp[..., :, 0] * l2
    r_dp = r_mp @ ry(dip)
    tip = o_dp + r_dp[..., :, 0] * l3
    frames[f"{f}_pp"], frames[f"{f}_mp"], frames[f"{f}_dp"] = (o_pp, r_pp), (o_mp, r_mp), (o_dp, r_dp)
    pts[f"{f}_pip"], pts[f"{f}_dip"], pts[f"{f}_tip"] = o_mp, o_dp, tip
    prox = {f"{f}_pp": fl, f"{f}_mp": pip, f"{f}_dp": dip}
    dist = {f"{f}_pp": pip, f"{f}_mp": dip, f"{f}_dp": 0.0 * dip}
    # back of hand over this metacarpal: the knuckle skin is drawn distally by MCP flexion
    for name, seg, u, loc in _BACK:
        if seg == f"{f}_mc":
            L = BONES[seg].length
            mk[name] = _seg(*frames[seg], u * L, loc[1], loc[2], 2.2 * u * np.maximum(fl, 0) ** 1.5,
                            1.2 * u * np.maximum(fl, 0))
    for name, seg, u, y, z in (m for m in _FINGER_MARKERS if m[1].startswith(f + "_")):
        L = BONES[seg].length
        tp, td = prox[seg], dist[seg]
        if z > 0:   # dorsal skin: pulled back over the proximal joint, forward by the distal one
            slide = -3.2 * (1 - u) * tp - 0.9 * tp * tp * (1 - u) + 1.8 * u * td
            lift = 1.6 * (1 - u) * np.abs(tp) + 0.8 * u * td * td
        else:       # pad and sides: bulge as the joint closes
            slide = 0.8 * tp
            lift = -1.2 * np.abs(td) - 0.6 * tp * tp
        mk[name] = _seg(*frames[seg], u * L, y, z, slide, lift)


def _thumb(a, lead: tuple, frames: dict, pts: dict, mk: dict) -> None:
    """The thumb's segment frames, joint centres and markers, into ``frames``, ``pts`` and ``mk``."""
    cf, ca = _joint(a, "thumb_cmc_flex"), _joint(a, "thumb_cmc_abd")
    mf, ma, ip = _joint(a, "thumb_mcp_flex"), _joint(a, "thumb_mcp_abd"), _joint(a, "thumb_ip")
    o_mc = np.broadcast_to(_THUMB_CMC, lead + (3,))
    r_mc = _THUMB_R0 @ rz(-ca) @ ry(cf)
    o_pp = o_mc + r_mc[..., :, 0] * _THUMB_LEN[0]
    r_pp = r_mc @ rz(ma) @ ry(mf)
    o_dp = o_pp + r_pp[..., :, 0] * _THUMB_LEN[1]
    r_dp = r_pp @ ry(ip)
    tip = o_dp + r_dp[..., :, 0] * _THUMB_LEN[2]
    frames["thumb_mc"], frames["thumb_pp"], frames["thumb_dp"] = (o_mc, r_mc), (o_pp, r_pp), (o_dp, r_dp)
    pts["thumb_cmc"], pts["thumb_mcp"], pts["thumb_ip"], pts["thumb_tip"] = o_mc, o_pp, o_dp, tip
    prox = {"thumb_mc": cf, "thumb_pp": mf, "thumb_dp": ip}
    dist = {"thumb_mc": mf, "thumb_pp": ip, "thumb_dp": 0.0 * ip}
    for name, seg, u, y, z in (m for m in _FINGER_MARKERS if m[1].startswith("thumb_")):
        L = BONES[seg].length
        tp, td = prox[seg], dist[seg]
        slide = -2.5 * (1 - u) * tp + 1.5 * u * td
        lift = 1.2 * (1 - u) * np.abs(tp) + 0.6 * u * td * td
        mk[name] = _seg(*frames[seg], u * L, y, z, slide, lift)


def forward(angles, wrist_pose=None):
    """Joint centres and markers of the hand.

    angles (..., 23) radians; wrist_pose (..., 4, 4) or None (identity).
    Returns {"points": (..., len(POINTS), 3), "markers": (..., 50, 3),
    "frames": {segment: (origin (...,3), rotation (...,3,3))}} in mm.
    """
    a = np.asarray(angles, dtype=float)
    lead = a.shape[:-1]
    eye = np.broadcast_to(np.eye(3), lead + (3, 3))
    zero = np.zeros(lead + (3,))
    frames: dict[str, tuple[np.ndarray, np.ndarray]] = {"palm": (zero, eye)}
    pts: dict[str, np.ndarray] = {"wrist": zero}
    mk: dict[str, np.ndarray] = {}

    # forearm: the wrist angles turn the forearm relative to the hand
    wf, wd = _joint(a, "wrist_flex"), _joint(a, "wrist_dev")
    r_fa = rz(-wd) @ ry(-wf)
    frames["forearm"] = (zero, r_fa)
    pts["forearm"] = _seg(zero, r_fa, -60.0, 0.0, 0.0, 0.0, 0.0)
    for name, _, loc in _WRIST_MARKERS:
        # skin over the wrist slides with flexion
        mk[name] = _seg(zero, r_fa, loc[0], loc[1], loc[2], 3.0 * wf, 1.5 * np.abs(wf))

    for f in FINGERS:
        _finger(a, f, lead, frames, pts, mk)
    _thumb(a, lead, frames, pts, mk)

    for name, seg, _u, loc in _BACK:
        if seg == "palm":
            mk[name] = np.broadcast_to(np.array(loc), lead + (3,))

    markers = np.stack([mk[n] for n in MARKERS], -2)
    points = np.stack([np.broadcast_to(pts[n], lead + (3,)) for n in POINTS], -2)
    if wrist_pose is not None:
        wp = np.asarray(wrist_pose, dtype=float)
        markers = apply(wp, markers)
        points = apply(wp, points)
        frames = {k: (apply(wp, o[..., None, :])[..., 0, :], wp[..., :3, :3] @ r) for k, (o, r) in frames.items()}
    return {"points": points, "markers": markers, "frames": frames}


def marker_index(name: str) -> int:
    return MARKERS.index(name)


def tip_of(finger: str) -> int:
    """Marker index of a finger's tip marker ('thumb', 'index', ...)."""
    return MARKERS.index(f"{finger}_tip")
