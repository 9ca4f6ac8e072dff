"""Forgetting and the exploration around the goals, from a run's columns.

Forgetting: for each goal and each evaluation, the goal's error then against its error at the
first evaluation after the goal was last chosen, while the agent chose other goals (the
paper's claim is that memory keeps this from growing). A positive change is forgetting, a
negative one backward transfer (the goal got easier without being practised). The change is
binned by the goal's age, the iterations since it was last chosen (:data:`AGE_EDGES`), and
summed up over the pairs at least :data:`FORGETTING_AGE` iterations old.

Exploration around the goals: over :data:`DENSITY_WINDOWS` equal spans of the run's
iterations, the share of commands that fell within :data:`GOAL_RADIUS_MM` of a goal, over the
share a uniform command would give (the discs' area in the workspace): 1 for no
concentration, above 1 where the commands gather around the goals.
"""

from __future__ import annotations

import numpy as np

AGE_EDGES = (0, 25, 50, 100, 200, 400, 800, np.inf)
FORGETTING_AGE = 100
GOAL_RADIUS_MM = 50.0
DENSITY_WINDOWS = 5


def last_chosen(it_goal: np.ndarray, goals: int, eval_iteration: np.ndarray) -> np.ndarray:
    """(E, G) the last iteration before each evaluation at which each goal was chosen; -1 if none.
    An evaluation at ``eval_iteration`` t follows iterations 0 .. t-1."""
    last = np.full((len(eval_iteration), goals), -1, np.int64)
    for goal in range(goals):
        chosen = np.flatnonzero(it_goal == goal)
        if len(chosen) == 0:
            continue
        before = np.searchsorted(chosen, eval_iteration) - 1  # the last chosen index < t
        last[:, goal] = np.where(before >= 0, chosen[np.maximum(before, 0)], -1)
    return last


def forgetting_pairs(
    errors: np.ndarray, eval_iteration: np.ndarray, it_goal: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(ages, changes): for each (evaluation, goal) whose goal was chosen before and evaluated
    since without being chosen again, the iterations since its last choice and its error's
    change from the first evaluation after that choice."""
    last = last_chosen(it_goal, errors.shape[1], eval_iteration)
    ages, changes = [], []
    for e, t in enumerate(eval_iteration):
        for goal in np.flatnonzero(last[e] >= 0):
            reference = int(np.searchsorted(eval_iteration, last[e, goal], side="right"))
            if reference < e:
                ages.append(t - (last[e, goal] + 1))
                changes.append(errors[e, goal] - errors[reference, goal])
    return np.array(ages, np.int64), np.array(changes, np.float64)


def forgetting(errors: np.ndarray, eval_iteration: np.ndarray, it_goal: np.ndarray) -> dict:
    """The forgetting summary: the mean change of the pairs at least :data:`FORGETTING_AGE`
    old (None without any) and the mean change per age bin."""
    ages, changes = forgetting_pairs(errors, eval_iteration, it_goal)
    old = ages >= FORGETTING_AGE
    bins = []
    for low, high in zip(AGE_EDGES[:-1], AGE_EDGES[1:], strict=True):
        inside = (ages >= low) & (ages < high)
        bins.append(
            {
                "age_from": int(low),
                "age_to": None if np.isinf(high) else int(high),
                "pairs": int(inside.sum()),
                "mean_change": float(changes[inside].mean()) if inside.any() else None,
            }
        )
    return {
        "age": FORGETTING_AGE,
        "pairs": int(old.sum()),
        "mean_change": float(changes[old].mean()) if old.any() else None,
        "by_age": bins,
    }


def uniform_share(goal_position_mm: np.ndarray, low_mm: float, high_mm: float, radius_mm: float) -> float:
    """The share of the workspace [low, high]^2 within ``radius_mm`` of a goal (on a 1 mm grid)."""
    axis = np.arange(low_mm + 0.5, high_mm, 1.0)
    x, y = np.meshgrid(axis, axis, indexing="ij")
    near = np.zeros(x.shape, bool)
    for gx, gy in goal_position_mm:
        near |= (x - gx) ** 2 + (y - gy) ** 2 <= radius_mm**2
    return float(near.mean())


def goal_density(
    commands_mm: np.ndarray, goal_position_mm: np.ndarray, low_mm: float, high_mm: float
) -> dict:
    """The commands' share within :data:`GOAL_RADIUS_MM` of a goal over the uniform share, in
    each of :data:`DENSITY_WINDOWS` spans of the run (None for an empty span)."""
    expected = uniform_share(goal_position_mm, low_mm, high_mm, GOAL_RADIUS_MM)
    distance = np.linalg.norm(commands_mm[:, None] - goal_position_mm[None], axis=2).min(axis=1)
    ratios = [
        float(np.mean(span <= GOAL_RADIUS_MM) / expected) if len(span) and expected else None
        for span in np.array_split(distance, DENSITY_WINDOWS)
    ]
    return {"radius_mm": GOAL_RADIUS_MM, "uniform_share": expected, "by_window": ratios}


def block_forgetting(
    errors: np.ndarray, eval_iteration: np.ndarray, goal_block: np.ndarray, phase_ends: np.ndarray
) -> dict:
    """Forgetting under a blocked goal schedule (agent.learner.schedule): each block's mean goal
    error at the last evaluation of its phase (at or before the phase's end) and at the run's
    last evaluation, and the rise between them (positive: forgotten); ``mean_rise`` over every
    block but the last, whose phase ends with the run."""
    blocks = []
    for block, phase_end in enumerate(phase_ends):
        members = goal_block == block
        at = int(np.searchsorted(eval_iteration, phase_end, side="right")) - 1
        at_phase, at_end = float(errors[at, members].mean()), float(errors[-1, members].mean())
        blocks.append(
            {
                "block": block,
                "goals": np.flatnonzero(members).tolist(),
                "phase_end": int(phase_end),
                "evaluated_at": int(eval_iteration[at]),
                "error_at_phase_end": at_phase,
                "error_at_run_end": at_end,
                "rise": at_end - at_phase,
            }
        )
    return {"by_block": blocks, "mean_rise": float(np.mean([b["rise"] for b in blocks[:-1]]))}
