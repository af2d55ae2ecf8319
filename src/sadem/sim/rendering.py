"""Offscreen renderers: the one place that opens them.

:func:`open_renderer` gives a ``mujoco.Renderer`` or, where this machine has no usable
OpenGL, :class:`RenderingUnavailable` with what to do about it. Every renderer it opens is
closed at the latest when the interpreter exits, before the GL bindings are torn down
(a renderer left to its destructor then prints an ``AttributeError`` on MuJoCo 4.1);
:func:`close_renderer` closes one now.
"""

from __future__ import annotations

import atexit

import mujoco


class RenderingUnavailable(OSError):
    """This machine cannot render (no OpenGL), or cannot write the chosen format."""


_failure: str | None = None
"""Why this process could not render, once it has failed: a GL back end that failed
once is not tried again (a second GLFW start without a display aborts the interpreter)."""


def open_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """A renderer of ``model`` at ``width`` x ``height``."""
    global _failure
    if _failure is not None:
        raise RenderingUnavailable(_failure)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # GL back ends fail with many exception types
        _failure = (
            "rendering needs OpenGL: on a headless machine install OSMesa (apt-get install "
            "libosmesa6) and set MUJOCO_GL=osmesa before importing sadem or mujoco "
            f"(MuJoCo said: {exc})"
        )
        raise RenderingUnavailable(_failure) from exc
    atexit.register(renderer.close)
    return renderer


def close_renderer(renderer: mujoco.Renderer) -> None:
    """Close ``renderer`` now (and not again at exit)."""
    atexit.unregister(renderer.close)
    renderer.close()
