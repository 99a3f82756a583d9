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
#: what ``--backend`` and ``CUECAST_RENDER_BACKEND`` take: OpenGL where it works, else the CPU; or either
BACKENDS = ("auto", "gl", "cpu")


class GLUnavailable(RuntimeError):
    """No headless OpenGL context could be made here (no libEGL, no driver)."""


def requested_backend() -> str:
    """"gl", "cpu" or "auto", from ``CUECAST_RENDER_BACKEND``."""
    v = os.environ.get("CUECAST_RENDER_BACKEND", "auto").strip().lower()
    return v if v in BACKENDS else "auto"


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
        # An object's GL name is deleted in whatever context is current on the thread that deletes it.
        # With gc_mode "auto" Python's cycle collector, running on any thread, released a dropped
        # renderer's buffers and programs there: in another thread's context, whose objects bear the
        # same small numbers (the eyes, brows and FXAA pass of a live renderer went missing now and
        # then). So dropped objects are only queued on their own context, and freed by ``collect``,
        # which the context's own thread calls (every Renderer does, when made and per frame).
        ctx.gc_mode = "context_gc"
        return ctx
    raise GLUnavailable("; ".join(errors))


def collect(ctx) -> int:
    """Frees the GL objects dropped since the last call, in ``ctx`` (current on this thread).

    Returns how many were freed. Call it only from the thread whose context ``ctx`` is."""
    return ctx.gc()


class _ThreadContext:
    """The context of one thread, released when that thread ends (on that thread, with it current)."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.owner = threading.get_ident()

    def __del__(self):
        # run when the thread's local storage goes, on the ending thread; releasing from any other
        # thread would make no context current there, its own included: then leave it to the process
        if threading.get_ident() == self.owner:
            try:
                self.ctx.release()
            except Exception:  # noqa: BLE001 (interpreter shutdown: nothing left to tell)
                pass


_local = threading.local()


def shared_context():
    """One context per thread (making one costs ~50 ms and some memory).

    An OpenGL context is current on the thread that made it: a renderer made
    on another thread (a feeder thread, a worker) gets that thread's own,
    released when that thread ends."""
    held = getattr(_local, "held", None)
    if held is None:
        held = _ThreadContext(create_context())
        _local.held = held
    return held.ctx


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
