"""Backend selection: an unavailable MUJOCO_GL gives one clear error naming the packages."""

import os
import subprocess
import sys

import pytest

from lettuce_mj.sim._gl import backend_problem

RENDER_SNIPPET = (
    "from lettuce_mj.sim.scene import placeholder_scene\n"
    "from lettuce_mj.sim.gantry import Gantry\n"
    "Gantry(placeholder_scene()).render_at(10, 10)\n"
)


def _run(env_update):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    env.update(env_update)
    return subprocess.run([sys.executable, "-c", RENDER_SNIPPET], env=env, capture_output=True, text=True)


def test_backend_without_display_is_reported_with_install_hint():
    result = _run({"MUJOCO_GL": "glfw"})
    assert result.returncode != 0
    assert "RenderBackendError" in result.stderr
    assert "MUJOCO_GL=glfw" in result.stderr and "DISPLAY" in result.stderr
    assert "libegl1 libopengl0 libgl1-mesa-dri" in result.stderr and "libosmesa6" in result.stderr
    assert "AttributeError" not in result.stderr


def test_unknown_backend_is_reported():
    result = _run({"MUJOCO_GL": "vulkan"})
    assert result.returncode != 0
    assert "unknown backend 'vulkan'" in result.stderr


@pytest.mark.skipif(backend_problem("osmesa") is None, reason="OSMesa is installed here")
def test_missing_osmesa_library_is_named():
    result = _run({"MUJOCO_GL": "osmesa"})
    assert result.returncode != 0
    assert "libOSMesa.so.8 is missing" in result.stderr and "libosmesa6" in result.stderr


def test_default_selection_finds_a_headless_backend():
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    code = RENDER_SNIPPET + "import os; print(os.environ['MUJOCO_GL'])\n"
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() in ("egl", "osmesa")
    assert result.stderr == ""  # renderers close cleanly at exit: nothing printed
