"""A dm_env environment of the gantry, built on dm_control's ``control.Environment``.

Each step commands a target (x, y) in mm, runs the position actuators for
``control_timestep_s`` of simulated time and observes the camera and the carriage
position. There is no extrinsic reward: the environment is for exploration agents,
which set their own goals.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from collections import OrderedDict

import numpy as np

from lettuce_mj.sim._gl import import_mujoco
from lettuce_mj.sim.camera import CameraRenderer
from lettuce_mj.sim.scene import Scene
from lettuce_mj.sim.workspace import WORKSPACE_MM, check_target, parse_target

import_mujoco()

from dm_control import mujoco as dm_mujoco  # noqa: E402  (after the GL backend is chosen)
from dm_control.rl import control  # noqa: E402
from dm_env import specs  # noqa: E402


def _physics_of(scene: Scene) -> dm_mujoco.Physics:
    # dm_control 1.0.52 cannot wrap an MjModel built in memory (Physics.from_model fails
    # with mujoco 4), so the compiled model goes through a binary file.
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "scene.mjb")
        import_mujoco().mj_saveModel(scene.model, path, None)
        return dm_mujoco.Physics.from_binary_path(path)


class GantryTask(control.Task):
    """Move the camera to commanded targets; observe grayscale image and position."""

    def __init__(self, scene: Scene, gray_size: tuple[int, int] = (64, 64), clip: bool = False) -> None:
        self._scene = scene
        self._gray_size = gray_size
        self._clip = clip
        self._camera: CameraRenderer | None = None

    def initialize_episode(self, physics: dm_mujoco.Physics) -> None:
        if self._camera is None:
            self._camera = CameraRenderer(dataclasses.replace(self._scene, model=physics.model.ptr))
        physics.reset(keyframe_id=0)

    def before_step(self, action: np.ndarray, physics: dm_mujoco.Physics) -> None:
        target_mm, _ = check_target(parse_target((action,)), self._clip)
        physics.named.data.ctrl[["x", "y"]] = target_mm / 1000.0

    def get_observation(self, physics: dm_mujoco.Physics) -> OrderedDict:
        assert self._camera is not None, "initialize_episode runs before the first observation"
        # The joint limits are soft constraints: at the ends of travel a carriage can sit a few
        # nanometres past them. Report the position within the travel, as Grbl's WPos would.
        position_mm = np.clip(physics.named.data.qpos[["x", "y"]] * 1000.0, *WORKSPACE_MM)
        return OrderedDict(
            position_mm=position_mm,
            gray=self._camera.gray(physics.data.ptr, *self._gray_size),
        )

    def get_reward(self, physics: dm_mujoco.Physics) -> float:
        return 0.0

    def action_spec(self, physics: dm_mujoco.Physics) -> specs.BoundedArray:
        low, high = WORKSPACE_MM
        return specs.BoundedArray((2,), np.float64, low, high, name="target_mm")

    def observation_spec(self, physics: dm_mujoco.Physics) -> OrderedDict:
        height, width = self._gray_size
        return OrderedDict(
            position_mm=specs.BoundedArray((2,), np.float64, *WORKSPACE_MM, name="position_mm"),
            gray=specs.Array((height, width), np.uint8, name="gray"),
        )

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()


class GantryEnvironment(control.Environment):
    """``dm_env.Environment`` over a scene; call :meth:`close` to release the GL context."""

    def __init__(
        self,
        scene: Scene,
        control_timestep_s: float = 0.5,
        time_limit_s: float = float("inf"),
        gray_size: tuple[int, int] = (64, 64),
        clip: bool = False,
    ) -> None:
        super().__init__(
            _physics_of(scene),
            GantryTask(scene, gray_size, clip),
            time_limit=time_limit_s,
            control_timestep=control_timestep_s,
        )

    def close(self) -> None:
        self.task.close()
        super().close()
