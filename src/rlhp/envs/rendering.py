"""Headless rendering: which OpenGL backend MuJoCo draws its frames with."""

from __future__ import annotations

import logging
import os
import subprocess
import sys

log = logging.getLogger(__name__)

_GL_PROBE = "import sys, mujoco\nctx = mujoco.GLContext(16, 16)\nctx.make_current()\nctx.free()\n"


def choose_gl_backend() -> str | None:
    """Pick a headless OpenGL backend for MuJoCo and put it in ``MUJOCO_GL``.

    An explicit ``MUJOCO_GL`` is respected. Otherwise EGL is tried, then OSMesa, each in a short
    child process (PyOpenGL fixes its platform at first import, so a failed try in this process
    could not be undone). Returns the backend, or ``None`` if neither works.
    """
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        return chosen
    for backend in ("egl", "osmesa"):
        env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
        try:
            probe = subprocess.run(
                [sys.executable, "-c", _GL_PROBE], env=env, capture_output=True, timeout=60
            )
        except (OSError, subprocess.TimeoutExpired):
            continue
        if probe.returncode == 0:
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
    log.warning("no headless OpenGL (EGL or OSMesa) found; MuJoCo clips will be plots")
    return None
