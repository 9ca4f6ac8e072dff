"""Menagerie-style model checks: every shipped scene compiles and steps cleanly."""

from pathlib import Path

import numpy as np
import pytest

from lettuce_mj.resources import mjcf_path
from lettuce_mj.sim._gl import import_mujoco

mujoco = import_mujoco()

SCENES = sorted(Path(mjcf_path("scene.xml")).parent.glob("*.xml"))


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_scene_compiles_and_steps_without_warnings(path):
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    steps_per_command = int(0.25 / model.opt.timestep)
    for _ in range(int(4.0 / 0.25)):  # 4 simulated seconds of random position commands
        data.ctrl[:] = rng.uniform(low, high)
        for _ in range(steps_per_command):
            mujoco.mj_step(model, data)
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    assert np.all(np.isfinite(data.qpos))


def test_gantry_has_home_keyframe_and_workspace_ranges():
    model = mujoco.MjModel.from_xml_path(str(mjcf_path("scene.xml")))
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home") == 0
    for joint in ("x", "y"):
        joint_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        np.testing.assert_allclose(model.jnt_range[joint_id], [0.0, 0.75])
    assert model.vis.quality.shadowsize == 0


def test_300mm_physics_move_settles_within_half_mm_in_under_a_second():
    model = mujoco.MjModel.from_xml_path(str(mjcf_path("scene.xml")))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.ctrl[:2] = 0.3  # x and y (z stays home)
    settled_at = None
    while data.time < 1.0:
        mujoco.mj_step(model, data)
        within = np.abs(data.qpos[:2] - 0.3).max() <= 0.0005
        settled_at = (settled_at or data.time) if within else None
    assert settled_at is not None and settled_at < 0.7
