"""A Gymnasium environment of the gantry, live-rendered or replayed from a scan store.

    import gymnasium as gym
    env = gym.make("lettuce_mj.envs.gym:LettuceGantry-v0", observations=("gray", "position"))
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

An action is a target in [-1, 1]^2, mapped linearly onto the 0..750 mm workspace (-1 -> 0
mm, +1 -> 750 mm; :meth:`GantryGymEnv.action_to_mm`). The camera moves there (``mode``:
``endpoint`` jumps, ``kinematic`` samples the straight path every ``spacing_mm``,
``physics`` runs the position actuators) and the observation is taken at the end of the
move: a ``Dict`` of the chosen keys among gray, rgb, depth, segmentation and position
(mm), or, for ``observations="gray"`` or ``"rgb"`` (one key, not a tuple), that image
alone as a uint8 ``Box`` with a channel axis, (H, W, C) or with ``channels_first`` (C, H,
W), as Gymnasium's image wrappers and Stable-Baselines3's ``CnnPolicy`` expect. The reward
is always 0: the environment is for agents with their own (intrinsic) objectives. Episodes
never terminate; the registered ids truncate after ``max_episode_steps``.
``reset(seed=...)`` draws the start position (and, given several ``layouts``, the bed)
from the environment's generator. ``z_mm`` (live beds) holds the z carriage below home for
the whole episode: a closer, narrower view.

Registered ids (the ``lettuce_mj.envs.gym:`` prefix imports this module first):
``LettuceGantry-v0`` renders live; ``LettuceGantryReplay-v0`` answers from a scan store
(``dataset=`` its path) with the nearest recorded images, without rendering.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from lettuce_mj.beds.bed import load_scene
from lettuce_mj.datasets.replay import ReplaySimulator
from lettuce_mj.envs.actions import checked_action
from lettuce_mj.sim.gantry import Gantry
from lettuce_mj.sim.sampling import GantryConfig, SampleMode
from lettuce_mj.sim.workspace import WORKSPACE_MM

OBSERVATION_KEYS = ("gray", "rgb", "depth", "segmentation", "position")
IMAGE_KEYS = ("gray", "rgb")
MAX_EPISODE_STEPS = 200


class GantryGymEnv(gymnasium.Env):
    """The camera gantry as a ``gymnasium.Env`` (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        observations: str | Sequence[str] = ("gray", "position"),
        layouts: Sequence[str | None] = (None,),
        dataset: str | None = None,
        mode: SampleMode = "endpoint",
        spacing_mm: float = 5.0,
        gray_size: tuple[int, int] = (64, 64),
        rgb_size: tuple[int, int] = (128, 128),
        random_start: bool = True,
        render_mode: str | None = None,
        z_mm: float = 0.0,
        channels_first: bool = False,
    ) -> None:
        if isinstance(observations, str) and observations not in IMAGE_KEYS:
            raise ValueError(
                f"observations={observations!r}: a single observation is an image, 'gray' or 'rgb'; "
                f"give a tuple for a Dict, e.g. observations=({observations!r},)"
            )
        if channels_first and not isinstance(observations, str):
            raise ValueError(
                "channels_first applies to a single image observation; "
                "give observations='gray' or observations='rgb'"
            )
        self._image_key = observations if isinstance(observations, str) else None
        self._channels_first = channels_first
        observations = (observations,) if isinstance(observations, str) else tuple(observations)
        unknown = [key for key in observations if key not in OBSERVATION_KEYS]
        if unknown or not observations:
            raise ValueError(f"observations {list(observations)}: choose from {', '.join(OBSERVATION_KEYS)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode={render_mode!r}; use None or 'rgb_array'")
        if not layouts:
            raise ValueError("layouts is empty; give at least one layout path (None: the default bed)")
        if dataset is not None and tuple(layouts) != (None,):
            raise ValueError("give dataset= (a replay of that store) or layouts= (live beds), not both")
        self.observation_keys = tuple(observations)
        self.layouts, self.dataset, self.render_mode = tuple(layouts), dataset, render_mode
        self.random_start = random_start
        channels = tuple(key for key in OBSERVATION_KEYS[:4] if key in observations)
        if render_mode == "rgb_array" and dataset is None and "rgb" not in channels:
            channels += ("rgb",)
        self._config = GantryConfig(
            mode=mode,
            spacing_mm=spacing_mm,
            channels=channels or ("gray",),
            gray_size=gray_size,
            rgb_size=rgb_size,
            z_mm=z_mm,
        )
        if dataset is not None and z_mm:
            raise ValueError("z_mm applies to live beds; a replay shows the heights its store was scanned at")
        self._layout: str | None = self.layouts[0]
        self._sim = self._make_simulator()
        self._last: dict[str, np.ndarray] = {}
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._dict_space = spaces.Dict({key: self._space(key) for key in self.observation_keys})
        self.observation_space: spaces.Space = self._dict_space
        if self._image_key is not None:
            shape = self._as_image(np.empty(self._dict_space[self._image_key].shape, np.uint8)).shape
            self.observation_space = spaces.Box(0, 255, shape, np.uint8)

    def _make_simulator(self) -> Gantry | ReplaySimulator:
        config = self._config
        if self.dataset is not None:
            return ReplaySimulator(self.dataset, config.mode, config.spacing_mm, config.channels)
        return Gantry(load_scene(self._layout), config)

    def _space(self, key: str) -> spaces.Space:
        height, width = self._sim.config.gray_size
        if key == "position":
            return spaces.Box(*WORKSPACE_MM, (2,), np.float32)
        if key == "gray":
            return spaces.Box(0, 255, (height, width), np.uint8)
        if key == "rgb":
            return spaces.Box(0, 255, (*self._sim.config.rgb_size, 3), np.uint8)
        if key == "depth":
            if self.dataset is not None:
                far_m = float(self._sim.recorded.images["depth"].max())
            else:  # nothing lies past the far clipping plane
                model = self._sim.scene.model
                far_m = float(model.stat.extent * model.vis.map.zfar)
            return spaces.Box(0.0, far_m, (height, width), np.float32)
        if self.dataset is not None:
            highest = int(self._sim.recorded.images["segmentation"].max())
        else:
            scenes = [self._sim.scene] + [load_scene(layout) for layout in self.layouts[1:]]
            highest = max(len(scene.metadata.get("plants", [])) for scene in scenes) - 1
        return spaces.Box(-1, max(highest, 0), (height, width), np.int32)

    @staticmethod
    def action_to_mm(action: np.ndarray) -> np.ndarray:
        """An action in [-1, 1]^2 as a target (x, y) in mm on the 0..750 mm workspace."""
        low, high = WORKSPACE_MM
        return low + (np.clip(np.asarray(action, np.float64), -1.0, 1.0) + 1.0) / 2.0 * (high - low)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict | np.ndarray, dict]:
        super().reset(seed=seed)
        if len(self.layouts) > 1:
            layout = self.layouts[int(self.np_random.integers(len(self.layouts)))]
            if layout != self._layout:
                self._sim.close()
                self._layout = layout
                self._sim = self._make_simulator()
        start = (options or {}).get("start_mm")
        if start is None:
            start = self.np_random.uniform(*WORKSPACE_MM, 2) if self.random_start else np.zeros(2)
        samples = self._sim.render_at(*np.asarray(start, np.float64))
        return self._observe(samples), {"layout": self._layout, "samples": 1}

    def step(self, action: np.ndarray) -> tuple[dict | np.ndarray, float, bool, bool, dict]:
        action = checked_action(action, self.action_space.shape, "a target (x, y) in [-1, 1]")
        samples = self._sim.move_to(*self.action_to_mm(action), clip=True)
        info = {"samples": len(samples.positions_mm), "path_mm": samples.positions_mm}
        return self._observe(samples), 0.0, False, False, info

    def _as_image(self, image: np.ndarray) -> np.ndarray:
        """An image with a channel axis, last or (``channels_first``) first."""
        image = image.reshape(*image.shape[:2], -1)
        return np.moveaxis(image, -1, 0) if self._channels_first else image

    def _observe(self, samples: Any) -> dict[str, np.ndarray] | np.ndarray:
        self._last = {channel: images[-1] for channel, images in samples.images.items()}
        observation = {}
        for key in self.observation_keys:
            if key == "position":
                observation[key] = samples.positions_mm[-1].astype(np.float32)
            else:
                observation[key] = self._last[key].astype(self._dict_space[key].dtype, copy=False)
        if self._image_key is not None:
            return self._as_image(observation[self._image_key])
        return observation

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the camera's last RGB image (a replay without RGB: its gray as RGB)."""
        if self.render_mode is None or not self._last:
            return None
        if "rgb" in self._last:
            return self._last["rgb"]
        gray = next(iter(self._last.values()))
        return np.repeat(np.asarray(gray, np.uint8)[..., None], 3, axis=2)

    def close(self) -> None:
        self._sim.close()
        super().close()


def replay_env(dataset: str | None = None, **kwargs: Any) -> GantryGymEnv:
    """The entry point of ``LettuceGantryReplay-v0``: a replay needs its scan store."""
    if dataset is None:
        raise ValueError(
            "LettuceGantryReplay-v0 needs dataset=<path of a scan store made by `lettuce-mj scan run`>"
        )
    return GantryGymEnv(dataset=dataset, **kwargs)


gymnasium.register("LettuceGantry-v0", entry_point=GantryGymEnv, max_episode_steps=MAX_EPISODE_STEPS)
gymnasium.register("LettuceGantryReplay-v0", entry_point=replay_env, max_episode_steps=MAX_EPISODE_STEPS)
