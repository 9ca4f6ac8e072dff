"""A scene's distractors redrawn before every camera sample, from a seeded, counter-based stream.

A scene built from a layout with distractors lists them in ``Scene.metadata["distractors"]``
(lettuce_mj.beds.distractors). Before each sample :class:`DistractorDraws` writes draw ``n``
of its seed into the model (the noisy TV's tile colours, the moved plants' poses, the
flicker's light intensity), the camera renders, and the model gets its own values back, so
the compiled scene (and its fingerprint) never changes. Draw ``n`` depends on ``(seed, n)``
alone: the stream's whole state is those two integers, and a scan renders its variant ``k``
of a position as draw ``k``, in any order and in any process.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from lettuce_mj.sim._gl import import_mujoco
from lettuce_mj.sim.scene import Scene

mujoco = import_mujoco()

VIEW_MARGIN_MM = 10.0  # a footprint's edge pixels sample a little beyond it


def footprint_half_mm(scene: Scene, aspect: float) -> np.ndarray:
    """Half the camera's footprint (x, y) on the bed in mm, with the z carriage at home (its
    widest), for images of width/height ``aspect``."""
    fovy = np.radians(scene.model.cam_fovy[scene.camera_id])
    half_height_mm = scene.camera_height_m * 1000.0 * np.tan(fovy / 2)
    return np.array([half_height_mm * aspect, half_height_mm])


def distractors_in_view(scene: Scene, positions_mm: np.ndarray, aspect: float = 1.0) -> np.ndarray:
    """(N,) bool: whether the camera at each (x, y) mm sees a pixel some distractor can change
    (its footprint meets the distractor's ``reach_mm``)."""
    positions = np.asarray(positions_mm, dtype=np.float64).reshape(-1, 2)
    half = footprint_half_mm(scene, aspect) + VIEW_MARGIN_MM
    seen = np.zeros(len(positions), dtype=bool)
    for entry in scene.metadata.get("distractors", []):
        x0, y0, x1, y1 = entry["reach_mm"]
        centre, extent = np.array([(x0 + x1) / 2, (y0 + y1) / 2]), np.array([(x1 - x0) / 2, (y1 - y0) / 2])
        seen |= np.all(np.abs(positions - centre) <= half + extent, axis=1)
    return seen


def _ids(model: mujoco.MjModel, kind: mujoco.mjtObj, names: list[str]) -> np.ndarray:
    ids = np.array([mujoco.mj_name2id(model, kind, name) for name in names], dtype=np.int64)
    if (ids < 0).any():
        raise ValueError(f"distractor element {names[int(np.argmin(ids))]!r} is not in the compiled scene")
    return ids


class DistractorDraws:
    """Draws the distractors of ``scene`` for one sample at a time (see the module docstring)."""

    def __init__(self, scene: Scene, seed: int = 0) -> None:
        model = self._model = scene.model
        self.entries = scene.metadata.get("distractors", [])
        self.seed, self.sample = int(seed), 0
        self._tiles, self._bodies, self._lights = [], [], []
        for entry in self.entries:
            if entry["kind"] == "noisy-tv":
                self._tiles.append(_ids(model, mujoco.mjtObj.mjOBJ_GEOM, entry["geoms"]))
            elif entry["kind"] == "wind":
                limits = np.array(
                    [entry["shift_mm"] / 1000, entry["shift_mm"] / 1000, np.radians(entry["turn_deg"])]
                )
                self._bodies.append((_ids(model, mujoco.mjtObj.mjOBJ_BODY, entry["bodies"]), limits))
            else:
                (light,) = _ids(model, mujoco.mjtObj.mjOBJ_LIGHT, [entry["light"]])
                self._lights.append((int(light), tuple(entry["intensity"])))

    def __bool__(self) -> bool:
        return bool(self.entries)

    def state_dict(self) -> dict[str, int]:
        """The stream's state: its seed and the number of the next draw."""
        return {"seed": self.seed, "sample": self.sample}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.seed, self.sample = int(state["seed"]), int(state["sample"])

    def seek(self, sample: int) -> None:
        """Make draw ``sample`` the next one (a scan's variant ``k`` is draw ``k``)."""
        self.sample = int(sample)

    @contextmanager
    def drawn(self, data: mujoco.MjData) -> Iterator[None]:
        """The next draw applied to the model (and ``data``'s poses) while the body runs."""
        if not self.entries:
            yield
            return
        rng = np.random.default_rng([self.seed, self.sample])
        self.sample += 1
        model = self._model
        rgba, body_pos, body_quat = model.geom_rgba.copy(), model.body_pos.copy(), model.body_quat.copy()
        diffuse = model.light_diffuse.copy()
        for tiles in self._tiles:
            model.geom_rgba[tiles, :3] = rng.random((len(tiles), 3))
        for bodies, limits in self._bodies:
            shift_x, shift_y, turn = (rng.uniform(-1.0, 1.0, (len(bodies), 3)) * limits).T
            model.body_pos[bodies, 0] += shift_x
            model.body_pos[bodies, 1] += shift_y
            for body, angle in zip(bodies, turn, strict=True):
                turned = np.empty(4)
                mujoco.mju_mulQuat(
                    turned, np.array([np.cos(angle / 2), 0, 0, np.sin(angle / 2)]), body_quat[body]
                )
                model.body_quat[body] = turned
        for light, (low, high) in self._lights:
            model.light_diffuse[light] = rng.uniform(low, high)
        if self._bodies:
            mujoco.mj_kinematics(model, data)
        try:
            yield
        finally:
            model.geom_rgba[:], model.body_pos[:], model.body_quat[:] = rgba, body_pos, body_quat
            model.light_diffuse[:] = diffuse
            if self._bodies:
                mujoco.mj_kinematics(model, data)
