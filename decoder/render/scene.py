"""Camera, lights and materials: the calm, even look of the cuer.

input: the output size and an optional viewpoint change (yaw/pitch in
degrees, for the legibility sweep); output: 4x4 view and projection
matrices (float32, column vectors, row-major numpy), light directions and
the colour of every material, in linear RGB.

The camera frames the head, the shoulders and the hand's whole working space:
the side placement (a hand's width to the cuer's right of the jaw, i.e. the
viewer's left), the throat below the chin, and the cheek up to the eye.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def srgb_to_linear(c):
    c = np.asarray(c, float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


#: materials: base colour (sRGB 0-255), specular strength, shininess
MATERIALS = {
    "skin":      ((226, 176, 148), 0.10, 18.0),
    "hand":      ((228, 178, 150), 0.12, 20.0),
    "lips":      ((190, 84, 88), 0.25, 30.0),
    "mouth":     ((58, 16, 22), 0.0, 1.0),
    "teeth":     ((240, 236, 224), 0.30, 40.0),
    "tongue":    ((196, 92, 100), 0.25, 24.0),
    "sclera":    ((246, 244, 240), 0.35, 60.0),
    "iris":      ((70, 48, 34), 0.5, 80.0),
    "brow":      ((72, 48, 34), 0.05, 8.0),
    "hair":      ((74, 50, 36), 0.18, 16.0),
    "shirt":     ((44, 84, 112), 0.06, 10.0),
    "lash":      ((40, 26, 20), 0.0, 1.0),
    "nail":      ((240, 196, 186), 0.35, 40.0),
    "nail_edge": ((239, 235, 230), 0.35, 40.0),
    "outline":   ((96, 52, 40), 0.0, 1.0),
}

#: the hand's skin a shade lighter on the palm's side, darker on the back (linear RGB factors), as on
#: a real hand: with the nails and the knuckles, it tells the back of the hand from the palm
HAND_PALMAR_TINT = (1.05, 1.00, 0.98)
HAND_DORSAL_TINT = (0.95, 0.92, 0.90)

#: background used where a flat picture is wanted (docs, the legibility
#: detector); the renderer itself returns transparency
BACKGROUND = (214, 222, 230)


def material(name: str) -> tuple[np.ndarray, float, float]:
    rgb, spec, shin = MATERIALS[name]
    return srgb_to_linear(rgb).astype(np.float32), float(spec), float(shin)


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fovy_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1.0 / np.tan(np.radians(fovy_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


@dataclass
class Camera:
    """Looks at the working space from the front, a little above eye level."""
    #: a little to the viewer's left of the face and below it, so that the hand at the side and at the
    #: cheek is seen whole with its wrist and forearm, away from the picture's edge (measured by
    #: ``python -m bench.bench_render --legibility``: at (-38, -48) and 380 mm, 186-188 of 200 keys were read
    #: back; at (-66, -64) and 440 mm, 196-197; here, with the knuckles and the hand's two tones, 198)
    target: tuple[float, float, float] = (-72.0, -70.0, 20.0)
    distance: float = 1250.0
    #: height of the framed field at the target (mm)
    field_mm: float = 480.0
    yaw_deg: float = 0.0
    pitch_deg: float = 4.0
    roll_deg: float = 0.0

    def matrices(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(view, projection, eye position)."""
        yaw, pitch = np.radians(self.yaw_deg), np.radians(self.pitch_deg)
        d = np.array([np.sin(yaw) * np.cos(pitch), np.sin(pitch), np.cos(yaw) * np.cos(pitch)])
        t = np.asarray(self.target, float)
        eye = t + self.distance * d
        r = np.radians(self.roll_deg)
        up = (np.sin(r), np.cos(r), 0.0)
        view = look_at(eye, t, up)
        aspect = width / height
        field = self.field_mm * max(1.0, 1.0 / aspect)
        fovy = 2 * np.degrees(np.arctan(field / 2 / self.distance))
        proj = perspective(fovy, aspect, self.distance - 600, self.distance + 700)
        return view.astype(np.float32), proj.astype(np.float32), eye.astype(np.float32)


@dataclass
class Lights:
    """A soft key light from the upper left, a fill from the right, a rim from behind, sky ambient."""
    key_dir: tuple[float, float, float] = (-0.45, 0.55, 0.70)
    key: float = 0.95
    fill_dir: tuple[float, float, float] = (0.65, 0.05, 0.75)
    fill: float = 0.38
    rim_dir: tuple[float, float, float] = (0.25, 0.45, -0.85)
    rim: float = 0.35
    ambient: float = 0.30
    exposure: float = 1.0

    def directions(self) -> np.ndarray:
        d = np.array([self.key_dir, self.fill_dir, self.rim_dir], float)
        return (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)

    def intensities(self) -> np.ndarray:
        return np.array([self.key, self.fill, self.rim], np.float32) * self.exposure


@dataclass
class View:
    """What changes between two pictures of the same pose."""
    camera: Camera = field(default_factory=Camera)
    lights: Lights = field(default_factory=Lights)
