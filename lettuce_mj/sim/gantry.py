"""The simulated gantry: Grbl-like positions in mm, moves that return camera samples.

``move_to`` returns every camera sample taken along a move, in one of three modes:

- ``kinematic`` (default): the camera follows the straight line to the target and is
  rendered every ``spacing_mm`` and at the target, as the paper's replay simulator did.
- ``physics``: the position actuators drive the carriages; the camera is rendered every
  ``sample_interval_s`` of simulated time until the move settles, and once settled.
- ``endpoint``: only the target is rendered (what the authors' code effectively did).

Cost: each sample is one render (2-3 ms for a 64x64 grayscale image of a plant bed on
a 2-core CPU), so a move's cost grows with its length / ``spacing_mm``; in physics mode
stepping adds about 0.5 ms per simulated 0.1 s. Software rendering pays for every
triangle it is sent, so before each sample the objects whose bounding sphere cannot
reach the view are hidden (``GantryConfig.cull``); the pixels are those of the full scene.
A scene with distractors (a noisy TV, wind, a flickering light) has them redrawn before every
sample from a stream seeded by ``distractor_seed`` (lettuce_mj.sim.distractor_draws); the
stream is the gantry's state (:meth:`Gantry.state_dict`), so a run checkpoints it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext

import numpy as np

from lettuce_mj.sim._gl import import_mujoco
from lettuce_mj.sim.camera import CameraRenderer
from lettuce_mj.sim.distractor_draws import DistractorDraws, footprint_half_mm
from lettuce_mj.sim.sampling import GantryConfig, MoveSamples
from lettuce_mj.sim.scene import Scene, z_travel_mm
from lettuce_mj.sim.workspace import WORKSPACE_MM, check_target, kinematic_path, parse_target

mujoco = import_mujoco()


class ViewCuller:
    """Hides, for one render, the objects whose footprint cannot reach the camera's view.

    The test is conservative: a geom's bounding sphere against the view's footprint on
    the bed (its widest extent, since objects stand on the bed below the camera).
    Geoms are moved to a group the renderer does not draw and restored right after.
    """

    HIDDEN_GROUP = 5  # MuJoCo's default visual options draw geom groups 0-2 only
    MARGIN_MM = 10.0

    def __init__(self, scene: Scene, data: mujoco.MjData, aspect: float) -> None:
        model = scene.model
        self._model = model
        self._geoms = np.flatnonzero(scene.object_of_geom >= 0)
        self._groups = model.geom_group[self._geoms].copy()
        # objects are static (wind moves plants by less than the margin)
        self._xy_mm = data.geom_xpos[self._geoms, :2] * 1000.0
        half_view_mm = footprint_half_mm(scene, aspect)
        self._reach_mm = half_view_mm + model.geom_rbound[self._geoms, None] * 1000.0 + self.MARGIN_MM

    @contextmanager
    def only_near(self, camera_mm: np.ndarray) -> Iterator[None]:
        visible = np.all(np.abs(self._xy_mm - camera_mm) <= self._reach_mm, axis=1)
        self._model.geom_group[self._geoms] = np.where(visible, self._groups, self.HIDDEN_GROUP)
        try:
            yield
        finally:
            self._model.geom_group[self._geoms] = self._groups


class Gantry:
    """The X-Carve gantry of a :class:`Scene`, moved in mm and observed by its camera."""

    workspace_mm = WORKSPACE_MM

    def __init__(self, scene: Scene, config: GantryConfig | None = None, distractor_seed: int = 0) -> None:
        self.scene = scene
        self.config = config or GantryConfig()
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        self.camera = CameraRenderer(scene)
        self.distractors = DistractorDraws(scene, distractor_seed)
        self._culler: ViewCuller | None = None
        joint = mujoco.mjtObj.mjOBJ_JOINT
        actuator = mujoco.mjtObj.mjOBJ_ACTUATOR
        self._qpos = [self.model.jnt_qposadr[mujoco.mj_name2id(self.model, joint, n)] for n in "xy"]
        self._qvel = [self.model.jnt_dofadr[mujoco.mj_name2id(self.model, joint, n)] for n in "xy"]
        self._ctrl = [mujoco.mj_name2id(self.model, actuator, n) for n in "xy"]
        z_joint = mujoco.mj_name2id(self.model, joint, "z")
        self._z = (
            int(self.model.jnt_qposadr[z_joint]),
            int(self.model.jnt_dofadr[z_joint]),
            mujoco.mj_name2id(self.model, actuator, "z"),
        )
        self.z_travel_mm = z_travel_mm(self.model)
        self.reset()
        self._cull()
        self._scene_of_stage: Callable[[int], Scene] | None = None
        self.stage = 0

    def _cull(self) -> None:
        if self.config.cull:
            sizes = [self.config.gray_size, self.config.rgb_size]
            self._culler = ViewCuller(self.scene, self.data, max(w / h for h, w in sizes))

    def reset(self) -> None:
        """Back to the ``home`` keyframe (0, 0) at time 0, the z carriage at ``config.z_mm``."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, 0)
        if self.config.z_mm:
            self.set_z(self.config.z_mm)
        mujoco.mj_forward(self.model, self.data)

    @property
    def z_mm(self) -> float:
        """Height of the z carriage from home, mm (0 = home, negative = lowered)."""
        return float(self.data.qpos[self._z[0]]) * 1000.0

    def set_z(self, z_mm: float) -> None:
        """Put the z carriage at rest at ``z_mm`` (within its travel) without dynamics; it stays
        there through later moves, whose positions and checks are on x and y."""
        low, high = self.z_travel_mm
        if not (np.isfinite(z_mm) and low <= z_mm <= high):
            raise ValueError(
                f"z {z_mm} mm is outside the z travel [{low:g}, {high:g}] mm; give a height in it"
            )
        qpos, qvel, ctrl = self._z
        self.data.qpos[qpos] = z_mm / 1000.0
        self.data.qvel[qvel] = 0.0
        self.data.ctrl[ctrl] = z_mm / 1000.0
        mujoco.mj_forward(self.model, self.data)

    @property
    def gray_shape(self) -> tuple[int, int]:
        """(height, width) of the gray, depth and segmentation images."""
        return self.config.gray_size

    def position(self) -> np.ndarray:
        """Current (x, y) in mm, read from the joints (as Grbl reports WPos)."""
        return self.data.qpos[self._qpos] * 1000.0

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def teleport(self, *target: float, clip: bool = False) -> np.ndarray:
        """Put the carriages at ``(x, y)`` mm at rest, without dynamics; return the position."""
        target_mm, _ = check_target(parse_target(target), clip)
        self.place(target_mm)
        return self.position()

    def render_at(self, *target: float, clip: bool = False) -> MoveSamples:
        """Teleport to ``(x, y)`` mm and render one sample there."""
        target_mm, clipped = check_target(parse_target(target), clip)
        self.place(target_mm)
        return self._samples([self.observe()], target_mm, clipped)

    def move_to(self, *target: float, clip: bool = False) -> MoveSamples:
        """Move to ``(x, y)`` mm and return the camera samples along the way.

        Raises ValueError for NaN, inf, a wrong shape, or a target outside the
        workspace (unless ``clip`` is set, which clamps and sets ``clipped``).
        """
        target_mm, clipped = check_target(parse_target(target), clip)
        if self.config.mode == "physics":
            observations = self.drive(target_mm, self.observe)
        else:
            start = self.position()
            path = (
                target_mm[None]
                if self.config.mode == "endpoint"
                else kinematic_path(start, target_mm, self.config.spacing_mm)
            )
            observations = []
            for point in path:
                self.place(point)
                observations.append(self.observe())
        return self._samples(observations, target_mm, clipped)

    def place(self, position_mm: np.ndarray) -> None:
        """Put the carriages at rest at ``position_mm``, unchecked (scans go past the soft limits)."""
        self.data.qpos[self._qpos] = position_mm / 1000.0
        self.data.qvel[self._qvel] = 0.0
        self.data.ctrl[self._ctrl] = position_mm / 1000.0
        mujoco.mj_forward(self.model, self.data)

    def drive(self, target_mm: np.ndarray, observe: Callable[[], dict]) -> list[dict]:
        """Run the position actuators towards ``target_mm`` (checked by the caller), calling
        ``observe`` every ``sample_interval_s`` of simulated time and once settled."""
        config = self.config
        self.data.ctrl[self._ctrl] = target_mm / 1000.0
        steps_per_sample = max(1, round(config.sample_interval_s / self.model.opt.timestep))
        max_steps = round(config.max_move_s / self.model.opt.timestep)
        observations, steps = [], 0
        while steps < max_steps:
            mujoco.mj_step(self.model, self.data)
            steps += 1
            if self._settled(target_mm):
                break
            if steps % steps_per_sample == 0:
                observations.append(observe())
        observations.append(observe())
        return observations

    def _settled(self, target_mm: np.ndarray) -> bool:
        error_mm = np.abs(self.position() - target_mm).max()
        speed_mm_s = np.abs(self.data.qvel[self._qvel]).max() * 1000.0
        return error_mm <= self.config.settle_tolerance_mm and speed_mm_s < 5.0

    def observe(self) -> dict:
        """One sample at the current state: position, time and the configured channels."""
        position_mm = self.position()
        observation = {"position_mm": position_mm, "time_s": self.time_s}
        culled = self._culler.only_near(position_mm) if self._culler else nullcontext()
        with culled, self.distractors.drawn(self.data):
            observation |= self._render_channels()
        return observation

    def _render_channels(self) -> dict[str, np.ndarray]:
        config, data, camera = self.config, self.data, self.camera
        observation: dict[str, np.ndarray] = {}
        for channel in config.channels:
            if channel == "gray":
                observation[channel] = camera.gray(data, *config.gray_size)
            elif channel == "rgb":
                observation[channel] = camera.rgb(data, *config.rgb_size)
            elif channel == "depth":
                observation[channel] = camera.depth(data, *config.gray_size)
            else:
                observation[channel] = camera.segmentation(data, *config.gray_size)
        return observation

    def _samples(self, observations: list[dict], target_mm: np.ndarray, clipped: bool) -> MoveSamples:
        images = {c: np.stack([o[c] for o in observations]) for c in self.config.channels}
        return MoveSamples(
            positions_mm=np.stack([o["position_mm"] for o in observations]),
            times_s=np.array([o["time_s"] for o in observations]),
            target_mm=target_mm,
            clipped=clipped,
            images=images,
        )

    @property
    def view_half_extent_mm(self) -> tuple[float, float]:
        """Half the width (along x) and height (along y) of the gray images' view of the bed, mm."""
        height, width = self.config.gray_size
        home_mm = self.scene.camera_height_m * 1000.0  # the footprint grows with the camera's height
        half_x, half_y = footprint_half_mm(self.scene, width / height) * (home_mm + self.z_mm) / home_mm
        return float(half_x), float(half_y)

    def switch_scene(self, scene: Scene) -> None:
        """Render ``scene`` from now on: another bed under the same gantry (a grown one, say),
        with the carriages, their motion and the time as they are."""
        if scene.model.nq != self.model.nq or scene.model.nu != self.model.nu:
            raise ValueError("switch_scene takes a scene of the same gantry (other joints or actuators)")
        data = mujoco.MjData(scene.model)
        data.qpos[:], data.qvel[:], data.ctrl[:] = self.data.qpos, self.data.qvel, self.data.ctrl
        data.time = self.data.time
        mujoco.mj_forward(scene.model, data)
        self.camera.close()
        self.scene, self.model, self.data = scene, scene.model, data
        self.camera = CameraRenderer(scene)
        self._cull()

    def set_stages(self, scene_of_stage: Callable[[int], Scene]) -> None:
        """Give the bed stages (a growing bed): ``scene_of_stage(k)`` is the scene of stage ``k``,
        0 the one it renders now."""
        self._scene_of_stage = scene_of_stage

    def set_stage(self, stage: int) -> None:
        """Render the scene of stage ``stage`` from now on (see :meth:`set_stages`), the camera
        where it is."""
        if self._scene_of_stage is None:
            raise ValueError("this gantry's bed has no stages; give them with set_stages first")
        self.switch_scene(self._scene_of_stage(stage))
        self.stage = stage

    def state_dict(self) -> dict:
        """What a checkpoint needs beyond the position to continue identically: the
        distractors' stream."""
        return {"distractors": self.distractors.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.distractors.load_state_dict(state["distractors"])

    def world_scene(self) -> Scene:
        """The scene this gantry renders, for recordings (lettuce_mj.viewing.recording.SceneLogger)."""
        return self.scene

    def sampling_report(self) -> dict[str, float | int | str | None]:
        """What a run's summary should know about the samples: nothing for live renders
        (each is exact); the replay reports its distances to the recorded images."""
        return {}

    def close(self) -> None:
        self.camera.close()

    def __enter__(self) -> Gantry:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
