"""What the two renderers share: the settings, the checks at the start of a frame, the markers' path.

``Renderer`` (OpenGL, ``renderer.py``) and ``CpuRenderer`` (numpy + Pillow, ``cpu.py``) both derive
from ``RendererBase``: a picture size, a camera, lights and the face rig in the constructor;
``_face_frame`` starts ``render`` the same way on both (face markers checked, the rig posed), and
``render_markers`` turns the models' 113 markers into the hand's joints for either.
"""

from __future__ import annotations

import numpy as np

from .face import FaceRig, neutral_markers
from .scene import Camera, Lights


class RendererBase:
    """Settings (size, camera, lights) here; poses to ``render`` (each backend's own)."""

    def __init__(self, size=(360, 360), camera: Camera | None = None, lights: Lights | None = None):
        self.width, self.height = int(size[0]), int(size[1])
        if self.width < 16 or self.height < 16:
            raise ValueError(f"render size {self.width}x{self.height} is too small (16x16 at least)")
        self.camera = camera or Camera()
        self.lights = lights or Lights()
        self.rig = FaceRig.shared()
        self._skeleton = None

    def render(self, face_markers=None, hand_points=None, camera: Camera | None = None,
               lights: Lights | None = None, blink: float = 0.0) -> np.ndarray:
        raise NotImplementedError

    def _face_frame(self, face_markers, camera: Camera | None, lights: Lights | None):
        """(camera, lights, the rig's frame) for one picture: the (63, 3) face markers checked
        (None: the neutral face), the frame's own camera and lights or the renderer's."""
        fm = neutral_markers() if face_markers is None else np.asarray(face_markers, float)
        if fm.shape != (63, 3) or not np.all(np.isfinite(fm)):
            raise ValueError(f"face markers must be a finite (63, 3) array, got {fm.shape}")
        return camera or self.camera, lights or self.lights, self.rig(fm)

    def render_markers(self, markers, camera: Camera | None = None, lights: Lights | None = None,
                       blink: float = 0.0) -> np.ndarray:
        """One frame from the models' 113 markers (50 hand then 63 face, ``Models.generate``).

        The hand's joint centres are fitted to its 50 markers (``hand.MarkerSkeleton``);
        a hand whose markers are not all finite is not drawn. blink: as for ``render``."""
        m = np.asarray(markers, float)
        if m.shape != (113, 3):
            raise ValueError(f"markers must be (113, 3): 50 hand then 63 face, got {m.shape}")
        hand = m[:50]
        pts = None
        if np.all(np.isfinite(hand)):
            if self._skeleton is None:
                from .hand import MarkerSkeleton
                self._skeleton = MarkerSkeleton()
            pts = self._skeleton(hand)
        return self.render(m[50:], pts, camera=camera, lights=lights, blink=blink)
