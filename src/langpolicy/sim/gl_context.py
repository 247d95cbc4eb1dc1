"""One OpenGL context per process, shared by every camera that renders in it.

Why: on Mesa's software renderer the first `mujoco.MjrContext` made on a fresh GL context
compiles its shaders, about 0.5-1 s; further contexts on the same GL context take 6-30 ms
(`docs/scale.md`, "Where the time goes"). `mujoco.Renderer` makes a GL context of its own,
so every new scene paid the second in `generate`, `evaluate` and `run`. Sharing one GL
context keeps the images byte-identical (tests/sim/test_camera.py compares with
`mujoco.Renderer`) and drops that cost to the first scene of a process.

A lock lets one thread at a time render; the context is current only inside `current()`,
so any thread may take it next. Worker processes are spawned, never forked
(`langpolicy.workers`): Mesa's EGL display does not survive a fork, with this module or
with `mujoco.Renderer`.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

from langpolicy.sim import mujoco

# The size matters only to backends that render into the context's own surface (OSMesa,
# GLFW); MuJoCo renders into the model's offscreen framebuffer, sized by its
# <visual><global offwidth offheight>.
_SURFACE = (1280, 1024)

_lock = threading.RLock()
_context: Any = None


def _gl_context_class() -> Any:
    from mujoco.rendering.classic import gl_context  # the backend chosen by MUJOCO_GL

    if gl_context.GLContext is None:
        raise RuntimeError(
            "MuJoCo has no OpenGL backend here; set MUJOCO_GL to one of egl, osmesa or glfw"
        )
    return gl_context.GLContext


@contextlib.contextmanager
def current() -> Iterator[None]:
    """Hold the process's GL context current in this thread (made on first use)."""
    global _context
    with _lock:
        if _context is None:
            _context = _gl_context_class()(*_SURFACE)
        with _context.as_current():
            yield


def make_mjr_context(model: mujoco.MjModel) -> mujoco.MjrContext:
    """An MjrContext for `model` on the shared GL context, rendering offscreen."""
    with current():
        con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, con)
    return con


def free_mjr_context(con: mujoco.MjrContext) -> None:
    """Free `con`'s textures and buffers on the shared GL context."""
    with current():
        con.free()
