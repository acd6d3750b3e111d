"""Choose MuJoCo's OpenGL backend before anything imports ``mujoco``.

Headless machines (CI, clusters, this project's default) have no X display, so MuJoCo's default
GLFW backend cannot render. The project sets ``MUJOCO_GL`` itself so users never have to: EGL
(GPU or Mesa's software EGL) when ``libEGL`` is installed, OSMesa as the fallback. A value the user
already exported is respected.
"""

from __future__ import annotations

import ctypes.util
import os


def choose_gl_backend(environ: dict | None = None) -> str:
    """Return the ``MUJOCO_GL`` backend to use and record it in ``environ`` (``os.environ``).

    Order: an explicit user setting; ``glfw`` when a display exists; ``egl`` when libEGL is
    found; ``osmesa`` otherwise. ``PYOPENGL_PLATFORM`` is kept consistent with the choice, since
    PyOpenGL must agree with MuJoCo on the platform.
    """
    env = os.environ if environ is None else environ
    backend = env.get("MUJOCO_GL")
    if not backend:
        if env.get("DISPLAY"):
            backend = "glfw"
        elif ctypes.util.find_library("EGL"):
            backend = "egl"
        else:
            backend = "osmesa"
        env["MUJOCO_GL"] = backend
    if backend in ("egl", "osmesa"):
        env.setdefault("PYOPENGL_PLATFORM", backend)
    return backend
