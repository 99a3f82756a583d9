"""The OpenGL context: moderngl on EGL, headless.

input: nothing (or a preferred backend); output: a ``moderngl.Context`` that
draws without a window, or ``GLUnavailable`` when this machine has no usable
OpenGL, in which case the renderer falls back to its CPU path (``cpu.py``).

Order tried: EGL (Mesa's llvmpipe on a server, the GPU's driver on a set-top
box), then the platform default (GLX/WGL/CGL, which needs a display). The
environment variable ``CUECAST_RENDER_BACKEND`` forces ``gl`` or ``cpu``.
"""

from __future__ import annotations

import logging
import os
import threading

log = logging.getLogger(__name__)

#: OpenGL core version the shaders are written for
GL_VERSION = 330


class GLUnavailable(RuntimeError):
    """No headless OpenGL context could be made here (no libEGL, no driver)."""


def requested_backend() -> str:
    """"gl", "cpu" or "auto", from ``CUECAST_RENDER_BACKEND``."""
    v = os.environ.get("CUECAST_RENDER_BACKEND", "auto").strip().lower()
    return v if v in ("gl", "cpu", "auto") else "auto"


def create_context():
    """A new standalone moderngl context, or raise GLUnavailable with the reasons."""
    try:
        import moderngl
    except ImportError as e:  # the wheel is a dependency; this is a broken install
        raise GLUnavailable(f"moderngl is not importable ({e})") from None
    errors = []
    for kw in ({"backend": "egl"}, {}):
        try:
            ctx = moderngl.create_context(standalone=True, require=GL_VERSION, **kw)
        except Exception as e:  # glcontext raises bare Exceptions
            errors.append(f"{kw.get('backend', 'default')}: {e}")
            continue
        log.debug("OpenGL context: %s / %s", ctx.info.get("GL_RENDERER"), ctx.info.get("GL_VERSION"))
        ctx.gc_mode = "auto"      # buffers, programs and framebuffers go with their renderer
        return ctx
    raise GLUnavailable("; ".join(errors))


_local = threading.local()


def shared_context():
    """One context per thread (making one costs ~50 ms and some memory).

    An OpenGL context is current on the thread that made it: a renderer made
    on another thread (a feeder thread, a worker) gets that thread's own."""
    ctx = getattr(_local, "ctx", None)
    if ctx is None:
        ctx = create_context()
        _local.ctx = ctx
    return ctx


def gl_available() -> bool:
    try:
        shared_context()
        return True
    except GLUnavailable:
        return False


def describe() -> dict:
    """What draws: renderer and version strings (for the bench and --json)."""
    try:
        ctx = shared_context()
    except GLUnavailable as e:
        return {"backend": "cpu", "reason": str(e)}
    return {"backend": "gl", "renderer": ctx.info.get("GL_RENDERER"), "version": ctx.info.get("GL_VERSION")}
