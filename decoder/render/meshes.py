"""Template meshes of the virtual cuer, and the skinning that moves them.

input: nothing for the templates (they are generated in code, in millimetres,
       in the head frame: x to the viewer's right = the cuer's left, y up,
       z out of the face toward the camera, origin in the middle of the head
       at eye level); per frame, the 63 face markers and the hand joints;
output: float32 vertex arrays (positions, normals) and uint32 triangle index
       arrays that ``renderer.py`` uploads, plus per-instance arrays for the
       hand's capsules.

The skin of the head and neck is a dense template (a few thousand vertices)
deformed by the markers with normalized Gaussian radial basis functions
(``MarkerSkin``): a vertex moves with the markers near it, never across the
mouth slit (upper-lip vertices ignore lower-lip and jaw markers and the
other way round). The face's own templates and the lips are in ``face.py``;
the hand is drawn as tapered capsules between joints (``capsule_template``,
instanced on the GPU) and a rounded palm slab (``palm_template``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# --------------------------------------------------------------------------
# basic shapes


def uv_sphere(n_lon: int, n_lat: int, front_bias: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit sphere: directions (V,3), (u, v) in [0,1]^2 (V,2), triangles (T,3).

    Poles are rings of coincident vertices so the grid stays regular; the
    seam is at the back (-z). front_bias in [0, 1) puts more meridians in
    front (+z) than behind.
    """
    u = np.linspace(0, 1, n_lon + 1)
    u = u + front_bias * np.sin(2 * np.pi * u) / (2 * np.pi)   # denser around u = 1/2 (the front)
    lon = 2 * np.pi * u + np.pi   # the seam at the back
    lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat + 1)
    lo, la = np.meshgrid(lon, lat)  # (n_lat+1, n_lon+1)
    d = np.stack([np.cos(la) * np.sin(lo), np.sin(la), np.cos(la) * np.cos(lo)], -1).reshape(-1, 3)
    uv = np.stack([(lo - np.pi) / (2 * np.pi), (la + np.pi / 2) / np.pi], -1).reshape(-1, 2)
    return d, uv, grid_triangles(n_lat + 1, n_lon + 1)


def grid_triangles(rows: int, cols: int) -> np.ndarray:
    """Two triangles per cell of a rows x cols vertex grid (row-major), CCW seen from outside."""
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel()
    b, cc, d = a + 1, a + cols, a + cols + 1
    return np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, cc], -1)]).astype(np.uint32)


def vertex_normals(pos: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V,3) float32."""
    p0, p1, p2 = pos[tri[:, 0]], pos[tri[:, 1]], pos[tri[:, 2]]
    fn = np.cross(p1 - p0, p2 - p0)
    n = np.zeros_like(pos)
    for k in range(3):
        np.add.at(n, tri[:, k], fn)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    lone = np.where(ln[:, 0] < 1e-9)[0]              # only in degenerate triangles (a pole's seam)
    if len(lone):
        d = ((pos[lone, None, :] - pos[None, :, :]) ** 2).sum(-1)
        d[:, lone] = np.inf
        near = np.argmin(d, axis=1)                  # take the nearest proper vertex's normal
        n[lone], ln[lone] = n[near], ln[near]
    n /= ln + 1e-12
    return n.astype(np.float32)


class FastNormals:
    """Vertex normals for a fixed triangle list, recomputed every frame cheaply (sparse sums)."""

    def __init__(self, tri: np.ndarray, n_vertices: int):
        from scipy import sparse
        self.tri = tri.astype(np.int64)
        rows = self.tri.T.ravel()
        cols = np.tile(np.arange(len(tri)), 3)
        self.m = sparse.csr_matrix((np.ones(len(rows), np.float32), (rows, cols)), shape=(n_vertices, len(tri)))
        #: for a vertex whose triangles are all degenerate (a pole's seam), a neighbour's normal
        self.fill = None

    def __call__(self, pos: np.ndarray) -> np.ndarray:
        t = self.tri
        p0 = pos[t[:, 0]]
        fn = np.cross(pos[t[:, 1]] - p0, pos[t[:, 2]] - p0)
        n = self.m @ fn
        ln = np.sqrt((n * n).sum(1, keepdims=True))
        if self.fill is None:
            lone = np.where(ln[:, 0] < 1e-9)[0]
            d = ((pos[lone, None, :] - pos[None, :, :]) ** 2).sum(-1)
            d[:, lone] = np.inf
            self.fill = (lone, np.argmin(d, axis=1)) if len(lone) else (lone, lone)
        lone, near = self.fill
        n[lone], ln[lone] = n[near], ln[near]
        n /= ln + 1e-12
        return n.astype(np.float32)


def smoothstep(e0, e1, x):
    t = np.clip((np.asarray(x, float) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def gauss2(x, y, cx, cy, sx, sy):
    return np.exp(-0.5 * (((x - cx) / sx) ** 2 + ((y - cy) / sy) ** 2))


@dataclass
class Mesh:
    pos: np.ndarray   # (V,3) float32
    nrm: np.ndarray   # (V,3) float32
    tri: np.ndarray   # (T,3) uint32

    @property
    def n_triangles(self) -> int:
        return len(self.tri)


def make_mesh(pos, tri) -> Mesh:
    pos = np.asarray(pos, np.float32)
    return Mesh(pos, vertex_normals(pos, tri), np.asarray(tri, np.uint32))


# --------------------------------------------------------------------------
# skinning the template with the markers


class MarkerSkin:
    """Template vertices follow the markers: v = v0 + W @ (m - m0).

    W are normalized Gaussian weights (rows sum to <= 1: far from every marker
    a vertex stays put), with a sharp cut across the mouth slit: markers and
    vertices carry a side label (+1 upper face, -1 lower lip and jaw, 0
    either) and a vertex ignores markers of the opposite side.
    """

    def __init__(self, vertices: np.ndarray, markers0: np.ndarray, sigma: float = 16.0,
                 vertex_side: np.ndarray | None = None, marker_side: np.ndarray | None = None,
                 falloff: float = 45.0):
        v = np.asarray(vertices, float)
        m = np.asarray(markers0, float)
        d2 = ((v[:, None, :] - m[None, :, :]) ** 2).sum(-1)
        w = np.exp(-0.5 * d2 / sigma ** 2)
        if vertex_side is not None and marker_side is not None:
            opposite = (vertex_side[:, None] * marker_side[None, :]) < 0
            w[opposite] = 0.0
        s = w.sum(1, keepdims=True)
        # normalize near the markers, fade to zero far from all of them
        dmin = np.sqrt(np.where(w > 0, d2, np.inf).min(1))
        fade = np.exp(-0.5 * (np.maximum(dmin - sigma, 0) / falloff) ** 2)
        self.w = (w / np.maximum(s, 1e-12) * fade[:, None]).astype(np.float32)
        self.v0 = v.astype(np.float32)
        self.m0 = m.astype(np.float32)

    def __call__(self, markers: np.ndarray) -> np.ndarray:
        return self.v0 + self.w @ (np.asarray(markers, np.float32) - self.m0)


# --------------------------------------------------------------------------
# the hand: capsules between joints


def capsule_template(n_around: int = 12, n_half: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Unit sphere split at its equator into two hemispheres.

    Returns vertices (V,4): local direction (x, y, z along the bone) and the
    end it belongs to (0 = start, 1 = end), and triangles. The vertex shader
    puts end-0 vertices on a sphere of radius r0 at p0 and end-1 vertices on a
    sphere of radius r1 at p1: the equator's two copies make the tube.
    """
    lat = np.concatenate([np.linspace(-np.pi / 2, 0, n_half + 1), np.linspace(0, np.pi / 2, n_half + 1)])
    end = np.concatenate([np.zeros(n_half + 1), np.ones(n_half + 1)])
    lon = np.linspace(0, 2 * np.pi, n_around + 1)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    e = np.repeat(end[:, None], n_around + 1, 1)
    d = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la), e], -1).reshape(-1, 4)
    tri = grid_triangles(len(lat), n_around + 1)
    return d.astype(np.float32), tri


def palm_template(n_lon: int = 28, n_lat: int = 18) -> Mesh:
    """The palm in its own frame: x across (index at -x... +x little), y from the wrist (0) to the
    knuckles (1), z out of the back of the hand; unit-ish sizes scaled by the renderer."""
    d, _, tri = uv_sphere(n_lon, n_lat)
    e = 0.45
    sx = np.sign(d[:, 0]) * np.abs(d[:, 0]) ** e
    sy = np.sign(d[:, 1]) * np.abs(d[:, 1]) ** 0.6
    sz = np.sign(d[:, 2]) * np.abs(d[:, 2]) ** 0.8
    y = 0.5 + 0.5 * sy
    x = 0.5 * sx * (0.80 + 0.20 * y)       # narrower at the wrist
    z = 0.5 * sz * (1.0 - 0.25 * y)        # thinner at the knuckles
    z = z + 0.12 * (1 - (2 * x) ** 2) * (sz > 0) * 0.5   # the back of the hand slightly domed
    return make_mesh(np.stack([x, y, z], 1), tri)
