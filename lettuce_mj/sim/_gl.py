"""Choose MuJoCo's offscreen OpenGL backend before mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` once, when it is first imported, and an unusable backend
surfaces as an unrelated ``AttributeError`` from PyOpenGL. This module checks the
system libraries first so that a missing backend is reported by name, with the
packages that provide it.
"""

from __future__ import annotations

import ctypes
import os
import sys

HEADLESS_BACKENDS = ("egl", "osmesa")
KNOWN_BACKENDS = ("egl", "osmesa", "glfw", "glx")

# Shared libraries each backend loads, and the Debian packages that provide them.
_LIBRARIES = {
    "egl": ("libEGL.so.1", "libOpenGL.so.0"),
    "osmesa": ("libOSMesa.so.8",),
    "glfw": ("libGL.so.1",),
    "glx": ("libGL.so.1",),
}
PACKAGES = {
    "egl": "libegl1 libopengl0 libgl1-mesa-dri",
    "osmesa": "libosmesa6",
    "glfw": "libgl1 libglfw3 (and an X display)",
    "glx": "libgl1 (and an X display)",
}


class RenderBackendError(RuntimeError):
    """No usable offscreen OpenGL backend."""


def _install_hint() -> str:
    return (
        "Install one headless backend: EGL with `apt-get install "
        f"{PACKAGES['egl']}`, or OSMesa with `apt-get install {PACKAGES['osmesa']}`; "
        "then set MUJOCO_GL=egl or MUJOCO_GL=osmesa (or leave it unset to try both)."
    )


def backend_problem(backend: str) -> str | None:
    """Return why ``backend`` cannot work on this machine, or None if it looks usable."""
    if backend not in KNOWN_BACKENDS:
        return f"unknown backend {backend!r} (known: {', '.join(KNOWN_BACKENDS)})"
    for library in _LIBRARIES[backend]:
        try:
            ctypes.CDLL(library)
        except OSError:
            return f"{library} is missing (Debian package: {PACKAGES[backend]})"
    if backend in ("glfw", "glx") and not os.environ.get("DISPLAY"):
        return "it needs an X display and DISPLAY is not set"
    return None


def select_backend() -> str:
    """Set ``MUJOCO_GL`` (and PyOpenGL's platform) to a usable backend and return it.

    A backend named in ``MUJOCO_GL`` is respected; otherwise EGL is tried, then OSMesa.
    """
    requested = os.environ.get("MUJOCO_GL")
    if "mujoco" in sys.modules:
        return requested or "unknown"
    candidates = (requested.lower(),) if requested else HEADLESS_BACKENDS
    problems = []
    for backend in candidates:
        problem = backend_problem(backend)
        if problem is None:
            os.environ["MUJOCO_GL"] = backend
            if backend in HEADLESS_BACKENDS:
                os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
        problems.append(f"MUJOCO_GL={backend}: {problem}")
    raise RenderBackendError(
        "No usable offscreen rendering backend. " + "; ".join(problems) + ". " + _install_hint()
    )


def import_mujoco():  # noqa: ANN201 - returns the mujoco module
    """Select a backend, then import mujoco, turning GL failures into RenderBackendError."""
    backend = select_backend()
    try:
        import mujoco
    except (AttributeError, ImportError, OSError) as error:
        raise RenderBackendError(
            f"Importing mujoco with MUJOCO_GL={backend} failed ({error}). {_install_hint()}"
        ) from error
    return mujoco
