"""The camera's view of the emulated machine, drawn apart from the simulation it shows.

:class:`CameraView` renders with a gantry of its own (its own MuJoCo data and OpenGL context)
set to the simulated joints at the moment of each frame, so that drawing, which can take tens
of milliseconds, never holds up the protocol and motion loop.
"""

from __future__ import annotations

import numpy as np

from lettuce_mj.sim._gl import import_mujoco
from lettuce_mj.sim.gantry import Gantry

mujoco = import_mujoco()


class CameraView:
    """Renders ``gantry``'s camera image on the calling thread (one thread, the first to call)."""

    def __init__(self, gantry: Gantry) -> None:
        self._source = gantry
        self._view: Gantry | None = None

    def render(self) -> np.ndarray:
        if self._view is None:  # built here, so that its GL context belongs to this thread
            self._view = Gantry(self._source.scene, self._source.config)
        data = self._view.data
        data.qpos[:] = self._source.data.qpos  # a copy of one instant of the simulation
        mujoco.mj_forward(self._view.model, data)
        return self._view.observe()["rgb"]

    def close(self) -> None:
        if self._view is not None:
            self._view.close()
