"""The virtual cuer's renderer: face markers and hand joints -> RGBA pictures and videos.

    from decoder.render import Renderer
    rgba = Renderer(size=(360, 360)).render(face_markers, hand_points)

Modules: ``gl`` (headless OpenGL context), ``meshes`` (shapes and skinning),
``face`` / ``hand`` (rigs from the models' markers and joints), ``scene``
(camera, lights, materials), ``renderer`` (drawing), ``drive`` (the
renderer's own score preview), ``sheets`` (contact sheet and mouth picture),
``video`` (frames to mp4 / GIF / a folder), ``cpu`` (the fallback without OpenGL).
"""

from .renderer import Renderer, composite, make_renderer

__all__ = ["Renderer", "composite", "make_renderer"]
