"""The offscreen OpenGL context.

**GL backend.** MuJoCo picks its OpenGL backend when ``mujoco`` is first imported, from ``MUJOCO_GL``.
This module, when imported, sets ``MUJOCO_GL=egl`` if the user has not chosen a backend (``osmesa``, with
a warning, if libEGL cannot be loaded). If mujoco was imported before this module with ``MUJOCO_GL`` unset
(it then picked GLFW, which needs a display), MuJoCo's backend module is re-loaded under the new setting
when the first renderer is made. A user's own ``MUJOCO_GL`` is never overridden.
"""
from __future__ import annotations

import ctypes
import importlib
import os
import sys
import warnings

from mjquad.errors import MjquadError


def _default_gl_backend() -> str:
    """egl if libEGL loads, else osmesa if libOSMesa loads (with a warning), else egl (fails later, clearly)."""
    for lib, backend in (("libEGL.so.1", "egl"), ("libOSMesa.so.8", "osmesa"), ("libOSMesa.so", "osmesa")):
        try:
            ctypes.CDLL(lib)
        except OSError:
            continue
        if backend == "osmesa":
            warnings.warn("mjquad.viz.render: libEGL not found, falling back to MUJOCO_GL=osmesa (slower)",
                          RuntimeWarning, stacklevel=3)
        return backend
    return "egl"


#: The user's own MUJOCO_GL (None: not chosen), read before this module imports mujoco.
_USER_GL = os.environ.get("MUJOCO_GL")
if _USER_GL is None and sys.platform.startswith("linux"):
    os.environ["MUJOCO_GL"] = _default_gl_backend()   # takes effect only before mujoco's first import

import mujoco  # noqa: E402  (after MUJOCO_GL is settled)


class RenderError(MjquadError, RuntimeError):
    """The offscreen renderer or the video encoder could not run (the environment, not the input)."""



def _make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    backend = os.environ.get("MUJOCO_GL", "")
    if _USER_GL is None and backend in ("egl", "osmesa"):
        from mujoco.rendering.classic import gl_context
        if not getattr(getattr(gl_context, "GLContext", None), "__module__", "").startswith(f"mujoco.{backend}"):
            importlib.reload(gl_context)    # mujoco was imported before us and picked the GLFW default
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # noqa: BLE001 - each GL backend fails its own way (ImportError, FatalError, ...)
        raise RenderError(f"cannot create an offscreen OpenGL context (MUJOCO_GL={backend or 'unset'}): "
                          f"{type(exc).__name__}: {exc}; headless machines need Mesa's EGL (MUJOCO_GL=egl) "
                          "or OSMesa (MUJOCO_GL=osmesa)") from None
