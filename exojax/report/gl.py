"""Headless OpenGL for MuJoCo's offscreen renderer: EGL (Mesa software EGL works without a GPU),
then OSMesa. ``require_gl()`` picks the first backend that can make a context, or stops with one
line that names what to install."""
from __future__ import annotations

import importlib
import os
import subprocess
import sys

from exojax.errors import InputError

BACKENDS = ("egl", "osmesa")
# Debian/Ubuntu: libglvnd's EGL, Mesa's EGL vendor and software driver, and libOpenGL for PyOpenGL
EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"
INSTALL = f"install Mesa's EGL (apt-get install {EGL_PACKAGES}) or OSMesa (apt-get install libosmesa6)"
_PROBE = ("import mujoco; r = mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8); "
          "r.render(); r.close()")
_chosen = None


def _works(backend):
    """Make a tiny context in a fresh interpreter (a failed GL import can't be undone in-process)."""
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        p = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, timeout=120, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return p.returncode == 0


def _activate(backend):
    """Make mujoco.Renderer use ``backend`` in this process (also if mujoco is already imported)."""
    os.environ["MUJOCO_GL"] = backend
    os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    from mujoco.rendering.classic import gl_context
    ctx = importlib.import_module(f"mujoco.{backend}").GLContext
    if getattr(gl_context, "GLContext", None) is not ctx:
        gl_context.GLContext = ctx


def require_gl():
    """The backend in use ('egl' or 'osmesa'); InputError when none can make a context."""
    global _chosen
    if _chosen is not None:
        return _chosen
    asked = os.environ.get("MUJOCO_GL", "").lower()
    tried = [asked] if asked in BACKENDS else []
    tried += [b for b in BACKENDS if b not in tried]
    pinned = os.environ.get("PYOPENGL_PLATFORM", "").lower()
    for b in tried:
        if pinned and pinned != b:   # PyOpenGL's platform is fixed for this process
            continue
        if _works(b):
            try:
                _activate(b)
            except (ImportError, OSError, AttributeError):
                continue
            _chosen = b
            return b
    raise InputError("MUJOCO_GL", f"no OpenGL context for offscreen rendering (tried {', '.join(tried)}): {INSTALL}")
