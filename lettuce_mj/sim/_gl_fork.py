"""Leave no OpenGL state to a forked child.

A child forked after its parent initialised an EGL display inherits the display but not
the driver's threads, and waits forever in its first ``eglCreateContext`` (Gymnasium's
``AsyncVectorEnv`` forks its workers). Before every ``os.fork`` the live renderers drop
their GL contexts (they are made again, lazily, on the next render) and the EGL display
is terminated, so parent and child each initialise their own.
"""

from __future__ import annotations

import os
import sys
import weakref
from typing import Protocol


class _HoldsContexts(Protocol):
    def release_contexts(self) -> None: ...


_holders: weakref.WeakSet[_HoldsContexts] = weakref.WeakSet()


def release_before_fork(holder: _HoldsContexts) -> None:
    """Have ``holder.release_contexts()`` called before each fork of this process."""
    _holders.add(holder)


def _release_all() -> None:
    for holder in list(_holders):
        holder.release_contexts()
    egl = sys.modules.get("mujoco.egl")
    if egl is not None and egl.EGL_DISPLAY is not None:
        egl.EGL.eglTerminate(egl.EGL_DISPLAY)
        egl.EGL_DISPLAY = None


os.register_at_fork(before=_release_all)
