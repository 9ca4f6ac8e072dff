"""Where a configuration spent its goal choices on the bed: each goal at its position, sized
and coloured by the share of the run's iterations that chose it, its marker by its class
(learnable, in a distractor region, unreachable, changed by growth). Every seed's goals
(each seed draws its own) are drawn on one bed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agent.learner.goals import GOAL_CLASS_NAMES
from agent.learner.motor import MotorSpace
from agent.results.figures import new_figure, save_figure, workspace_axes
from agent.results.run_metrics import (
    changed_goal_share,
    goal_kinds,
    off_learnable_goal_share,
    random_changed_goal_share,
    random_goal_share,
)

MARKERS = {0: "o", 1: "X", 2: "s", 3: "^"}


def choice_shares(record: dict[str, np.ndarray]) -> np.ndarray:
    """(G,) the share of the run's goal choices that went to each goal."""
    goals = len(record["goal_position_mm"])
    return np.bincount(record["it_goal"], minlength=goals)[:goals] / max(1, len(record["it_goal"]))


def _share_caption(records: list[dict[str, np.ndarray]]) -> str:
    """The share on the goals that matter (off the learnable ones; for a growing bed, the
    changed ones after the change) beside a random goal's."""
    changed = [changed_goal_share(r) for r in records]
    if None in changed:
        off = np.mean([off_learnable_goal_share(r) for r in records])
        chance = np.mean([random_goal_share(r) for r in records])
        return f"off learnable goals {off:.2f} (a random goal: {chance:.2f})"
    on_changed = float(np.mean([s for s in changed if s is not None]))
    changed_chance = float(np.mean([random_changed_goal_share(r) or 0.0 for r in records]))
    return f"on changed goals after the change {on_changed:.2f} (a random goal: {changed_chance:.2f})"


def goal_choice_figure(name: str, records: list[dict[str, np.ndarray]], path: Path) -> None:
    """The bed of configuration ``name`` with every seed's goals (see the module docstring)."""
    figure, axis = new_figure(1, 1, (5.6, 5.0))
    shares = [choice_shares(record) for record in records]
    top = max(float(np.max(s)) for s in shares) or 1.0
    for goal_class, marker in MARKERS.items():
        positions, sizes = [], []
        for record, share in zip(records, shares, strict=True):
            mine = goal_kinds(record) == goal_class
            positions.append(record["goal_position_mm"][mine])
            sizes.append(share[mine])
        points, size = np.concatenate(positions), np.concatenate(sizes)
        if len(points):
            drawn = axis.scatter(
                points[:, 0],
                points[:, 1],
                s=20 + 400 * size / top,
                c=size,
                cmap="viridis",
                vmin=0.0,
                vmax=top,
                marker=marker,
                edgecolors="k",
                linewidths=0.5,
                label=GOAL_CLASS_NAMES[goal_class],
            )
    motor = MotorSpace.of_setup(records[0])
    workspace_axes(axis, motor, f"{name}: goal choices, {len(records)} seed(s)\n{_share_caption(records)}")
    figure.colorbar(drawn, ax=axis, label="share of the run's goal choices")
    axis.legend(loc="upper right", fontsize=7)
    save_figure(figure, path)
