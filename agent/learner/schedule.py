"""Goal schedules (``goals.schedule``): which goals the agent may choose at each iteration.

``free`` (the paper): every goal, always. ``blocked``: the goals, numbered by their x
position (then y), are split into ``goals.blocks`` blocks of consecutive goals, and the run's
iterations into as many equal phases; in phase k the interest model chooses only among block
k's goals, so every earlier block goes unpractised for the rest of the run (what the memory
is claimed to protect). ``blocked-region``: the same, and in phase k every command stays in
block k's strip of the workspace (x between the midpoints to the neighbouring blocks' goals):
a random command is drawn uniformly in the strip, the inverse model's is clipped to it. An
earlier strip is then never sampled again, but for the one move that leaves it at the start of
the next phase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.learner.interest import GoalChoice, InterestModel


@dataclass(frozen=True)
class GoalSchedule:
    """A blocked schedule over a run of ``iterations`` iterations."""

    blocks: tuple[np.ndarray, ...]
    """Each block's goal indices, in phase order."""
    phase_ends: np.ndarray
    """(B,) the iteration at which each phase ends (the next one's first iteration)."""
    strips: np.ndarray | None
    """(B, 2) each block's [low, high] x range in motor units; None without regions."""

    def phase_at(self, iteration: int) -> int:
        """The phase (and block) that ``iteration`` belongs to."""
        return int(np.searchsorted(self.phase_ends, iteration, side="right"))

    def choose(
        self, interest: InterestModel, rng: np.random.Generator, modalities: int, iteration: int
    ) -> tuple[int, int, GoalChoice]:
        """(goal, modality, the choice) at ``iteration``: :func:`choose_in_block` of its block."""
        return choose_in_block(interest, rng, modalities, self.blocks[self.phase_at(iteration)])

    def keep_command(self, command: np.ndarray, random: bool, iteration: int) -> np.ndarray:
        """``command`` at ``iteration``: kept in its block's strip (:func:`in_strip`) where the
        schedule has strips, else as it is."""
        return (
            command
            if self.strips is None
            else in_strip(command, random, self.strips[self.phase_at(iteration)])
        )

    def goal_block(self, goals: int) -> np.ndarray:
        """(goals,) each goal's block."""
        block = np.empty(goals, np.int64)
        for index, members in enumerate(self.blocks):
            block[members] = index
        return block


def goal_schedule(schedule: str, blocks: int, iterations: int, goal_motor: np.ndarray) -> GoalSchedule | None:
    """The schedule of ``goals.schedule`` for goals at ``goal_motor`` (G, 2) in a run of
    ``iterations``; None for ``free``."""
    if schedule == "free":
        return None
    order = np.lexsort((goal_motor[:, 1], goal_motor[:, 0]))  # by x, then y
    members = tuple(np.sort(part) for part in np.array_split(order, blocks))
    phase_ends = np.array([-(-(k + 1) * iterations // blocks) for k in range(blocks)], np.int64)
    strips = None
    if schedule == "blocked-region":
        x = goal_motor[:, 0]
        edges = [
            0.0,
            *((x[a].max() + x[b].min()) / 2 for a, b in zip(members[:-1], members[1:], strict=True)),
            1.0,
        ]
        strips = np.array([edges[:-1], edges[1:]]).T
    return GoalSchedule(members, phase_ends, strips)


def schedule_setup(schedule: GoalSchedule | None, goals: int) -> dict[str, np.ndarray]:
    """What setup.npz records of a blocked schedule (nothing for ``free``): ``goal_block``
    (each goal's block) and ``block_phase_end`` (each phase's last iteration + 1)."""
    if schedule is None:
        return {}
    return {"goal_block": schedule.goal_block(goals), "block_phase_end": schedule.phase_ends}


def choose_in_block(
    interest: InterestModel, rng: np.random.Generator, modalities: int, goals: np.ndarray
) -> tuple[int, int, GoalChoice]:
    """(goal, modality, the choice): the interest model's own rule (agent.learner.interest)
    applied to the (goal, modality) pairs of ``goals`` alone, as if they were every goal."""
    pairs = (goals[:, None] * modalities + np.arange(modalities)).ravel()
    view = InterestModel(len(pairs), interest.config, interest.code_scale)
    view.lp, view.attempts, view.goal_class = (
        interest.lp[pairs],
        interest.attempts[pairs],
        interest.goal_class[pairs],
    )
    choice = view.choose_goal(rng)
    goal, modality = divmod(int(pairs[choice.goal]), modalities)
    return goal, modality, choice._replace(goal=goal * modalities + modality)


def in_strip(command: np.ndarray, random: bool, strip: np.ndarray) -> np.ndarray:
    """``command`` (normalised) kept in the x range ``strip``: a random one rescaled into it
    (still uniform), the inverse model's clipped to it."""
    low, high = strip
    kept = command.copy()
    kept[0] = low + command[0] * (high - low) if random else np.clip(command[0], low, high)
    return kept
