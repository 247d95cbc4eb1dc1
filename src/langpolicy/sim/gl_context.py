"""OpenGL contexts shared by the cameras of a process, renewed every RENEW_AFTER cameras.

Why share: on Mesa's software renderer the first `mujoco.MjrContext` made on a fresh GL
context compiles its shaders, about 0.5-1 s; further contexts on the same GL context take
15-30 ms (`docs/scale.md`, "Where the time goes"). `mujoco.Renderer` makes a GL context of
its own, so every new scene paid the first figure in `generate`, `evaluate` and `run`.
Sharing keeps the images byte-identical (tests/sim/test_camera.py compares with
`mujoco.Renderer`).

Why renew: freeing an MjrContext leaves about 0.26 MB behind in the GL context (0.45 MB
once it has rendered; measured over 40 cameras), which only destroying the GL context
returns. A process that renders thousands of scenes would grow by gigabytes, so after
RENEW_AFTER cameras the next one starts a fresh GL context, and the old one is destroyed
when its last camera closes.

A lock lets one thread at a time render; a context is current only inside `current()`, so
any thread may take it next. Worker processes are spawned, never forked
(`langpolicy.workers`): Mesa's EGL display does not survive a fork, with this module or
with `mujoco.Renderer`.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any, Final

from langpolicy.sim import mujoco

RENEW_AFTER: Final[int] = 32
"""Cameras made on one GL context before the next starts a fresh one: at most about 15 MB
left behind per context, and one shader compilation per 32 scenes."""

# The size matters only to backends that render into the context's own surface (OSMesa,
# GLFW); MuJoCo renders into the model's offscreen framebuffer, sized by its
# <visual><global offwidth offheight>.
_SURFACE = (1280, 1024)

_lock = threading.RLock()


def _gl_context_class() -> Any:
    from mujoco.rendering.classic import gl_context  # the backend chosen by MUJOCO_GL

    if gl_context.GLContext is None:
        raise RuntimeError(
            "MuJoCo has no OpenGL backend here; set MUJOCO_GL to one of egl, osmesa or glfw"
        )
    return gl_context.GLContext


class SharedContext:
    """One GL context and the count of cameras on it; freed once retired and unused."""

    def __init__(self) -> None:
        self._gl: Any = _gl_context_class()(*_SURFACE)
        self.made = 0  # cameras made on it
        self.users = 0  # cameras made on it and not yet closed
        self.retired = False  # no new camera goes on it

    @property
    def alive(self) -> bool:
        return self._gl is not None

    @contextlib.contextmanager
    def current(self) -> Iterator[None]:
        """Hold this GL context current in this thread."""
        with _lock:
            if self._gl is None:
                raise RuntimeError("this GL context was freed")
            with self._gl.as_current():
                yield

    def _free_if_done(self) -> None:
        if self.retired and self.users == 0 and self._gl is not None:
            self._gl.free()
            self._gl = None


_active: SharedContext | None = None


def make_mjr_context(model: mujoco.MjModel) -> tuple[SharedContext, mujoco.MjrContext]:
    """An MjrContext for `model` and the shared GL context it is on. (Its offscreen
    framebuffer is bound by the camera at each frame: the binding is the GL context's.)"""
    global _active
    with _lock:
        if _active is None or _active.made >= RENEW_AFTER:
            if _active is not None:
                _active.retired = True
                _active._free_if_done()
            _active = SharedContext()
        ctx = _active
        with ctx.current():
            con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        ctx.made += 1
        ctx.users += 1
    return ctx, con


def free_mjr_context(ctx: SharedContext, con: mujoco.MjrContext) -> None:
    """Free `con`'s textures and buffers; the GL context too if it is retired and unused."""
    with _lock:
        with ctx.current():
            con.free()
        ctx.users -= 1
        ctx._free_if_done()
