"""Choosing MuJoCo's headless OpenGL back end before MuJoCo is imported."""

from __future__ import annotations

import ctypes.util
import os
from typing import Any


def configure_headless_gl() -> str:
    """Set ``MUJOCO_GL`` (and PyOpenGL's platform) for off-screen rendering.

    An explicit ``MUJOCO_GL`` is respected. Otherwise EGL is used when
    ``libEGL`` is installed (Mesa's llvmpipe renders on the CPU through it) and
    OSMesa when only that is present. Must run before ``import mujoco``, which
    picks its GL back end at import time. Returns the back end chosen.
    """
    backend = os.environ.get("MUJOCO_GL")
    if not backend:
        if ctypes.util.find_library("EGL"):
            backend = "egl"
        elif ctypes.util.find_library("OSMesa"):
            backend = "osmesa"
        else:
            raise RuntimeError(
                "no headless OpenGL library found: install Debian's libegl1 libegl-mesa0 "
                "libgl1-mesa-dri (or libosmesa6), or set MUJOCO_GL"
            )
        os.environ["MUJOCO_GL"] = backend
    if backend in ("egl", "osmesa"):
        # MuJoCo's EGL/OSMesa modules refuse a mismatching PyOpenGL platform.
        os.environ["PYOPENGL_PLATFORM"] = backend
    return backend


def headless_mujoco() -> Any:
    """``import mujoco``, with the headless GL back end chosen first.

    Every module of this package imports MuJoCo through here, so whichever
    code path happens to import it first (a scene compile, a renderer, the
    inspector) cannot leave it bound to a windowing back end.
    """
    configure_headless_gl()
    import mujoco

    return mujoco
