"""The dm_env environment over dm_control: specs, reset, steps toward commanded targets."""

import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

from lettuce_mj.envs.dm_env import GantryEnvironment


@pytest.fixture
def env(one_marker_scene):
    environment = GantryEnvironment(one_marker_scene, control_timestep_s=0.5, time_limit_s=2.0)
    yield environment
    environment.close()


def test_specs_and_reset(env):
    action_spec = env.action_spec()
    assert action_spec.shape == (2,) and action_spec.minimum == 0.0 and action_spec.maximum == 750.0
    step = env.reset()
    assert step.first()
    env.observation_spec()["gray"].validate(step.observation["gray"])
    np.testing.assert_allclose(step.observation["position_mm"], [0.0, 0.0])


def test_steps_drive_the_carriages_to_the_target(env):
    env.reset()
    step = env.step(np.array([300.0, 400.0]))
    np.testing.assert_allclose(step.observation["position_mm"], [300.0, 400.0], atol=0.5)
    assert step.reward == 0.0
    # the marker at (300, 400) is now under the camera: the image centre differs from the corners
    gray = step.observation["gray"].astype(int)
    assert abs(gray[32, 32] - gray[0, 0]) > 10
    for _ in range(3):
        step = env.step(np.array([300.0, 400.0]))
    assert step.last()  # 2 s time limit at 0.5 s per step


def test_out_of_workspace_action_is_rejected(env):
    env.reset()
    with pytest.raises(ValueError, match="outside the workspace"):
        env.step(np.array([900.0, 0.0]))


def test_observations_stay_within_their_specs_at_the_corners(env):
    env.reset()
    spec = env.observation_spec()
    for corner in ([750.0, 750.0], [0.0, 0.0], [750.0, 0.0]):
        for _ in range(2):
            step = env.step(np.array(corner))
            for name, value in step.observation.items():
                spec[name].validate(value)


class TestDmEnvContract(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """dm_env's own checks: specs hold on reset, on a fresh step and over long random runs."""

    def make_object_under_test(self):
        from lettuce_mj.sim.scene import Marker, marker_scene

        scene = marker_scene([Marker(x_mm=300.0, y_mm=400.0, radius_mm=20.0, height_mm=10.0)])
        environment = GantryEnvironment(scene, control_timestep_s=0.5, time_limit_s=5.0)
        self.addCleanup(environment.close)
        return environment


def test_with_z_the_action_and_position_carry_the_camera_height(one_marker_scene):
    environment = GantryEnvironment(one_marker_scene, control_timestep_s=0.5, with_z=True)
    try:
        spec = environment.action_spec()
        assert spec.shape == (3,)
        np.testing.assert_allclose([spec.minimum, spec.maximum], [[0, 0, -65], [750, 750, 0]])
        home = environment.reset()
        np.testing.assert_allclose(home.observation["position_mm"], [0.0, 0.0, 0.0])
        step = environment.step(np.array([300.0, 400.0, -40.0]))
        np.testing.assert_allclose(step.observation["position_mm"], [300.0, 400.0, -40.0], atol=0.5)
        with pytest.raises(ValueError, match=r"give \(x, y, z\) mm with z in \[-65, 0\]"):
            environment.step(np.array([300.0, 400.0, -90.0]))
    finally:
        environment.close()


@pytest.mark.parametrize(
    ("action", "received"),
    [
        (np.zeros(3), r"shape \(3,\) float64"),
        (np.zeros(5), r"shape \(5,\) float64"),
        (np.zeros(1), r"shape \(1,\) float64"),
        (np.float64(300.0), r"shape \(\) float64"),
        (None, r"shape \(\) object"),
        (np.array([300 + 1j, 400]), r"shape \(2,\) complex128"),
    ],
)
def test_a_wrong_shape_or_dtype_action_is_refused_naming_both(env, action, received):
    env.reset()
    with pytest.raises(ValueError, match=rf"action of {received}: expected shape \(2,\) of real numbers"):
        env.step(action)


def test_with_z_an_xy_action_is_refused(one_marker_scene):
    environment = GantryEnvironment(one_marker_scene, with_z=True)
    try:
        environment.reset()
        with pytest.raises(ValueError, match=r"action of shape \(2,\) float64: expected shape \(3,\)"):
            environment.step(np.array([300.0, 400.0]))
    finally:
        environment.close()
