"""The layering: the learner loads without MuJoCo; the simulator without torch or the agent."""

import subprocess
import sys

import pytest

LEARNER = (
    "agent.learner.loop",
    "agent.runs.run",
    "agent.recording",
    "agent.run_logger",
    "agent.cli.main",
    "agent.runs.sweep",
    "agent.results.report",
)
SIMULATOR = (
    "lettuce_mj.cli.main",
    "lettuce_mj.sim.gantry",
    "lettuce_mj.datasets.replay",
    "lettuce_mj.datasets.scan",
    "lettuce_mj.viewing.recording",
    "lettuce_mj.envs.dm_env",
    "lettuce_mj.envs.gym",
    "lettuce_mj.beds.bed_export",
)


def loaded_after_import(module: str, watched: tuple[str, ...]) -> list[str]:
    code = (
        f"import sys, {module}; watched = {watched!r}; "
        "print(' '.join(w for w in watched if any(m == w or m.startswith(w + '.') for m in sys.modules)))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return result.stdout.split()


@pytest.mark.parametrize("module", LEARNER)
def test_the_learner_loads_without_mujoco(module):
    assert loaded_after_import(module, ("mujoco", "dm_control")) == []


@pytest.mark.parametrize("module", SIMULATOR)
def test_the_simulator_loads_without_torch_or_the_agent(module):
    assert loaded_after_import(module, ("torch", "agent")) == []


def test_a_kinematic_replay_runs_without_mujoco(tmp_path):
    """The replay needs the path and the recording, not MuJoCo (only physics mode builds a model)."""
    code = (
        "import sys, numpy as np\n"
        "from lettuce_mj.datasets.grid import GridImages\n"
        "from lettuce_mj.datasets.replay import ReplaySimulator\n"
        "grid = np.array([(x, y) for y in range(0, 751, 50) for x in range(0, 751, 50)], float)\n"
        "images = GridImages(grid, {'gray': np.zeros((len(grid), 64, 64), np.uint8)})\n"
        "with ReplaySimulator(images, spacing_mm=5.0) as replay:\n"
        "    samples = replay.move_to(300.0, 400.0)\n"
        "print(len(samples), 'mujoco' in sys.modules)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["100", "False"]
