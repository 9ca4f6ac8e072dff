"""A dm_env environment of the gantry, built on dm_control's ``control.Environment``.

Each step commands a target (x, y) in mm, or (x, y, z) with ``with_z`` (z from 0, home, down
its travel), runs the position actuators for ``control_timestep_s`` of simulated time and
observes the camera and the carriage position. There is no extrinsic reward: the
environment is for exploration agents, which set their own goals.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from collections import OrderedDict

import numpy as np

from lettuce_mj.envs.actions import checked_action
from lettuce_mj.sim._gl import import_mujoco
from lettuce_mj.sim.camera import CameraRenderer
from lettuce_mj.sim.scene import Scene, z_travel_mm
from lettuce_mj.sim.workspace import WORKSPACE_MM, check_target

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

    def __init__(
        self, scene: Scene, gray_size: tuple[int, int] = (64, 64), clip: bool = False, with_z: bool = False
    ) -> None:
        self._scene = scene
        self._gray_size = gray_size
        self._clip = clip
        self._axes = ["x", "y", "z"] if with_z else ["x", "y"]
        self._z_travel_mm = z_travel_mm(scene.model)
        self._camera: CameraRenderer | None = None

    def initialize_episode(self, physics: dm_mujoco.Physics) -> None:
        if self._camera is None:
            self._camera = CameraRenderer(dataclasses.replace(self._scene, model=physics.model.ptr))
        physics.reset(keyframe_id=0)

    def before_step(self, action: np.ndarray, physics: dm_mujoco.Physics) -> None:
        action = checked_action(action, (len(self._axes),), f"a target ({', '.join(self._axes)}) in mm")
        target_mm, _ = check_target(action[:2], self._clip)
        if len(self._axes) == 3:
            low, high = self._z_travel_mm
            z_mm = float(action[2])
            if not low <= z_mm <= high:
                if not (self._clip and np.isfinite(z_mm)):
                    raise ValueError(
                        f"action {action.tolist()}: give (x, y, z) mm with z in [{low:g}, {high:g}]"
                    )
                z_mm = min(max(z_mm, low), high)
            target_mm = np.append(target_mm, z_mm)
        physics.named.data.ctrl[self._axes] = target_mm / 1000.0

    def get_observation(self, physics: dm_mujoco.Physics) -> OrderedDict:
        assert self._camera is not None, "initialize_episode runs before the first observation"
        # The joint limits are soft constraints: at the ends of travel a carriage can sit a few
        # nanometres past them. Report the position within the travel, as Grbl's WPos would.
        position_mm = np.clip(physics.named.data.qpos[["x", "y"]] * 1000.0, *WORKSPACE_MM)
        if len(self._axes) == 3:
            position_mm = np.append(
                position_mm, np.clip(physics.named.data.qpos["z"] * 1000.0, *self._z_travel_mm)
            )
        return OrderedDict(
            position_mm=position_mm,
            gray=self._camera.gray(physics.data.ptr, *self._gray_size),
        )

    def get_reward(self, physics: dm_mujoco.Physics) -> float:
        return 0.0

    def _bounds(self) -> tuple[float | np.ndarray, float | np.ndarray]:
        """The action and position bounds: the x/y workspace, and z's travel with ``with_z``."""
        low, high = WORKSPACE_MM
        if len(self._axes) == 2:
            return low, high
        return np.array([low, low, self._z_travel_mm[0]]), np.array([high, high, self._z_travel_mm[1]])

    def action_spec(self, physics: dm_mujoco.Physics) -> specs.BoundedArray:
        low, high = self._bounds()
        return specs.BoundedArray((len(self._axes),), np.float64, low, high, name="target_mm")

    def observation_spec(self, physics: dm_mujoco.Physics) -> OrderedDict:
        height, width = self._gray_size
        low, high = self._bounds()
        return OrderedDict(
            position_mm=specs.BoundedArray((len(self._axes),), np.float64, low, high, name="position_mm"),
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
        with_z: bool = False,
    ) -> None:
        super().__init__(
            _physics_of(scene),
            GantryTask(scene, gray_size, clip, with_z),
            time_limit=time_limit_s,
            control_timestep=control_timestep_s,
        )

    def close(self) -> None:
        self.task.close()
        super().close()
