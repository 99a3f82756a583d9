"""The renderer: face markers and hand joints in, an RGBA picture of the cuer out.

    r = Renderer(size=(360, 360))
    rgba = r.render(face_markers, hand_points)      # (H, W, 4) uint8, straight alpha

input: the 63 face markers (``codec.cuer.faceskel`` order, mm, codec frame)
       and the hand's joint centres (``codec.cuer.handskel.POINTS`` order, mm,
       same frame), one frame at a time;
output: an (H, W, 4) uint8 RGBA picture, transparent around the cuer, for
       overlay on the programme (``composite`` puts it on a plain colour).

Drawing: moderngl (OpenGL 3.3 core) on a headless EGL context, 4x MSAA, one
pass per material, depth-tested so that the hand in front of the face hides
it and the face hides the fingers behind it. The mouth interior (dark
cavity, teeth, tongue) and the lips are drawn just in front of the skin
(a view-space depth bias), the hand gets a soft dark outline (inverted hull)
so that each finger reads against the face. Settings go to the constructor,
data to ``render``.
"""

from __future__ import annotations

import numpy as np

from .base import RendererBase
from .face import EYES
from .gl import GLUnavailable, collect, shared_context
from .hand import MAT_BROW, hand_frame
from .meshes import capsule_template, palm_template
from .scene import BACKGROUND, HAND_DORSAL_TINT, HAND_PALMAR_TINT, Camera, Lights, material

_LIGHTING = """
uniform vec3 u_eye; uniform vec3 u_ldir[3]; uniform vec3 u_lint; uniform float u_amb;
""" + """vec3 shade(vec3 base, vec3 N, float spec, float shin) {
    vec3 V = normalize(u_eye - v_pos);
    if (dot(N, V) < 0.0) N = -N * 0.3 + V * 0.7;
    vec3 c = base * u_amb * mix(vec3(0.85, 0.82, 0.80), vec3(1.05, 1.05, 1.10), 0.5 + 0.5 * N.y);
    for (int i = 0; i < 3; i++) {
        vec3 L = u_ldir[i];
        float w = i == 2 ? 0.0 : 0.35;
        float d = max((dot(N, L) + w) / (1.0 + w), 0.0);
        vec3 H = normalize(L + V);
        float s = pow(max(dot(N, H), 0.0), shin) * spec;
        if (i == 2) { d = pow(d, 2.0) * (1.0 - max(dot(N, V), 0.0)); s = 0.0; }
        c += u_lint[i] * (base * d + vec3(s));
    }
    return c;
}

"""

_VS_MESH = """
#version 330
uniform mat4 u_vp; uniform mat4 u_model; uniform mat3 u_nmat; uniform float u_bias;
uniform float u_inflate; uniform int u_gouraud; uniform vec3 u_color; uniform float u_spec; uniform float u_shin;
uniform int u_use_ref;
in vec3 in_pos; in vec3 in_nrm; in vec3 in_ref;
out vec3 v_pos; out vec3 v_nrm; out vec3 v_local; out vec4 v_aux; out vec3 v_lit;
""" + _LIGHTING + """
void main() {
    vec3 lp = in_pos + in_nrm * u_inflate;
    vec4 w = u_model * vec4(lp, 1.0);
    v_pos = w.xyz; v_nrm = normalize(u_nmat * in_nrm); v_local = u_use_ref == 1 ? in_ref : in_pos; v_aux = vec4(0.0);
    v_lit = u_gouraud == 1 ? shade(u_color, v_nrm, u_spec, u_shin) : vec3(0.0);
    vec3 p = w.xyz;
    if (u_bias != 0.0) p += normalize(u_eye - p) * u_bias;
    gl_Position = u_vp * vec4(p, 1.0);
}
"""

_VS_CAPSULE = """
#version 330
uniform mat4 u_vp; uniform vec3 u_eye; uniform float u_inflate;
in vec4 in_d;
in vec3 i_p0; in vec3 i_p1; in vec2 i_r; in vec3 i_up; in float i_mat;
out vec3 v_pos; out vec3 v_nrm; out vec3 v_local; out vec4 v_aux; out vec3 v_lit;
void main() {
    v_lit = vec3(0.0);
    vec3 ax = i_p1 - i_p0; float L = length(ax);
    vec3 a = L > 1e-4 ? ax / L : vec3(0.0, 1.0, 0.0);
    vec3 b = cross(i_up, a);
    if (length(b) < 1e-4) b = cross(vec3(0.0, 0.0, 1.0), a);
    b = normalize(b); vec3 u = cross(a, b);
    vec3 dir = in_d.x * b + in_d.y * u + in_d.z * a;
    float e = in_d.w;
    float r = mix(i_r.x, i_r.y, e);
    // a tapered tube's side normal leans toward the thin end
    float k = L > 1e-4 ? (i_r.x - i_r.y) / L : 0.0;
    vec3 n = normalize(dir + a * k * (1.0 - abs(in_d.z)));
    vec3 p = mix(i_p0, i_p1, e) + (r + u_inflate) * dir;
    v_pos = p; v_nrm = n; v_local = vec3(in_d.y, in_d.z, e); v_aux = vec4(i_mat, L, r, 0.0);
    gl_Position = u_vp * vec4(p, 1.0);
}
"""

_FS = """
#version 330
uniform vec3 u_color; uniform float u_spec; uniform float u_shin;
uniform int u_mode;            // 0 plain, 1 face skin, 2 eye, 3 mouth, 4 capsule, 5 flat (outline)
uniform vec3 u_palette[5];     // capsule materials: skin, shirt, last phalanx, brow, middle phalanx
uniform vec3 u_teeth; uniform vec3 u_tongue; uniform vec3 u_nail; uniform vec3 u_iris;
uniform vec4 u_mouthp;         // upper teeth edge y, lower teeth edge y, opening, -
uniform vec3 u_gaze; uniform vec3 u_skin; uniform float u_lid; uniform vec3 u_hair;
uniform vec3 u_palmar; uniform vec3 u_dorsal; uniform vec3 u_nailedge;
in vec3 v_pos; in vec3 v_nrm; in vec3 v_local; in vec4 v_aux; in vec3 v_lit;
out vec4 f_color;
""" + _LIGHTING + """

void main() {
    vec3 N = normalize(v_nrm);
    vec3 base = u_color; float spec = u_spec; float shin = u_shin;
    if (u_mode == 5) { f_color = vec4(pow(u_color, vec3(1.0 / 2.2)), 1.0); return; }
    if (u_mode == 6) { vec3 g = v_lit / (1.0 + 0.15 * v_lit); f_color = vec4(pow(clamp(g, 0.0, 1.0), vec3(1.0 / 2.2)), 1.0); return; }
    if (u_mode == 1) {
        // the template's rest coordinates: warmth on the cheeks and the nose, nostrils, eye sockets
        vec3 q = v_local;
        float blush = exp(-0.5 * (pow((abs(q.x) - 42.0) / 14.0, 2.0) + pow((q.y + 20.0) / 12.0, 2.0)))
                    + 0.6 * exp(-0.5 * (pow(q.x / 8.0, 2.0) + pow((q.y + 4.0) / 7.0, 2.0)));
        base = mix(base, base * vec3(1.05, 0.80, 0.78), 0.35 * clamp(blush, 0.0, 1.0));
        float nost = exp(-0.5 * (pow((abs(q.x) - 6.0) / 2.6, 2.0) + pow((q.y + 13.5) / 1.6, 2.0)));
        base *= 1.0 - 0.55 * nost * step(95.0, q.z);
        float sock = exp(-0.5 * pow((length(vec2(abs(q.x) - 31.0, (q.y - 19.0) * 1.25)) - 14.5) / 3.5, 2.0)) * step(12.0, q.y);
        base *= 1.0 - 0.12 * sock;
        // the hairline (face.py _hairline): the skin above it is hair-coloured, the shell gives the volume
        float side = abs(atan(q.x, q.z)) / 3.14159265;
        float line = 58.0 - 30.0 * smoothstep(0.15, 0.40, side) - 70.0 * smoothstep(0.5, 0.9, side)
                   - 6.0 * exp(-0.5 * pow((q.x - 12.0) / 14.0, 2.0)) * step(side, 0.2);
        float hair = smoothstep(line - 1.2, line + 1.2, q.y);
        base = mix(base, u_hair, hair);
        spec = mix(spec, 0.18, hair); shin = mix(shin, 16.0, hair);
        float lipline = exp(-0.5 * pow((abs(q.x) - 27.0) / 2.5, 2.0)) * exp(-0.5 * pow((q.y + 42.0) / 5.0, 2.0));
        base *= 1.0 - 0.25 * lipline;
    } else if (u_mode == 2) {
        vec3 d = normalize(v_local);
        float c = dot(d, u_gaze);
        if (c > 0.955) base = vec3(0.01);                              // pupil
        else if (c > 0.86) base = u_iris * (0.7 + 0.6 * (c - 0.86) / 0.1);  // iris
        else base = u_color * (0.80 + 0.20 * smoothstep(0.0, 0.8, c));
        spec = 0.6; shin = 90.0;
        // eyelids drawn on the ball: the upper lid with its lashes, the lower lid
        float lid = 0.40 + 0.22 * d.x * d.x - u_lid;
        if (d.y > lid) { base = u_skin * (0.92 - 0.1 * smoothstep(lid, lid + 0.3, d.y)); spec = 0.08; shin = 16.0; }
        else if (d.y > lid - 0.10) { base = vec3(0.02, 0.012, 0.01); spec = 0.1; }
        float low = -0.55 + 0.2 * d.x * d.x;
        if (d.y < low) { base = u_skin * 0.95; spec = 0.08; shin = 16.0; }
        else if (d.y < low + 0.05) base = mix(base, u_skin * 0.6, 0.6);
    } else if (u_mode == 3) {
        float x = v_local.x, y = v_local.y;
        float up = u_mouthp.x, lo = u_mouthp.y, open = u_mouthp.z;
        vec3 cav = u_color;
        float depth = clamp(1.0 - abs(x) / 22.0, 0.0, 1.0);
        base = cav * (0.6 + 0.8 * (1.0 - depth));
        spec = 0.0;
        float ax = abs(x);
        // tongue: visible when the jaw is well open, behind the lower teeth
        float ty = lo + 1.5 + 0.12 * open;
        if (open > 7.0 && pow(x / 17.0, 2.0) + pow((y - (lo - 1.0)) / max(ty - lo + 1.0, 1.0), 2.0) < 1.0) {
            base = u_tongue * (0.75 + 0.25 * depth); spec = 0.25;
        }
        // teeth: the upper incisors hang from the skull, the lower ones ride on the jaw
        float gap = 0.0;
        float tx = ax < 8.5 ? fract(ax / 8.5) : fract((ax - 8.5) / 6.5);
        gap = smoothstep(0.0, 0.08, tx) * smoothstep(1.0, 0.92, tx);
        float bump = 0.8 * sqrt(max(0.0, 1.0 - pow(2.0 * tx - 1.0, 2.0)));
        if (open > 1.8 && ax < 21.0 && y > up - bump) { base = u_teeth * (0.55 + 0.45 * gap) * (1.0 - 0.45 * smoothstep(8.0, 21.0, ax)); spec = 0.4; }
        if (open > 1.8 && ax < 17.0 && y < lo + 0.6 * bump && y > lo - 9.0) { base = u_teeth * (0.5 + 0.4 * gap) * (0.92 - 0.45 * smoothstep(6.0, 17.0, ax)); spec = 0.3; }
        N = normalize(u_eye - v_pos);
    } else if (u_mode == 4) {
        int m = int(v_aux.x + 0.5);
        base = u_palette[m];
        float dorsal = v_local.x, axial = v_local.y, along = v_local.z;
        if (m == 2 || m == 4) {
            base = u_palette[0];
            // the knuckle's creases on the back of the finger, at the joint this phalanx starts from
            float near = (1.0 - smoothstep(0.0, 0.16, along)) * smoothstep(-0.45, -0.1, axial);
            float lines = 0.5 + 0.5 * cos(along * 90.0 + axial * 8.0);
            base *= 1.0 - 0.20 * near * smoothstep(0.25, 0.7, dorsal) * (0.6 + 0.4 * lines);
            base = mix(base, base * vec3(1.04, 0.90, 0.88), 0.5 * near * smoothstep(0.2, 0.8, dorsal));
        }
        if (m == 0 || m == 2 || m == 4) {
            // the back of the hand a shade darker than the palm's side (scene.HAND_*_TINT)
            base *= mix(u_palmar, u_dorsal, smoothstep(-0.35, 0.35, dorsal));
        }
        if (m == 2) {
            // the nail: a pale, glossy plate on the back of the last phalanx, with a darker rim
            float nail = smoothstep(0.42, 0.52, dorsal) * smoothstep(0.30, 0.42, along) * (1.0 - smoothstep(0.55, 0.7, axial));
            base = mix(base, u_nail, nail);
            base = mix(base, u_nailedge, nail * smoothstep(0.40, 0.58, axial));   // its free edge, whiter
            base *= 1.0 - 0.25 * (smoothstep(0.36, 0.44, dorsal) - smoothstep(0.44, 0.52, dorsal)) * step(0.3, along);
            spec = mix(spec, 0.45, nail); shin = mix(shin, 60.0, nail);
            // the fingertip a little pinker
            base = mix(base, base * vec3(1.03, 0.9, 0.9), 0.4 * smoothstep(0.2, 0.9, axial) * step(0.99, along));
        }
        if (m == 1) { spec = 0.05; shin = 8.0; }
        if (m == 3) { spec = 0.02; }
    }
    vec3 c = shade(base, N, spec, shin);
    c = c / (1.0 + 0.15 * c);                 // gentle tone mapping
    f_color = vec4(pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)), 1.0);
}
"""


_VS_QUAD = """
#version 330
out vec2 v_uv;
void main() {
    vec2 p = vec2(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0);
    v_uv = 0.5 * p + 0.5;
    gl_Position = vec4(p, 0.0, 1.0);
}
"""

# FXAA (after T. Lottes' FXAA, the reduced "PC console" variant): edges found from luma,
# silhouettes against the transparent background from alpha
_FS_FXAA = """
#version 330
uniform sampler2D u_tex; uniform vec2 u_px;
in vec2 v_uv; out vec4 f_color;
float lum(vec4 c) { return dot(c.rgb, vec3(0.299, 0.587, 0.114)) + 0.5 * c.a; }
void main() {
    vec4 cM = texture(u_tex, v_uv);
    float lM = lum(cM);
    float lNW = lum(texture(u_tex, v_uv + vec2(-1.0, -1.0) * u_px));
    float lNE = lum(texture(u_tex, v_uv + vec2(1.0, -1.0) * u_px));
    float lSW = lum(texture(u_tex, v_uv + vec2(-1.0, 1.0) * u_px));
    float lSE = lum(texture(u_tex, v_uv + vec2(1.0, 1.0) * u_px));
    float lMin = min(lM, min(min(lNW, lNE), min(lSW, lSE)));
    float lMax = max(lM, max(max(lNW, lNE), max(lSW, lSE)));
    if (lMax - lMin < max(0.03, lMax * 0.08)) { f_color = cM; return; }
    vec2 dir = vec2(-((lNW + lNE) - (lSW + lSE)), (lNW + lSW) - (lNE + lSE));
    float reduce = max((lNW + lNE + lSW + lSE) * 0.03125, 1.0 / 128.0);
    float rcp = 1.0 / (min(abs(dir.x), abs(dir.y)) + reduce);
    dir = clamp(dir * rcp, vec2(-8.0), vec2(8.0)) * u_px;
    vec4 a = 0.5 * (texture(u_tex, v_uv + dir * (1.0 / 3.0 - 0.5)) + texture(u_tex, v_uv + dir * (2.0 / 3.0 - 0.5)));
    vec4 b = 0.5 * a + 0.25 * (texture(u_tex, v_uv - dir * 0.5) + texture(u_tex, v_uv + dir * 0.5));
    float lB = lum(b);
    f_color = (lB < lMin || lB > lMax) ? a : b;
}
"""

#: anti-aliasing methods: 4x multisampling, or one FXAA pass over a plain render
AA_METHODS = ("msaa", "fxaa", "none")

#: the hand's outline (mm): each finger reads against the face
OUTLINE_MM = 1.1


def _mvp(view, proj):
    return (proj @ view).astype(np.float32)


class Renderer(RendererBase):
    """Draws the cuer. Settings (size, samples, camera, lights) here; poses to ``render``."""

    def __init__(self, size: tuple[int, int] = (360, 360), aa: str = "fxaa", samples: int = 4,
                 camera: Camera | None = None, lights: Lights | None = None):
        super().__init__(size, camera, lights)
        from .scene import MATERIALS
        self._mat = {n: (tuple(float(c) for c in material(n)[0]), material(n)[1], material(n)[2]) for n in MATERIALS}
        self._palette = np.array([material("hand")[0], material("shirt")[0], material("hand")[0],
                                  material("brow")[0], material("hand")[0]], np.float32)
        self.ctx = shared_context()
        ctx = self.ctx
        collect(ctx)              # what earlier renderers of this thread left, freed in its own context
        if aa not in AA_METHODS:
            raise ValueError(f"anti-aliasing {aa!r} is not one of {', '.join(AA_METHODS)}")
        self.aa = aa
        samples = samples if aa == "msaa" else 0
        self.samples = samples
        #: hair, ears, neck and torso are lit per vertex (6) or per pixel (0)
        self.big_mode = 6
        #: thickness of the hand's dark outline (mm of the hull's inflation)
        self.outline_mm = OUTLINE_MM
        wh = (self.width, self.height)
        if aa == "msaa":
            color = ctx.renderbuffer(wh, 4, samples=samples)
        else:
            color = self._scene_tex = ctx.texture(wh, 4)
            self._scene_tex.filter = (ctx.LINEAR, ctx.LINEAR)
            self._scene_tex.repeat_x = self._scene_tex.repeat_y = False
        self.fbo_ms = ctx.framebuffer(color_attachments=[color],
                                      depth_attachment=ctx.depth_renderbuffer(wh, samples=samples))
        self.fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(wh, 4)])
        if aa == "fxaa":
            self.p_fxaa = ctx.program(vertex_shader=_VS_QUAD, fragment_shader=_FS_FXAA)
            self.p_fxaa["u_px"].value = (1.0 / self.width, 1.0 / self.height)
            self._quad = ctx.vertex_array(self.p_fxaa, [])
        self.p_mesh = ctx.program(vertex_shader=_VS_MESH, fragment_shader=_FS)
        self.p_caps = ctx.program(vertex_shader=_VS_CAPSULE, fragment_shader=_FS)
        self._static = {}
        rig = self.rig
        for name, mesh in (("torso", rig.torso), ("hair", rig.hair), ("ear", rig.ear), ("eye", rig.eye),
                           ("palm", palm_template())):
            self._static[name] = self._vao_static(mesh)
        # dynamic meshes: head skin, neck, lips, mouth
        self._dyn = {}
        for name, n_vert, tri in (("neck", len(rig.neck0.pos), rig.neck0.tri),
                                  ("lips", rig.N_LIP * rig.N_CROSS * 2, rig.lip_tri),
                                  ("mouth", 2 * rig.N_LIP + 1, rig.mouth_tri)):
            self._dyn[name] = self._vao_dynamic(n_vert, tri)
        vbo = ctx.buffer(reserve=len(rig.head.pos) * 24, dynamic=True)
        ref = ctx.buffer(rig.head.pos.astype(np.float32).tobytes())
        ibo = ctx.buffer(rig.head.tri.astype(np.uint32).tobytes())
        self._dyn["head"] = (vbo, ctx.vertex_array(self.p_mesh, [(vbo, "3f 3f", "in_pos", "in_nrm"),
                                                                  (ref, "3f", "in_ref")], ibo))
        self._static["cavity"] = self._vao_static(rig.cavity)
        d, tri = capsule_template()
        self._cap_vbo = ctx.buffer(d.tobytes())
        self._cap_ibo = ctx.buffer(tri.astype(np.uint32).tobytes())
        self._cap_inst = ctx.buffer(reserve=64 * 12 * 4, dynamic=True)
        self._cap_vao = ctx.vertex_array(
            self.p_caps, [(self._cap_vbo, "4f", "in_d"),
                          (self._cap_inst, "3f 3f 2f 3f 1f/i", "i_p0", "i_p1", "i_r", "i_up", "i_mat")],
            self._cap_ibo)

    # --- GL resources ---------------------------------------------------------
    def _vao_static(self, mesh):
        data = np.hstack([mesh.pos, mesh.nrm]).astype(np.float32)
        vbo = self.ctx.buffer(data.tobytes())
        ibo = self.ctx.buffer(mesh.tri.astype(np.uint32).tobytes())
        return self.ctx.vertex_array(self.p_mesh, [(vbo, "3f 3f", "in_pos", "in_nrm")], ibo)

    def _vao_dynamic(self, n_vert, tri):
        vbo = self.ctx.buffer(reserve=n_vert * 24, dynamic=True)
        ibo = self.ctx.buffer(np.asarray(tri, np.uint32).tobytes())
        return vbo, self.ctx.vertex_array(self.p_mesh, [(vbo, "3f 3f", "in_pos", "in_nrm")], ibo)

    def _set(self, prog, **kw):
        for k, v in kw.items():
            if k in prog:
                u = prog[k]
                if isinstance(v, np.ndarray):
                    u.write(np.ascontiguousarray(v, np.float32).T.tobytes() if v.ndim == 2 else v.astype(np.float32).tobytes())
                else:
                    u.value = v

    def _material(self, prog, name, mode=0):
        col, spec, shin = self._mat[name]
        prog["u_color"].value = col
        if "u_spec" in prog:
            prog["u_spec"].value = spec
            prog["u_shin"].value = shin
        prog["u_mode"].value = mode

    # --- drawing --------------------------------------------------------------
    def render(self, face_markers=None, hand_points=None, camera: Camera | None = None,
               lights: Lights | None = None, blink: float = 0.0) -> np.ndarray:
        """One frame: (63,3) face markers, hand joint centres (or None: no hand). -> (H,W,4) uint8.

        blink: 0 (eyes open) to 1 (shut); the markers carry no eyelids, so the caller's clock does."""
        cam, li, ff = self._face_frame(face_markers, camera, lights)
        self._begin(cam, li)
        # front to back, so that the depth test spares the shading of hidden pixels
        self._draw_hand(hand_frame(hand_points) if hand_points is not None else None, ff)
        self._draw_face(ff, blink)
        # 3. the neck and the shoulders
        self._draw_dyn("neck", ff.neck, ff.neck_n, "skin", mode=self.big_mode)
        self._draw_static("torso", np.eye(4, dtype=np.float32), "shirt", mode=self.big_mode)
        return self._resolve()

    def _begin(self, cam: Camera, li: Lights) -> None:
        """The multisampled target cleared, the camera and the lights given to both programs."""
        view, proj, eye = cam.matrices(self.width, self.height)
        vp = _mvp(view, proj)
        ctx = self.ctx
        collect(ctx)
        self.fbo_ms.use()
        ctx.viewport = (0, 0, self.width, self.height)
        ctx.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE)
        ctx.cull_face = "back"
        ldir, lint = li.directions(), li.intensities()
        eye3 = tuple(float(v) for v in eye)
        for prog in (self.p_mesh, self.p_caps):
            prog["u_vp"].write(vp.T.tobytes())
            prog["u_eye"].value = eye3
            prog["u_ldir"].write(ldir.tobytes())
            prog["u_lint"].value = tuple(lint)
            prog["u_amb"].value = li.ambient
            if "u_inflate" in prog:
                prog["u_inflate"].value = 0.0

    def _draw_static(self, name, model, mat, mode=0, nmat=None, bias=0.0) -> None:
        """A fixed mesh (``self._static``) placed by a 4x4 model matrix."""
        pm = self.p_mesh
        pm["u_gouraud"].value = 1 if mode == 6 else 0
        pm["u_model"].write(model.T.astype(np.float32).tobytes())
        nm = model[:3, :3] if nmat is None else nmat
        pm["u_nmat"].write(np.ascontiguousarray(nm, np.float32).T.tobytes())
        pm["u_bias"].value = bias
        self._material(pm, mat, mode)
        self._static[name].render()

    def _draw_dyn(self, name, pos, nrm, mat, mode=0, bias=0.0) -> None:
        """A mesh whose vertices move each frame (``self._dyn``), given in the renderer's frame."""
        pm = self.p_mesh
        pm["u_gouraud"].value = 1 if mode == 6 else 0
        vbo, vao = self._dyn[name]
        vbo.write(np.hstack([pos, nrm]).astype(np.float32).tobytes())
        pm["u_model"].write(np.eye(4, dtype=np.float32).tobytes())
        pm["u_nmat"].write(np.eye(3, dtype=np.float32).tobytes())
        pm["u_bias"].value = bias
        self._material(pm, mat, mode)
        vao.render()

    def _draw_hand(self, hf, ff) -> None:
        """1. The hand and the arm (capsules, outlined), the brows with them (``hf`` None: no hand)."""
        ctx, pm, pc = self.ctx, self.p_mesh, self.p_caps
        caps = [self._brow_caps(ff.brows)]
        n_hand = 0
        if hf is not None:
            caps.insert(0, hf.capsules)
            n_hand = hf.n_hand
        caps = np.concatenate(caps).astype(np.float32)
        pc["u_palette"].write(self._palette.tobytes())
        pc["u_nail"].value = self._mat["nail"][0]
        pc["u_nailedge"].value = self._mat["nail_edge"][0]
        pc["u_palmar"].value = HAND_PALMAR_TINT
        pc["u_dorsal"].value = HAND_DORSAL_TINT
        self._cap_inst.orphan(len(caps) * 48)
        self._cap_inst.write(caps.tobytes())
        self._material(pc, "hand", 4)
        self._cap_vao.render(instances=len(caps))
        if hf is not None:
            self._draw_static("palm", hf.palm, "hand", nmat=hf.palm_normal)
            # a soft outline: the hull inflated, back faces only, flat colour, seen only at the silhouette
            ctx.cull_face = "front"
            pc["u_inflate"].value = self.outline_mm
            self._material(pc, "outline", 5)
            self._cap_vao.render(instances=n_hand)
            pm["u_inflate"].value = self.outline_mm / 24.0
            self._draw_static("palm", hf.palm, "outline", mode=5, nmat=hf.palm_normal)
            pm["u_inflate"].value = 0.0
            pc["u_inflate"].value = 0.0
            ctx.cull_face = "back"

    def _draw_face(self, ff, blink: float) -> None:
        """2. The eyes, the mouth interior and the lips (just in front of the skin), the face."""
        ctx, pm, pose = self.ctx, self.p_mesh, ff.pose
        pm["u_gaze"].value = (0.0, 0.0, 1.0)
        pm["u_iris"].value = self._mat["iris"][0]
        pm["u_skin"].value = self._mat["skin"][0]
        pm["u_hair"].value = self._mat["hair"][0]
        pm["u_lid"].value = float(np.clip(blink, 0.0, 1.0)) * 0.95
        for c in EYES:
            self._draw_static("eye", pose @ _translate(*c), "sclera", mode=2)
        pm["u_teeth"].value = self._mat["teeth"][0]
        pm["u_tongue"].value = self._mat["tongue"][0]
        pm["u_mouthp"].value = (ff.teeth_upper_y, ff.teeth_lower_y, ff.opening, 0.0)
        ctx.disable(ctx.CULL_FACE)
        self._draw_dyn("lips", ff.lips, ff.lips_n, "lips", bias=3.0)
        # the mouth fan is given in the head frame (the teeth are drawn from its coordinates)
        vbo, vao = self._dyn["mouth"]
        vbo.write(np.hstack([ff.mouth_local, np.tile((0, 0, 1), (len(ff.mouth_local), 1))]).astype(np.float32).tobytes())
        pm["u_model"].write(pose.T.astype(np.float32).tobytes())
        pm["u_nmat"].write(np.ascontiguousarray(pose[:3, :3]).T.tobytes())
        pm["u_bias"].value = 2.5
        pm["u_gouraud"].value = 0
        self._material(pm, "mouth", 3)
        vao.render()
        ctx.enable(ctx.CULL_FACE)
        pm["u_use_ref"].value = 1
        self._draw_dyn("head", ff.skin, ff.skin_n, "skin", mode=1)
        pm["u_use_ref"].value = 0
        self._draw_static("cavity", pose, "mouth", mode=6)
        self._draw_static("hair", pose, "hair", mode=self.big_mode)
        for sx in (-1.0, 1.0):
            self._draw_static("ear", pose @ _translate(sx * 72.0, 6.0, -8.0), "skin", mode=self.big_mode)

    def _resolve(self) -> np.ndarray:
        """The picture: the anti-aliasing pass (or the multisampled target resolved), read back."""
        ctx = self.ctx
        if self.aa == "fxaa":
            self.fbo.use()
            ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE)
            self._scene_tex.use(0)
            self.p_fxaa["u_tex"].value = 0
            self._quad.render(mode=ctx.TRIANGLES, vertices=3)
            src = self.fbo
        elif self.aa == "msaa":
            ctx.copy_framebuffer(self.fbo, self.fbo_ms)
            src = self.fbo
        else:
            src = self.fbo_ms
        raw = src.read(components=4, alignment=1)
        img = np.frombuffer(raw, np.uint8).reshape(self.height, self.width, 4)[::-1]
        return _unpremultiply(img)

    def _brow_caps(self, brows):
        rows = []
        for side in brows:
            for a, b, r0, r1 in ((side[0], side[1], 2.2, 3.0), (side[1], side[2], 3.0, 2.6)):
                rows.append(np.concatenate([a, b, [r0, r1], [0, 0, 1], [MAT_BROW]]))
        return np.array(rows, np.float32)

    def info(self) -> dict:
        return {"size": [self.width, self.height], "aa": self.aa, "samples": self.samples,
                "renderer": self.ctx.info.get("GL_RENDERER"), "head_triangles": int(len(self.rig.head.tri))}


def _translate(x, y, z):
    m = np.eye(4, dtype=np.float32)
    m[:3, 3] = (x, y, z)
    return m


def _unpremultiply(img: np.ndarray) -> np.ndarray:
    """MSAA resolve over a transparent black clear gives premultiplied edges: make alpha straight."""
    a = img[..., 3:4].astype(np.float32)
    out = img.copy()
    edge = (a[..., 0] > 0) & (a[..., 0] < 255)
    if np.any(edge):
        rgb = img[..., :3].astype(np.float32)
        out[..., :3][edge] = np.clip(rgb[edge] * 255.0 / a[edge], 0, 255).astype(np.uint8)
    return out


def composite(rgba: np.ndarray, background=BACKGROUND) -> np.ndarray:
    """RGBA over a plain colour -> RGB uint8."""
    a = rgba[..., 3:4].astype(np.float32) / 255.0
    bg = np.asarray(background, np.float32)
    return (rgba[..., :3].astype(np.float32) * a + bg * (1 - a) + 0.5).astype(np.uint8)


def make_renderer(size=(360, 360), aa: str = "fxaa", backend: str | None = None, **kw):
    """The GL renderer where OpenGL works, else the CPU fallback (``cpu.CpuRenderer``).

    backend: "gl", "cpu" or "auto" (default: ``CUECAST_RENDER_BACKEND``, else auto).
    """
    import logging
    from .gl import requested_backend
    want = backend or requested_backend()
    if want == "cpu":
        from .cpu import CpuRenderer
        return CpuRenderer(size, **kw)
    try:
        return Renderer(size, aa=aa, **kw)
    except GLUnavailable as e:
        if want == "gl":
            raise
        logging.getLogger(__name__).warning("no OpenGL here (%s): drawing on the CPU (flat-shaded, slower)", e)
        from .cpu import CpuRenderer
        return CpuRenderer(size, **kw)
