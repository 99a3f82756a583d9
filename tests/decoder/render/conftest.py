"""One renderer per test session: making one builds the templates and the GL context (~1 s)."""

import pytest


@pytest.fixture(scope="session")
def renderer():
    from decoder.render.gl import GLUnavailable
    from decoder.render.renderer import Renderer
    try:
        return Renderer((160, 160))
    except GLUnavailable as e:
        pytest.skip(f"no headless OpenGL on this machine: {e}")


@pytest.fixture(scope="session")
def rig():
    from decoder.render.face import FaceRig
    return FaceRig.shared()
