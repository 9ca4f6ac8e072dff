"""How many test images and goals a run's image set can give, checked as soon as the set is
known (before a CAE is trained on it), and again once the test set is drawn; each refusal
names the setting to lower."""

from __future__ import annotations

import numpy as np

from agent.config_checks import lower_to
from agent.learner.motor import MotorSpace
from agent.runs.config import RunConfig
from agent.runs.test_images import check_cell_count, grid_spacing


def check_test_size(config: RunConfig, available: int, motor: MotorSpace) -> None:
    """``data.test_size`` against the ``available`` images the test set is drawn from."""
    if available < config.data.test_size:
        raise ValueError(
            f"data.test_size = {config.data.test_size} exceeds the {available} images to test on "
            f"inside the reachable workspace ({motor.low_mm:g}..{motor.high_mm:g} mm); "
            + lower_to("data.test_size", available)
        )


def check_goal_count(config: RunConfig, available: int) -> None:
    """``goals.count`` against the ``available`` reachable images besides the test set."""
    if available < config.goals.count:
        raise ValueError(
            f"goals.count = {config.goals.count} exceeds the {available} images inside the reachable "
            f"workspace besides the test set; {lower_to('goals.count', max(available, 0))}, lower "
            "data.test_size, or use a finer data.grid_spacing_mm"
        )


def check_image_counts(config: RunConfig, positions_mm: np.ndarray, motor: MotorSpace) -> None:
    """Before any long work: whether the image set at ``positions_mm`` holds the test set (or
    its grid the cells to render it at, off the grid), the goals besides it, and the cells
    for the other bed's ``goals.unreachable``. A test set
    held out from the CAE's training is drawn from fewer images, checked once the CAE is known."""
    reachable = int(motor.reaches(positions_mm).sum())
    workspace_mm = (motor.low_mm, motor.high_mm)
    tests = 0
    if config.goals.unreachable:
        check_cell_count(
            workspace_mm, grid_spacing(positions_mm), config.goals.unreachable, "goals.unreachable"
        )
    if config.data.test_source(config.simulator) == "off-grid":
        check_cell_count(workspace_mm, grid_spacing(positions_mm), config.data.test_size)
    else:
        check_test_size(config, reachable, motor)
        tests = config.data.test_size
    check_goal_count(config, reachable - tests)
