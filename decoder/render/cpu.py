"""The CPU fallback: the same cuer drawn without OpenGL (numpy + Pillow).

input/output: as ``Renderer.render`` (face markers, hand joint centres ->
(H, W, 4) uint8 RGBA), for a machine that has no libEGL.

Same rigs, meshes, camera and lights as the GL path, but flat-shaded
triangles drawn back to front (painter's algorithm, sorted by depth) with
Pillow at twice the size and reduced (2x2 supersampling). What it lacks:
per-pixel lighting, the procedural teeth and tongue (the mouth is a dark
cavity), the nails and the knuckle creases, the hand's outline, blinks, and
exact occlusion where surfaces cross (sorting is per triangle).
"""

from __future__ import annotations

import numpy as np

from .base import RendererBase
from .face import EYES
from .hand import MAT_BROW, MAT_SHIRT, hand_frame
from .meshes import capsule_template, palm_template
from .scene import Camera, Lights, material


def _shade(base, n, p, eye, li: Lights, spec, shin):
    """The GL fragment shader's lighting, per triangle (numpy): base (T,3), normals (T,3), centres (T,3)."""
    v = eye[None] - p
    v /= np.linalg.norm(v, axis=1, keepdims=True) + 1e-9
    back = (n * v).sum(1) < 0
    n = np.where(back[:, None], -n * 0.3 + v * 0.7, n)
    amb = np.array([0.85, 0.82, 0.80]) + (np.array([1.05, 1.05, 1.10]) - np.array([0.85, 0.82, 0.80])) * \
        (0.5 + 0.5 * n[:, 1:2])
    c = base * li.ambient * amb
    ldir, lint = li.directions(), li.intensities()
    for i in range(3):
        L = ldir[i]
        w = 0.0 if i == 2 else 0.35
        d = np.maximum(((n @ L) + w) / (1 + w), 0.0)
        h = L[None] + v
        h /= np.linalg.norm(h, axis=1, keepdims=True) + 1e-9
        s = np.maximum((n * h).sum(1), 0.0) ** shin * spec
        if i == 2:
            d = d ** 2 * (1 - np.maximum((n * v).sum(1), 0.0))
            s = 0.0 * s
        c = c + lint[i] * (base * d[:, None] + s[:, None])
    c = c / (1 + 0.15 * c)
    return (np.clip(c, 0, 1) ** (1 / 2.2) * 255 + 0.5).astype(np.uint8)


class CpuRenderer(RendererBase):
    """Settings here, poses to ``render``; no OpenGL needed."""

    def __init__(self, size=(360, 360), camera: Camera | None = None, lights: Lights | None = None,
                 supersample: int = 2):
        super().__init__(size, camera, lights)
        self.ss = int(supersample)
        self.aa = "ssaa%d" % (self.ss * self.ss) if self.ss > 1 else "none"
        self._cap, self._cap_tri = capsule_template(10, 2)
        self._palm = palm_template(18, 12)
        self._mat = {k: material(k) for k in ("skin", "hand", "lips", "mouth", "sclera", "iris", "brow", "hair",
                                               "shirt", "nail")}
        r = self.rig
        # per-vertex base colours that do not change: the head's hairline and cheeks, the eyes
        q = r.head.pos
        side = np.abs(np.arctan2(q[:, 0], q[:, 2])) / np.pi
        line = 58 - 30 * _ss(0.15, 0.40, side) - 70 * _ss(0.5, 0.9, side)
        hair = _ss(-1.2, 1.2, q[:, 1] - line)[:, None]
        skin = self._mat["skin"][0][None]
        blush = np.exp(-0.5 * (((np.abs(q[:, 0]) - 42) / 14) ** 2 + ((q[:, 1] + 20) / 12) ** 2))[:, None]
        base = skin * (1 - 0.35 * blush) + skin * np.array([1.05, 0.80, 0.78]) * 0.35 * blush
        self._head_col = base * (1 - hair) + self._mat["hair"][0][None] * hair
        d = r.eye.pos / np.linalg.norm(r.eye.pos, axis=1, keepdims=True)
        c = d[:, 2]
        eye = np.where((c > 0.955)[:, None], 0.01, np.where((c > 0.86)[:, None], self._mat["iris"][0][None],
                                                             self._mat["sclera"][0][None]))
        lid = d[:, 1] > 0.40 + 0.22 * d[:, 0] ** 2
        self._eye_col = np.where(lid[:, None], skin * 0.9, eye)

    # --- geometry of one frame -------------------------------------------------------
    def _capsules(self, rows):
        p0, p1, r0, r1, up = rows[:, 0:3], rows[:, 3:6], rows[:, 6], rows[:, 7], rows[:, 8:11]
        ax = p1 - p0
        L = np.linalg.norm(ax, axis=1, keepdims=True)
        a = ax / np.maximum(L, 1e-4)
        b = np.cross(up, a)
        b /= np.linalg.norm(b, axis=1, keepdims=True) + 1e-9
        u = np.cross(a, b)
        d, e = self._cap[:, :3], self._cap[:, 3]
        dirs = d[None, :, 0:1] * b[:, None] + d[None, :, 1:2] * u[:, None] + d[None, :, 2:3] * a[:, None]
        rad = r0[:, None] * (1 - e[None]) + r1[:, None] * e[None]
        pos = p0[:, None] * (1 - e[None, :, None]) + p1[:, None] * e[None, :, None] + rad[..., None] * dirs
        nv = len(self._cap)
        tri = (self._cap_tri[None] + nv * np.arange(len(rows))[:, None, None]).reshape(-1, 3)
        return pos.reshape(-1, 3), tri

    def render(self, face_markers=None, hand_points=None, camera: Camera | None = None,
               lights: Lights | None = None, blink: float = 0.0) -> np.ndarray:
        cam, li, ff = self._face_frame(face_markers, camera, lights)
        return self._raster(*self._scene(ff, hand_points), cam, li)

    def _scene(self, ff, hand_points):
        """The frame's triangles: (positions, triangles, vertex colours, (spec, shin) and (bias,
        two-sided) per triangle), the body, the face, the brows, the hand and the arm."""
        r = self.rig
        pose = ff.pose.astype(float)
        R, t = pose[:3, :3], pose[:3, 3]
        P, T, C, S, B = [], [], [], [], []   # positions, triangles, vertex colours, (spec, shin), (bias, two-sided)
        off = 0

        def add(pos, tri, col, spec=0.1, shin=18.0, bias=0.0, two_sided=False):
            nonlocal off
            pos = np.asarray(pos, float)
            col = np.broadcast_to(np.asarray(col, float), (len(pos), 3))
            P.append(pos)
            T.append(np.asarray(tri, np.int64) + off)
            C.append(col)
            S.append(np.tile((spec, shin), (len(tri), 1)))
            B.append(np.tile((bias, float(two_sided)), (len(tri), 1)))
            off += len(pos)

        m = self._mat
        add(r.torso.pos, r.torso.tri, m["shirt"][0], 0.06, 10)
        add(ff.neck, r.neck0.tri, m["skin"][0])
        add(ff.skin, r.head.tri, self._head_col)
        add(r.hair.pos @ R.T + t, r.hair.tri, m["hair"][0], 0.18, 16)
        add(r.cavity.pos @ R.T + t, r.cavity.tri, m["mouth"][0], 0.0, 1)
        add(ff.mouth, r.mouth_tri, m["mouth"][0] * 0.8, 0.0, 1, bias=2.5, two_sided=True)
        add(ff.lips, r.lip_tri, m["lips"][0], 0.25, 30, bias=3.5, two_sided=True)
        for c in EYES:
            add((r.eye.pos + c) @ R.T + t, r.eye.tri, self._eye_col, 0.5, 60)
        brows = []
        for side in ff.brows:
            for a, b, r0, r1 in ((side[0], side[1], 2.2, 3.0), (side[1], side[2], 3.0, 2.6)):
                brows.append(np.concatenate([a, b, [r0, r1], [0, 0, 1], [MAT_BROW]]))
        rows = np.array(brows)
        if hand_points is not None:
            hf = hand_frame(hand_points)
            rows = np.concatenate([hf.capsules.astype(float), rows])
            pm = hf.palm.astype(float)
            add(self._palm.pos @ pm[:3, :3].T + pm[:3, 3], self._palm.tri, m["hand"][0], 0.12, 20)
        pos, tri = self._capsules(rows)
        mats = np.repeat(rows[:, 11], len(self._cap))
        col = np.where((mats == MAT_SHIRT)[:, None], m["shirt"][0][None],
                       np.where((mats == MAT_BROW)[:, None], m["brow"][0][None], m["hand"][0][None]))
        add(pos, tri, col, 0.12, 20)
        pos = np.concatenate(P)
        tri = np.concatenate(T)
        col = np.concatenate(C)
        sp = np.concatenate(S)
        bias = np.concatenate(B)
        return pos, tri, col, sp, bias

    def _raster(self, pos, tri, col, sp, bias, cam: Camera, li: Lights) -> np.ndarray:
        """The triangles seen by the camera, flat-shaded, painted far to near (supersampled)."""
        from PIL import Image, ImageDraw
        W, H = self.width * self.ss, self.height * self.ss
        view, proj, eye = cam.matrices(self.width, self.height)
        ph = np.c_[pos, np.ones(len(pos))] @ (proj.astype(float) @ view.astype(float)).T
        ndc = ph[:, :3] / ph[:, 3:4]
        sx = (ndc[:, 0] * 0.5 + 0.5) * W
        sy = (0.5 - ndc[:, 1] * 0.5) * H
        depth = ph[:, 3]
        a, b, c3 = tri[:, 0], tri[:, 1], tri[:, 2]
        # back faces away (screen winding), and what lies outside the picture
        area = (sx[b] - sx[a]) * (sy[c3] - sy[a]) - (sx[c3] - sx[a]) * (sy[b] - sy[a])
        keep = ((area < 0) | (bias[:, 1] > 0)) & (ph[a, 3] > 0) & (ph[b, 3] > 0) & (ph[c3, 3] > 0)
        xs = np.stack([sx[a], sx[b], sx[c3]], 1)
        ys = np.stack([sy[a], sy[b], sy[c3]], 1)
        keep &= (xs.max(1) >= 0) & (xs.min(1) < W) & (ys.max(1) >= 0) & (ys.min(1) < H)
        tri, xs, ys, sp, bias = tri[keep], xs[keep], ys[keep], sp[keep], bias[keep]
        p0, p1, p2 = pos[tri[:, 0]], pos[tri[:, 1]], pos[tri[:, 2]]
        n = np.cross(p1 - p0, p2 - p0)
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
        cen = (p0 + p1 + p2) / 3
        base = col[tri].mean(1)
        rgb = np.empty((len(tri), 3), np.uint8)
        for s, sh in {tuple(v) for v in sp}:
            sel = (sp[:, 0] == s) & (sp[:, 1] == sh)
            rgb[sel] = _shade(base[sel], n[sel], cen[sel], eye.astype(float), li, s, sh)
        order = np.argsort(-(depth[tri].mean(1) - bias[:, 0]))
        img = Image.new("RGBA", (W, H), (0, 0, 0, 0))
        draw = ImageDraw.Draw(img)
        pts = np.stack([xs, ys], -1)[order].tolist()
        cols = rgb[order].tolist()
        for q, c in zip(pts, cols):
            draw.polygon([tuple(q[0]), tuple(q[1]), tuple(q[2])], fill=(c[0], c[1], c[2], 255))
        if self.ss > 1:
            img = img.reduce(self.ss)
        from .renderer import _unpremultiply
        return _unpremultiply(np.asarray(img).copy())


    def info(self) -> dict:
        return {"size": [self.width, self.height], "aa": self.aa, "renderer": "cpu (numpy + Pillow)"}


def _ss(e0, e1, x):
    t = np.clip((np.asarray(x, float) - e0) / (e1 - e0), 0, 1)
    return t * t * (3 - 2 * t)
