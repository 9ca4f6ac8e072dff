"""The Gymnasium environment: check_env on every registered id, a vector env, actions in mm."""

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import FrameStackObservation, ResizeObservation

from lettuce_mj.beds.layout import save_layout
from lettuce_mj.beds.layout_generators import grid_layout
from lettuce_mj.datasets.grid import Grid
from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan
from lettuce_mj.envs.gym import GantryGymEnv


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    return str(save_layout(grid_layout(2, columns=2, rows=2), tmp_path_factory.mktemp("bed") / "bed.json"))


@pytest.fixture(scope="module")
def store(tmp_path_factory, layout):
    path = tmp_path_factory.mktemp("scan") / "scan.zarr"
    config = ScanConfig(grid=Grid(75.0, 0.0, 750.0), channels=("gray", "segmentation"))
    scan(path, SceneSource.from_file(layout), config, progress=False)
    return str(path)


def made(env_id, **kwargs):
    return gymnasium.make(f"lettuce_mj.envs.gym:{env_id}", **kwargs)


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("LettuceGantry-v0", {"observations": ("gray", "depth", "segmentation", "position")}),
        ("LettuceGantry-v0", {"observations": ("rgb", "position"), "render_mode": "rgb_array"}),
        ("LettuceGantryReplay-v0", {"observations": ("gray", "segmentation", "position")}),
        ("LettuceGantryReplay-v0", {"observations": ("segmentation",)}),
    ],
)
def test_every_registered_id_passes_check_env_without_warnings(env_id, kwargs, layout, store):
    kwargs = kwargs | ({"dataset": store} if "Replay" in env_id else {"layouts": (layout,)})
    env = made(env_id, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=kwargs.get("render_mode") is None)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs) and info["samples"] == 1
    if kwargs.get("render_mode"):
        assert env.render().shape == (128, 128, 3)
    env.close()


def test_actions_map_onto_the_workspace_and_episodes_truncate(layout):
    env = made("LettuceGantry-v0", layouts=(layout,), max_episode_steps=3)
    np.testing.assert_array_equal(GantryGymEnv.action_to_mm(np.array([-1.0, 1.0])), [0.0, 750.0])
    env.reset(seed=0, options={"start_mm": (100.0, 100.0)})
    obs, reward, terminated, truncated, info = env.step(np.array([0.0, -0.5], np.float32))
    np.testing.assert_allclose(obs["position"], [375.0, 187.5], atol=1e-3)
    assert reward == 0.0 and not terminated and not truncated
    env.step(env.action_space.sample())
    assert env.step(env.action_space.sample())[3], "truncated after max_episode_steps"
    env.close()


def test_reset_seeds_the_start_and_the_layout_choice(layout, tmp_path):
    other = str(save_layout(grid_layout(9, columns=1, rows=1), tmp_path / "one.json"))
    env = made("LettuceGantry-v0", layouts=(layout, other))
    first = [(env.reset(seed=s)[0]["position"].tolist(), env.unwrapped._layout) for s in range(6)]
    again = [(env.reset(seed=s)[0]["position"].tolist(), env.unwrapped._layout) for s in range(6)]
    assert first == again and {chosen for _, chosen in first} == {layout, other}
    env.close()


def test_a_vector_env_of_two_steps(layout):
    envs = gymnasium.make_vec("lettuce_mj.envs.gym:LettuceGantry-v0", num_envs=2, layouts=(layout,))
    obs, _ = envs.reset(seed=1)
    assert obs["gray"].shape == (2, 64, 64) and not np.array_equal(obs["position"][0], obs["position"][1])
    for _ in range(2):
        obs, reward, terminated, truncated, _ = envs.step(envs.action_space.sample())
    assert obs["position"].shape == (2, 2) and reward.tolist() == [0.0, 0.0]
    envs.close()


def test_the_replay_id_needs_a_store_and_bad_keys_are_named():
    with pytest.raises(ValueError, match="needs dataset="):
        made("LettuceGantryReplay-v0")
    with pytest.raises(ValueError, match=r"observations \['ir'\]: choose from gray, rgb"):
        GantryGymEnv(observations=("ir",))


README_ASYNC = """
import gymnasium as gym

env = gym.make("lettuce_mj.envs.gym:LettuceGantry-v0", observations=("gray", "depth", "position"))
obs, info = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
envs = gym.make_vec("lettuce_mj.envs.gym:LettuceGantry-v0", num_envs=2, vectorization_mode="async")
obs, info = envs.reset(seed=0)
obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
assert obs["gray"].shape == (2, 64, 64) and obs["gray"].any()
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
assert obs["gray"].any(), "the parent still renders after forking its workers"
envs.close()
env.close()
print("stepped")
"""


def test_the_readme_async_vector_env_after_a_stepped_env_does_not_hang(tmp_path):
    script = tmp_path / "readme_async.py"
    script.write_text(README_ASYNC)
    try:
        result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("the README's async vector env hung for 60 s (a fork after a GL context was made)")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "stepped"


@pytest.mark.parametrize(
    ("action", "received"),
    [
        (np.zeros(1, np.float32), r"shape \(1,\) float32"),
        (np.zeros(3, np.float32), r"shape \(3,\) float32"),
        (0.5, r"shape \(\) float64"),
        (None, r"shape \(\) object"),
        (np.array([0.5 + 0.5j, 0.0]), r"shape \(2,\) complex128"),
        (["a", "b"], r"shape \(2,\) <U1"),
    ],
)
def test_a_wrong_shape_or_dtype_action_is_refused_naming_both(layout, action, received):
    env = GantryGymEnv(layouts=(layout,))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"action of {received}: expected shape \(2,\) of real numbers"):
        env.step(action)
    env.close()


def test_a_single_image_observation_is_a_uint8_box_that_gymnasiums_image_wrappers_take(layout):
    env = made("LettuceGantry-v0", layouts=(layout,), observations="gray")
    assert env.observation_space == spaces.Box(0, 255, (64, 64, 1), np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    stacked = FrameStackObservation(ResizeObservation(env, (32, 32)), 4)
    obs, _ = stacked.reset(seed=0)
    obs = stacked.step(stacked.action_space.sample())[0]
    assert obs.shape == (4, 32, 32, 1) and obs.dtype == np.uint8 and stacked.observation_space.contains(obs)
    assert obs[-1].std() > 0, "the frame shows the bed"
    stacked.close()


@pytest.mark.parametrize(("key", "shape"), [("gray", (1, 64, 64)), ("rgb", (3, 128, 128))])
def test_channels_first_puts_the_channel_axis_first_with_the_dict_images_pixels(layout, key, shape):
    image_env = GantryGymEnv(layouts=(layout,), observations=key, channels_first=True)
    dict_env = GantryGymEnv(layouts=(layout,), observations=(key,))
    assert image_env.observation_space == spaces.Box(0, 255, shape, np.uint8)
    image, _ = image_env.reset(options={"start_mm": (300.0, 200.0)})
    pixels = dict_env.reset(options={"start_mm": (300.0, 200.0)})[0][key]
    np.testing.assert_array_equal(image, np.moveaxis(pixels.reshape(*pixels.shape[:2], -1), -1, 0))
    image_env.close()
    dict_env.close()


def test_a_single_observation_must_be_an_image_and_channels_first_needs_one():
    with pytest.raises(
        ValueError, match=r"observations='depth': a single observation is an image, 'gray' or"
    ):
        GantryGymEnv(observations="depth")
    with pytest.raises(ValueError, match=r"channels_first applies to a single image observation"):
        GantryGymEnv(observations=("gray", "position"), channels_first=True)


def test_stable_baselines3_cnn_policy_trains_on_the_image_observation(layout):
    from stable_baselines3 import PPO

    env = made("LettuceGantry-v0", layouts=(layout,), observations="gray", max_episode_steps=8)
    model = PPO("CnnPolicy", env, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=16)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action)
    env.close()
