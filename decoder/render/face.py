"""The face rig: 63 markers in, a posed head with skin, lips, mouth and eyes out.

input: the 63 face markers of ``codec.cuer.faceskel`` (mm, the codec's head
       frame: x out of the face, y to the cuer's left, z up);
output: a ``FaceFrame``: the head's rigid pose, the deformed skin of the
       head and the neck, and the lip and mouth geometry, in the renderer's
       frame (x to the viewer's right = the cuer's left, y up, z toward the
       camera; ``to_render`` converts).

The skin template is generated here, fitted to the model's rest markers:
an ellipsoidal skull whose front is a thin-plate spline through the rest
markers and a few anatomical control points (nose sides, eye sockets,
temples), so that every marker and every placement point lies on the skin.
Per frame, the head's rigid motion comes from the rigid markers (Kabsch);
the rest of each marker's motion moves the skin near it (``MarkerSkin``),
without bleeding across the mouth slit.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from codec.cuer import faceskel
from codec.cuer.geometry import kabsch

from .meshes import (FastNormals, MarkerSkin, Mesh, grid_triangles, make_mesh, smoothstep,
                     uv_sphere, vertex_normals)

#: codec head frame (x forward, y left, z up) -> renderer frame (x left-of-cuer = viewer's right, y up, z forward)
C = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], float)


def to_render(p):
    """Codec-frame points (..., 3) -> renderer-frame points."""
    return np.asarray(p, float) @ C.T


def from_render(p):
    return np.asarray(p, float) @ C


IDX = {n: i for i, n in enumerate(faceskel.MARKERS)}
REST = to_render(faceskel.REST)

#: the skull: ellipsoid centre and radii (renderer frame, mm)
SKULL_C = np.array([0.0, 14.0, -2.0])
SKULL_R = np.array([79.0, 112.0, 96.0])
EYE_R = 12.0
EYES = np.array([[-31.0, 19.0, 79.0], [31.0, 19.0, 79.0]])

UPPER_LIP = ("lip_corner_r", "lip_up_r2", "lip_up_r1", "lip_up_c", "lip_up_l1", "lip_up_l2", "lip_corner_l")
LOWER_LIP = ("lip_corner_r", "lip_lo_r1", "lip_lo_c", "lip_lo_l1", "lip_corner_l")
INNER_UP = ("inner_corner_r", "inner_up_r", "inner_up_c", "inner_up_l", "inner_corner_l")
INNER_LO = ("inner_corner_r", "inner_lo_r", "inner_lo_c", "inner_lo_l", "inner_corner_l")


def _ids(names):
    return np.array([IDX[n] for n in names])


def _skull(d):
    """An egg: the ellipsoid, its lower half longer and carried forward into a jaw and a chin."""
    r = SKULL_R * np.where(d[:, 1:2] < 0, (1.0, 1.06, 1.0), (1.0, 1.0, 1.0))
    p = d * r + SKULL_C
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    low = smoothstep(-10, -100, y)
    x = x * (1 - 0.16 * low)
    fwd = smoothstep(-0.5, 0.3, d[:, 2])
    z = z + 34.0 * smoothstep(-15, -95, y) * fwd
    y = y - 6.0 * smoothstep(-60, -100, y) * fwd
    return np.stack([x, y, z], 1)


def _control_points() -> tuple[np.ndarray, np.ndarray]:
    """(x, y) -> z samples the face spline passes through: rest markers + anatomy."""
    face = [i for i, n in enumerate(faceskel.MARKERS)
            if not n.startswith(("throat", "larynx", "sternal", "jaw_r0", "jaw_l0", "jaw_r1", "jaw_l1"))]
    pts = [REST[face]]
    extra = []
    for s in (-1, 1):
        extra += [(s * 8.0, 8.0, 104.0), (s * 10.0, -6.0, 104.0), (s * 6.5, 18.0, 100.0),    # nose sides
                  (s * 31.0, 19.0, 85.0), (s * 22.0, 17.0, 88.0), (s * 40.0, 18.0, 82.0),    # eye sockets
                  (s * 31.0, 8.0, 86.0), (s * 31.0, 30.0, 90.0),
                  (s * 58.0, 30.0, 62.0), (s * 60.0, 0.0, 58.0), (s * 56.0, -25.0, 62.0),      # temples, cheeks
                  (s * 18.0, -18.0, 102.0), (s * 34.0, -60.0, 88.0), (s * 28.0, -78.0, 88.0),  # upper lip, jaw
                  (s * 5.0, -18.0, 110.0)]
    extra += [(0.0, -15.0, 111.0), (0.0, -22.0, 108.0),                                     # columella, philtrum
              (0.0, 45.0, 96.0), (0.0, 80.0, 80.0), (0.0, -93.0, 93.0)]
    pts.append(np.array(extra))
    return np.concatenate(pts)


@lru_cache(maxsize=1)
def _face_spline():
    from scipy.interpolate import RBFInterpolator
    cp = _control_points()
    return RBFInterpolator(cp[:, :2], cp[:, 2], kernel="thin_plate_spline", smoothing=2.0)


def _base_surface(d: np.ndarray) -> np.ndarray:
    """Unit directions -> skull, with the face spline in front."""
    p = _skull(d)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    zf = _face_spline()(np.stack([x, y], 1))
    # the face oval: where the spline takes over from the skull
    ex = (x / 66.0) ** 2 + ((y + 10) / 96.0) ** 2
    w = smoothstep(1.05, 0.55, ex) * smoothstep(0.0, 0.45, d[:, 2])
    z = np.where(d[:, 2] > 0, (1 - w) * z + w * np.maximum(zf, z - 8), z)
    return np.stack([x, y, z], 1)


@lru_cache(maxsize=1)
def _marker_warp():
    """A smooth 3-D displacement that carries the base surface onto every face marker.

    Each rest marker pulls its nearest point of the base surface onto itself
    (the jaw line markers sit under the jaw, where the skull alone falls
    short); Gaussian radial basis functions spread the pull over ~2 cm."""
    from scipy.interpolate import RBFInterpolator
    d, _, _ = uv_sphere(160, 128, front_bias=0.45)
    base = _base_surface(d)
    ids = [i for i, n in enumerate(faceskel.MARKERS) if not n.startswith(("throat", "larynx", "sternal"))]
    m = REST[ids]
    q = base[np.argmin(((m[:, None, :] - base[None, :, :]) ** 2).sum(-1), axis=1)]
    return RBFInterpolator(q, m - q, kernel="gaussian", epsilon=1.0 / 16.0, degree=-1, smoothing=1e-3)


def head_surface(d: np.ndarray) -> np.ndarray:
    """Unit directions -> head skin (renderer frame): skull, face spline, pulled onto the rest markers."""
    p = _base_surface(d)
    return p + _marker_warp()(p)


def _hairline(p):
    """Height of the hairline above each point's direction, and how far round the head it is."""
    x, z = p[:, 0], p[:, 2]
    side = np.abs(np.arctan2(x, z)) / np.pi          # 0 front .. 1 back
    line = 58 - 30 * smoothstep(0.15, 0.40, side) - 70 * smoothstep(0.5, 0.9, side)
    line = line - 6 * np.exp(-0.5 * ((x - 12) / 14) ** 2) * (side < 0.2)   # a parting, side-swept
    return line, side


def head_template(n_lon: int = 68, n_lat: int = 56) -> Mesh:
    """The head skin, with more meridians over the face; the skin hidden under the hair is left out."""
    d, _, tri = uv_sphere(n_lon, n_lat, front_bias=0.35)
    p = head_surface(d)
    line, _ = _hairline(p)
    hidden = p[:, 1] > line + 30
    return make_mesh(p, tri[~hidden[tri].all(1)])


def neck_template(n_around: int = 48, n_up: int = 26) -> Mesh:
    """Neck: a tube from inside the jaw down into the torso, its front through the throat markers.

    The front profile passes under the chin, over the larynx and down to the
    sternal notch (the rest throat markers), the back stays straight; the seam
    is at the back."""
    m = {n: REST[IDX[n]] for n in ("throat_up_c", "larynx", "throat_low_c", "sternal_notch")}
    ys = np.array([-60.0, -100.0, m["throat_up_c"][1], m["larynx"][1], m["throat_low_c"][1],
                   m["sternal_notch"][1], -235.0])
    fz = np.array([66.0, 66.0, m["throat_up_c"][2], m["larynx"][2] + 1.0, m["throat_low_c"][2],
                   m["sternal_notch"][2], 30.0])
    y = np.linspace(-60.0, -235.0, n_up)
    front = np.interp(-y, -ys, fz)
    back = -52.0 + 6.0 * smoothstep(-180, -235, y)
    rx = 53.0 + 20.0 * smoothstep(-170, -235, y)
    ang = np.linspace(0, 2 * np.pi, n_around + 1) + np.pi
    yy, aa = np.meshgrid(y, ang, indexing="ij")
    zc = ((front + back) / 2)[:, None]
    rz = ((front - back) / 2)[:, None]
    x = rx[:, None] * np.sin(aa)
    z = zc + rz * np.cos(aa)
    # the larynx: a soft bump in the throat
    z = z + 3.0 * np.exp(-0.5 * (((yy - m["larynx"][1]) / 9.0) ** 2 + (x / 8.0) ** 2))
    pos = np.stack([x, yy, z], -1).reshape(-1, 3)
    return make_mesh(pos, grid_triangles(n_up, n_around + 1)[:, ::-1])


def torso_template(n_lon: int = 56, n_lat: int = 32) -> Mesh:
    """Shoulders and chest: a squarish superellipsoid with sloping shoulders."""
    d, _, tri = uv_sphere(n_lon, n_lat)
    sx = np.sign(d[:, 0]) * np.abs(d[:, 0]) ** 0.55
    sy = np.sign(d[:, 1]) * np.abs(d[:, 1]) ** 0.7
    sz = np.sign(d[:, 2]) * np.abs(d[:, 2]) ** 0.6
    x = 190 * sx
    y = -305 + 135 * sy
    z = -20 + 92 * sz
    y = y - 50 * np.abs(sx) ** 2.5 * np.clip(sy, 0, 1)
    return make_mesh(np.stack([x, y, z], 1), tri)


def hair_template(n_lon: int = 48, n_lat: int = 40) -> Mesh:
    """A shell over the skull above the hairline (high forehead, down to the ears, low at the back)."""
    d, _, tri = uv_sphere(n_lon, n_lat, front_bias=0.3)
    p = head_surface(d)
    n = vertex_normals(p, tri)
    y = p[:, 1]
    line, side = _hairline(p)
    # below the hairline the shell sinks under the skin: the depth test draws a smooth hairline
    # it comes out of the skin a little above the hairline, which the skin's shader draws (smooth)
    thick = -4 + 6.0 * smoothstep(line + 1, line + 9, y) + 9 * smoothstep(line, line + 45, y) \
        + 6 * smoothstep(0.3, 0.8, side)
    p = p + n * thick[:, None]
    keep = y > line - 25
    return make_mesh(p, tri[keep[tri].all(1)])


def ear_template() -> Mesh:
    d, _, tri = uv_sphere(18, 14)
    return make_mesh(d * (7.0, 30.0, 17.0), tri)


def cavity_template() -> Mesh:
    """The inside of the mouth: a dark bag behind the lips, seen through the opening."""
    d, _, tri = uv_sphere(20, 14)
    return make_mesh(d * (27.0, 22.0, 15.0) + (0.0, -47.0, 84.0), tri)


def eye_template() -> Mesh:
    d, _, tri = uv_sphere(28, 20)
    return make_mesh(d * EYE_R, tri)


def _curve_matrix(rest_points: np.ndarray, n, at_x=None) -> np.ndarray:
    """(n, k) weights: n samples of the natural cubic spline through k points.

    The spline's parameter is the chord length of the rest contour, so the
    weights are fixed and a frame's curve is one small product. With at_x,
    the samples are where the rest curve crosses those x instead (clamped to
    its ends)."""
    from scipy.interpolate import CubicSpline
    seg = np.linalg.norm(np.diff(rest_points, axis=0), axis=1)
    s = np.concatenate([[0], np.cumsum(np.maximum(seg, 1e-3))])
    k = len(rest_points)
    cs = CubicSpline(s / s[-1], np.eye(k), bc_type="natural")
    if at_x is None:
        return cs(np.linspace(0, 1, n)).astype(np.float64)
    fine = np.linspace(0, 1, 400)
    xs = cs(fine) @ rest_points[:, 0]
    u = np.interp(np.asarray(at_x, float), xs, fine)   # the rest contours run in +x
    return cs(u).astype(np.float64)


@dataclass
class FaceFrame:
    """One posed face, renderer frame (mm)."""
    pose: np.ndarray          # 4x4 head pose (render frame)
    skin: np.ndarray          # (V,3) head skin, posed
    skin_n: np.ndarray        # (V,3)
    neck: np.ndarray
    neck_n: np.ndarray
    lips: np.ndarray          # (L,3) lip vertices, posed
    lips_n: np.ndarray
    mouth: np.ndarray         # (M,3) mouth interior fan, posed
    mouth_local: np.ndarray   # (M,3) the same, head frame (for teeth and tongue)
    brows: np.ndarray         # (2, 3, 3) brow points, posed
    teeth_upper_y: float      # head-frame y of the upper incisors' edge
    teeth_lower_y: float      # head-frame y of the lower incisors' edge (moves with the jaw)
    opening: float            # inner-lip gap at the middle (mm)


class FaceRig:
    """Built once: templates, skin weights. ``__call__(markers)`` -> FaceFrame."""

    N_LIP = 24     # samples along each lip
    N_CROSS = 6    # samples across each lip

    @classmethod
    def shared(cls) -> "FaceRig":
        """One rig per process: building the templates takes about a second, and a rig keeps no state."""
        return _shared_rig()

    def __init__(self):
        head = head_template()
        self.head = head
        self.neck0 = neck_template()
        self.torso = torso_template()
        self.hair = hair_template()
        self.ear = ear_template()
        self.eye = eye_template()
        self.head_normals = FastNormals(head.tri, len(head.pos))
        self.neck_normals = FastNormals(self.neck0.tri, len(self.neck0.pos))
        self.rigid = np.array(faceskel.RIGID)
        throat = np.array(faceskel.THROAT)
        face_ids = np.array([i for i in range(faceskel.N_MARKERS) if i not in set(throat)])
        self.face_ids = face_ids
        # side labels across the mouth slit
        mside = np.zeros(faceskel.N_MARKERS)
        for i, n in enumerate(faceskel.MARKERS):
            if n.startswith(("lip_up", "inner_up", "nasolabial", "nose")):
                mside[i] = 1
            elif n.startswith(("lip_lo", "inner_lo", "chin", "jaw_r4", "jaw_l4")):
                mside[i] = -1
        v = head.pos
        yline = (REST[IDX["inner_up_c"], 1] + REST[IDX["inner_lo_c"], 1]) / 2
        near_mouth = (np.abs(v[:, 0]) < 40) & (v[:, 2] > 60) & (v[:, 1] < -15) & (v[:, 1] > -75)
        vside = np.where(near_mouth, np.where(v[:, 1] > yline, 1.0, -1.0), 0.0)
        # open the mouth slit: the triangles joining the upper and the lower lip
        t = head.tri
        slit = (vside[t] > 0).any(1) & (vside[t] < 0).any(1) & (np.abs(v[t, 0]) < 26).all(1)
        head.tri = t[~slit]
        # the slit's rim is pinned to the inner lip contours every frame: the skin's opening is the mouth's
        rim = np.unique(t[slit])
        self.rim_up = rim[vside[rim] > 0]
        self.rim_lo = rim[vside[rim] < 0]
        self.c_rim_up = _curve_matrix(REST[_ids(INNER_UP)], None, at_x=v[self.rim_up, 0])
        self.c_rim_lo = _curve_matrix(REST[_ids(INNER_LO)], None, at_x=v[self.rim_lo, 0])
        self.head_normals = FastNormals(head.tri, len(head.pos))
        self.cavity = cavity_template()
        self.skin_w = MarkerSkin(v, REST[face_ids], sigma=11.0, vertex_side=vside,
                                 marker_side=mside[face_ids], falloff=25.0)
        self.neck_w = MarkerSkin(self.neck0.pos, REST[throat], sigma=18.0, falloff=30.0)
        self.throat = throat
        self.neck_follow = smoothstep(-215.0, -95.0, self.neck0.pos[:, 1]).astype(np.float32)[:, None]
        self.up_ids, self.lo_ids = _ids(UPPER_LIP), _ids(LOWER_LIP)
        self.iu_ids, self.il_ids = _ids(INNER_UP), _ids(INNER_LO)
        self.brow_ids = np.array([[IDX[f"brow_{s}{i}"] for i in (2, 1, 0)] for s in ("r",)] +
                                 [[IDX[f"brow_l{i}"] for i in (0, 1, 2)]])
        self.teeth_upper_y = float(REST[IDX["inner_up_c"], 1] - 2.5)
        self.lo_rest_y = float(REST[IDX["inner_lo_c"], 1])
        self.lip_tri = self._lip_triangles()
        self.lip_normals = FastNormals(self.lip_tri, 2 * self.N_LIP * self.N_CROSS)
        self.c_up, self.c_lo = (_curve_matrix(REST[i], self.N_LIP) for i in (self.up_ids, self.lo_ids))
        self.c_iu, self.c_il = (_curve_matrix(REST[i], self.N_LIP) for i in (self.iu_ids, self.il_ids))
        n = 2 * self.N_LIP
        fan = [(0, 1 + i, 1 + (i + 1) % n) for i in range(n)]
        self.mouth_tri = np.array(fan, np.uint32)

    # --- lips -------------------------------------------------------------
    def _lip_triangles(self) -> np.ndarray:
        g = grid_triangles(self.N_CROSS, self.N_LIP)
        k = self.N_CROSS * self.N_LIP
        return np.concatenate([g, g[:, ::-1] + k]).astype(np.uint32)

    def _lip(self, outer, inner, forward, sign, mo, mi):
        """Grid (N_CROSS, N_LIP, 3) from the outer contour (row 0) to the inner one (last row)."""
        o = mo @ outer
        i = mi @ inner
        k = np.linspace(0, 1, self.N_CROSS)[:, None, None]
        s = np.linspace(-1, 1, self.N_LIP)[None, :, None]
        g = o[None] * (1 - k) + i[None] * k
        bulge = 3.2 * np.sin(np.pi * np.clip(k * 1.15, 0, 1)) ** 0.8 * (1 - 0.65 * s ** 4)
        curl = -1.6 * smoothstep(0.75, 1.0, k)
        g = g + forward * (bulge + curl)
        # the lower lip fuller than the upper
        g = g + forward * (0.8 * (sign < 0) * np.sin(np.pi * k) * (1 - s ** 2))
        return g

    def __call__(self, markers) -> FaceFrame:
        m = to_render(np.asarray(markers, float))
        r, t = kabsch(REST[self.rigid], m[self.rigid])
        if not np.all(np.isfinite(r)):
            r, t = np.eye(3), np.zeros(3)
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = r, t
        local = (m - t) @ r            # markers in the head frame (rigid motion removed)
        skin_l = self.skin_w(local[self.face_ids])
        skin_l[self.rim_up] = self.c_rim_up @ local[self.iu_ids] - (0, 0, 1.0)
        skin_l[self.rim_lo] = self.c_rim_lo @ local[self.il_ids] - (0, 0, 1.0)
        skin = skin_l @ r.T.astype(np.float32) + t.astype(np.float32)
        # neck: follows the head near the jaw, the throat markers everywhere
        n0 = self.neck0.pos
        neck = n0 + self.neck_follow * ((n0 @ r.T.astype(np.float32) + t.astype(np.float32)) - n0)
        neck = neck + (self.neck_w(m[self.throat]) - n0)
        fwd = np.array([0.0, 0.0, 1.0])
        up = self._lip(local[self.up_ids], local[self.iu_ids], fwd, +1, self.c_up, self.c_iu)
        lo = self._lip(local[self.lo_ids], local[self.il_ids], fwd, -1, self.c_lo, self.c_il)
        lips_l = np.concatenate([up.reshape(-1, 3), lo.reshape(-1, 3)])
        lips = lips_l @ r.T + t
        lips = lips.astype(np.float32)
        lips_n = self.lip_normals(lips)
        # mouth interior: the inner contour, slightly behind the lips
        iu = self.c_iu @ local[self.iu_ids]
        il = self.c_il @ local[self.il_ids]
        ring = np.concatenate([iu, il[::-1]])
        ring[:, 2] -= 0.8
        centre = ring.mean(0)
        centre[2] -= 3.0
        mouth_l = np.concatenate([centre[None], ring])
        mouth = mouth_l @ r.T + t
        brows = local[self.brow_ids] + (0, 1.0, 1.8)
        brows = brows @ r.T + t
        opening = float(local[IDX["inner_up_c"], 1] - local[IDX["inner_lo_c"], 1])
        return FaceFrame(pose=pose.astype(np.float32), skin=skin.astype(np.float32),
                         skin_n=self.head_normals(skin), neck=neck.astype(np.float32),
                         neck_n=self.neck_normals(neck), lips=lips.astype(np.float32), lips_n=lips_n,
                         mouth=mouth.astype(np.float32), mouth_local=mouth_l.astype(np.float32),
                         brows=brows.astype(np.float32), teeth_upper_y=self.teeth_upper_y,
                         teeth_lower_y=float(local[IDX["inner_lo_c"], 1] + 0.5), opening=opening)


@lru_cache(maxsize=1)
def _shared_rig() -> FaceRig:
    return FaceRig()


def neutral_markers() -> np.ndarray:
    """The model's rest face (codec frame), for a head without articulation."""
    return faceskel.forward(faceskel.NEUTRAL)
