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

from .face import EYES, FaceRig
from .gl import GLUnavailable, shared_context
from .hand import MAT_BROW, MAT_NAIL, MAT_SHIRT, MAT_SKIN, hand_frame
from .meshes import capsule_template, palm_template
from .scene import BACKGROUND, Camera, Lights, material

_VS_MESH = """
#version 330
uniform mat4 u_vp; uniform mat4 u_model; uniform mat3 u_nmat; uniform vec3 u_eye; uniform float u_bias;
uniform float u_inflate;
in vec3 in_pos; in vec3 in_nrm;
out vec3 v_pos; out vec3 v_nrm; out vec3 v_local; out vec4 v_aux;
void main() {
    vec3 lp = in_pos + in_nrm * u_inflate;
    vec4 w = u_model * vec4(lp, 1.0);
    v_pos = w.xyz; v_nrm = normalize(u_nmat * in_nrm); v_local = in_pos; v_aux = vec4(0.0);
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
out vec3 v_pos; out vec3 v_nrm; out vec3 v_local; out vec4 v_aux;
void main() {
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
uniform vec3 u_eye; uniform vec3 u_ldir[3]; uniform vec3 u_lint; uniform float u_amb;
uniform vec3 u_color; uniform float u_spec; uniform float u_shin;
uniform int u_mode;            // 0 plain, 1 face skin, 2 eye, 3 mouth, 4 capsule, 5 flat (outline)
uniform vec3 u_palette[4];     // capsule materials: skin, shirt, nail-finger, brow
uniform vec3 u_teeth; uniform vec3 u_tongue; uniform vec3 u_nail; uniform vec3 u_iris;
uniform vec4 u_mouthp;         // upper teeth edge y, lower teeth edge y, opening, -
uniform vec3 u_gaze;
in vec3 v_pos; in vec3 v_nrm; in vec3 v_local; in vec4 v_aux;
out vec4 f_color;

vec3 shade(vec3 base, vec3 N, float spec, float shin) {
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

void main() {
    vec3 N = normalize(v_nrm);
    vec3 base = u_color; float spec = u_spec; float shin = u_shin;
    if (u_mode == 5) { f_color = vec4(pow(u_color, vec3(1.0 / 2.2)), 1.0); return; }
    if (u_mode == 1) {
        // a little warmth on the cheeks, nose tip and ears
        vec3 q = v_local;
        float blush = exp(-0.5 * (pow((abs(q.x) - 42.0) / 14.0, 2.0) + pow((q.y + 20.0) / 12.0, 2.0)))
                    + 0.6 * exp(-0.5 * (pow(q.x / 8.0, 2.0) + pow((q.y + 4.0) / 7.0, 2.0)));
        base = mix(base, base * vec3(1.05, 0.80, 0.78), 0.35 * clamp(blush, 0.0, 1.0));
    } else if (u_mode == 2) {
        vec3 d = normalize(v_local);
        float c = dot(d, u_gaze);
        if (c > 0.955) base = vec3(0.01);                              // pupil
        else if (c > 0.86) base = u_iris * (0.7 + 0.6 * (c - 0.86) / 0.1);  // iris
        else base = u_color * (0.80 + 0.20 * smoothstep(0.0, 0.8, c));
        spec = 0.6; shin = 90.0;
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
        if (ax < 21.0 && y > up - bump) { base = u_teeth * (0.55 + 0.45 * gap) * (1.0 - 0.45 * smoothstep(8.0, 21.0, ax)); spec = 0.4; }
        if (ax < 17.0 && y < lo + 0.6 * bump && y > lo - 9.0) { base = u_teeth * (0.5 + 0.4 * gap) * (0.92 - 0.45 * smoothstep(6.0, 17.0, ax)); spec = 0.3; }
        N = normalize(u_eye - v_pos);
    } else if (u_mode == 4) {
        int m = int(v_aux.x + 0.5);
        base = u_palette[m];
        if (m == 2) {
            base = u_palette[0];
            float along = v_local.z + max(v_local.y, 0.0) * 0.0;
            if (v_local.x > 0.45 && v_local.z > 0.35 && v_local.y < 0.55) { base = u_nail; spec = 0.4; shin = 50.0; }
        }
        if (m == 1) { spec = 0.05; shin = 8.0; }
        if (m == 3) { spec = 0.02; }
    }
    vec3 c = shade(base, N, spec, shin);
    c = c / (1.0 + 0.15 * c);                 // gentle tone mapping
    f_color = vec4(pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)), 1.0);
}
"""


def _mvp(view, proj):
    return (proj @ view).astype(np.float32)


class Renderer:
    """Draws the cuer. Settings (size, samples, camera, lights) here; poses to ``render``."""

    def __init__(self, size: tuple[int, int] = (360, 360), samples: int = 4,
                 camera: Camera | None = None, lights: Lights | None = None):
        self.width, self.height = int(size[0]), int(size[1])
        if self.width < 16 or self.height < 16:
            raise ValueError(f"render size {self.width}x{self.height} is too small (16x16 at least)")
        self.camera = camera or Camera()
        self.lights = lights or Lights()
        self.rig = FaceRig()
        self.ctx = shared_context()
        ctx = self.ctx
        self.samples = samples
        self.fbo_ms = ctx.framebuffer(
            color_attachments=[ctx.renderbuffer((self.width, self.height), 4, samples=samples)],
            depth_attachment=ctx.depth_renderbuffer((self.width, self.height), samples=samples))
        self.fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer((self.width, self.height), 4)])
        self.p_mesh = ctx.program(vertex_shader=_VS_MESH, fragment_shader=_FS)
        self.p_caps = ctx.program(vertex_shader=_VS_CAPSULE, fragment_shader=_FS)
        self._static = {}
        rig = self.rig
        for name, mesh in (("torso", rig.torso), ("hair", rig.hair), ("ear", rig.ear), ("eye", rig.eye),
                           ("palm", palm_template())):
            self._static[name] = self._vao_static(mesh)
        # dynamic meshes: head skin, neck, lips, mouth
        self._dyn = {}
        for name, n_vert, tri in (("head", len(rig.head.pos), rig.head.tri), ("neck", len(rig.neck0.pos), rig.neck0.tri),
                                  ("lips", rig.N_LIP * rig.N_CROSS * 2, rig.lip_tri),
                                  ("mouth", 2 * rig.N_LIP + 1, rig.mouth_tri)):
            self._dyn[name] = self._vao_dynamic(n_vert, tri)
        d, tri = capsule_template()
        self._cap_vbo = ctx.buffer(d.tobytes())
        self._cap_ibo = ctx.buffer(tri.astype(np.uint32).tobytes())
        self._cap_inst = ctx.buffer(reserve=64 * 12 * 4, dynamic=True)
        self._cap_vao = ctx.vertex_array(
            self.p_caps, [(self._cap_vbo, "4f", "in_d"),
                          (self._cap_inst, "3f 3f 2f 3f 1f/i", "i_p0", "i_p1", "i_r", "i_up", "i_mat")],
            self._cap_ibo)
        self.n_triangles_static = sum(len(m.tri) for m in (rig.torso, rig.hair, rig.ear, rig.ear, rig.eye, rig.eye))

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
        col, spec, shin = material(name)
        prog["u_color"].value = tuple(col)
        if "u_spec" in prog:
            prog["u_spec"].value = spec
            prog["u_shin"].value = shin
        prog["u_mode"].value = mode

    # --- drawing --------------------------------------------------------------
    def render(self, face_markers=None, hand_points=None, camera: Camera | None = None,
               lights: Lights | None = None) -> np.ndarray:
        """One frame: (63,3) face markers, hand joint centres (or None: no hand). -> (H,W,4) uint8."""
        from .face import neutral_markers
        cam = camera or self.camera
        li = lights or self.lights
        fm = neutral_markers() if face_markers is None else np.asarray(face_markers, float)
        if fm.shape != (63, 3) or not np.all(np.isfinite(fm)):
            raise ValueError(f"face markers must be a finite (63, 3) array, got {fm.shape}")
        ff = self.rig(fm)
        view, proj, eye = cam.matrices(self.width, self.height)
        vp = _mvp(view, proj)
        ctx = self.ctx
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
        pm = self.p_mesh
        ident = np.eye(4, dtype=np.float32)
        pose = ff.pose

        def draw_static(name, model, mat, mode=0, nmat=None, bias=0.0):
            pm["u_model"].write(model.T.astype(np.float32).tobytes())
            nm = model[:3, :3] if nmat is None else nmat
            pm["u_nmat"].write(np.ascontiguousarray(nm, np.float32).T.tobytes())
            pm["u_bias"].value = bias
            self._material(pm, mat, mode)
            self._static[name].render()

        def draw_dyn(name, pos, nrm, mat, mode=0, bias=0.0):
            vbo, vao = self._dyn[name]
            vbo.write(np.hstack([pos, nrm]).astype(np.float32).tobytes())
            pm["u_model"].write(ident.tobytes())
            pm["u_nmat"].write(np.eye(3, dtype=np.float32).tobytes())
            pm["u_bias"].value = bias
            self._material(pm, mat, mode)
            vao.render()

        draw_static("torso", ident, "shirt")
        draw_dyn("neck", ff.neck, ff.neck_n, "skin")
        # the head skin: its local coordinates drive the blush, so pass the head-frame skin as positions
        draw_dyn("head", ff.skin, ff.skin_n, "skin", mode=1)
        draw_static("hair", pose, "hair")
        for sx in (-1.0, 1.0):
            m = pose @ _translate(sx * 72.0, 6.0, -8.0)
            draw_static("ear", m, "skin")
        pm["u_gaze"].value = (0.0, 0.0, 1.0)
        col, _, _ = material("iris")
        pm["u_iris"].value = tuple(col)
        for c in EYES:
            draw_static("eye", pose @ _translate(*c), "sclera", mode=2)
        # mouth interior, then the lips, just in front of the skin
        col_t, _, _ = material("teeth")
        col_g, _, _ = material("tongue")
        pm["u_teeth"].value = tuple(col_t)
        pm["u_tongue"].value = tuple(col_g)
        pm["u_mouthp"].value = (ff.teeth_upper_y, ff.teeth_lower_y, ff.opening, 0.0)
        ctx.disable(ctx.CULL_FACE)
        vbo, vao = self._dyn["mouth"]
        vbo.write(np.hstack([ff.mouth, np.tile((0, 0, 1), (len(ff.mouth), 1))]).astype(np.float32).tobytes())
        # for the procedural teeth the fragment shader needs head-frame coordinates: use u_model = pose
        vbo.write(np.hstack([ff.mouth_local, np.tile((0, 0, 1), (len(ff.mouth), 1))]).astype(np.float32).tobytes())
        pm["u_model"].write(pose.T.astype(np.float32).tobytes())
        pm["u_nmat"].write(np.ascontiguousarray(pose[:3, :3]).T.tobytes())
        pm["u_bias"].value = 2.5
        self._material(pm, "mouth", 3)
        vao.render()
        draw_dyn("lips", ff.lips, ff.lips_n, "lips", bias=3.0)
        ctx.enable(ctx.CULL_FACE)
        # brows and the hand: capsules
        caps = [self._brow_caps(ff.brows)]
        if hand_points is not None:
            hf = hand_frame(hand_points)
            caps.append(hf.capsules)
        caps = np.concatenate(caps).astype(np.float32)
        pc = self.p_caps
        pal = np.array([material("hand")[0], material("shirt")[0], material("hand")[0], material("brow")[0]], np.float32)
        pc["u_palette"].write(pal.tobytes())
        pc["u_nail"].value = tuple(material("nail")[0])
        self._cap_inst.orphan(len(caps) * 48)
        self._cap_inst.write(caps.tobytes())
        if hand_points is not None:
            # soft outline: the hull inflated, back faces only, flat colour
            ctx.cull_face = "front"
            pc["u_inflate"].value = 1.1
            self._material(pc, "outline", 5)
            self._cap_vao.render(instances=len(caps))
            pm["u_inflate"].value = 1.1 / 24.0
            draw_static("palm", hf.palm, "outline", mode=5, nmat=hf.palm_normal)
            pm["u_inflate"].value = 0.0
            ctx.cull_face = "back"
            pc["u_inflate"].value = 0.0
        self._material(pc, "hand", 4)
        pc["u_spec"].value, pc["u_shin"].value = material("hand")[1], material("hand")[2]
        self._cap_vao.render(instances=len(caps))
        if hand_points is not None:
            draw_static("palm", hf.palm, "hand", nmat=hf.palm_normal)
        ctx.copy_framebuffer(self.fbo, self.fbo_ms)
        raw = self.fbo.read(components=4, alignment=1)
        img = np.frombuffer(raw, np.uint8).reshape(self.height, self.width, 4)[::-1]
        return _unpremultiply(img)

    def _brow_caps(self, brows):
        rows = []
        for side in brows:
            for a, b, r0, r1 in ((side[0], side[1], 2.2, 3.0), (side[1], side[2], 3.0, 2.6)):
                rows.append(np.concatenate([a, b, [r0, r1], [0, 0, 1], [MAT_BROW]]))
        out = np.array(rows, np.float32)
        # flatten the brows against the forehead: push their axis onto the skin
        return out

    def info(self) -> dict:
        return {"size": [self.width, self.height], "samples": self.samples,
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
