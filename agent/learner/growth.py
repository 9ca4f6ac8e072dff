"""A bed that changes during the run (``[growth]``): the loop's part that grows it.

At each iteration of ``growth.at`` (before that iteration runs) the simulator changes to the
bed's next growth stage, where the plants of one square region are ``growth.days`` older, and
the goals and the test set are imaged again at their positions on the new bed (rendered
there, then encoded), so the goals aimed at and the evaluations are those of the current bed
from then on. A goal or test image whose pixels did not change keeps its code, and so do the
goals of another bed (``goals.unreachable``). Samples are
encoded as the loop encodes them, on the current stage: a replay's table of codes is made
again for each stage's scan.

``metrics.npz`` gets ``growth_iteration`` (the changes) and ``growth_goal_changed`` and
``growth_test_changed`` (per change, which goals and test images :meth:`Growth.changed`
counts as changed: their camera footprint reaches the region).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from agent.learner.codes import SampleCodes
from agent.learner.config import LearnerConfig
from agent.learner.growth_config import REACHABLE_MM, GrowthConfig
from agent.learner.parts import CodesOf, LoopPart, LoopView, PartInputs
from agent.learner.simulator import Samples, Simulator
from agent.learner.targets import Targets
from agent.networks.cae import CAE


@runtime_checkable
class GrowingBed(Protocol):
    """A simulator whose bed has growth stages (the live gantry and the replay, given their
    stages by agent.runs.run_inputs.with_growth)."""

    def set_stage(self, stage: int) -> None:
        """Show the bed at ``stage`` from now on, the camera where it is."""
        ...

    @property
    def view_half_extent_mm(self) -> tuple[float, float]:
        """Half the width (x) and height (y) of the camera's view of the bed, mm."""
        ...


class Growth(LoopPart):
    """The bed's stage, the goals' and test images' codes on it, and the record of each change:
    the loop's part for ``growth.at``."""

    key = "growth"

    @classmethod
    def enabled(cls, config: LearnerConfig) -> bool:
        return bool(config.growth.at)

    @classmethod
    def build(cls, config: LearnerConfig, inputs: PartInputs) -> Growth:
        targets = inputs.targets
        # self-organising goals are the map's nodes, not images at positions: they follow the
        # new bed through the samples they learn from, and only the evaluation's goals are re-imaged
        aims = config.goals.strategy != "som-online"
        return cls(config.growth, targets, inputs.caes, config.modality.names, aims, config.goals.count)

    def __init__(
        self,
        growth: GrowthConfig,
        targets: Targets,
        caes: Sequence[CAE],
        names: Sequence[str],
        aims: bool,
        bed_goals: int,
    ) -> None:
        self.growth = growth
        self.goal_positions_mm = targets.motor.to_mm(targets.goal_motor)
        self.test_positions_mm = targets.motor.to_mm(targets.test_motor)
        self.caes, self.names, self.aims = list(caes), tuple(names), aims
        self.bed_goals = bed_goals  # the first goals; those after are images of another bed (kept)
        self.stage = 0
        self.goal_codes, self.test_codes = targets.goal_codes.copy(), targets.test_codes.copy()
        self.iterations: list[int] = []
        self.goal_changed: list[np.ndarray] = []
        self.test_changed: list[np.ndarray] = []
        self._sim: Simulator | None = None
        self._view_half_mm: np.ndarray | None = None
        self._codes_of: CodesOf | None = None  # the loop's encoder, on the first bed
        self._stage_codes: CodesOf | None = None  # the same on the current stage, once it grew

    def encoder(self, codes_of: CodesOf, sim: Simulator, cae: CAE) -> CodesOf:
        """The loop's encoder on the current stage; a resumed run's bed goes back to its stage."""
        if not isinstance(sim, GrowingBed):
            raise ValueError(
                f"growth.at needs a simulator whose bed grows (the live gantry or the replay of the "
                f"bed's scans); this one, {type(sim).__name__}, has no growth stages"
            )
        if tuple(sim.workspace_mm) != REACHABLE_MM:
            raise ValueError(
                f"the simulator's workspace {sim.workspace_mm} mm is not the {REACHABLE_MM} mm the "
                "growth region was checked against (agent.learner.growth_config.REACHABLE_MM)"
            )
        self._sim, self._codes_of = sim, codes_of
        self._view_half_mm = np.asarray(sim.view_half_extent_mm, np.float64)
        if self.stage:
            self._enter(self.stage)
        return self._codes

    def _codes(self, samples: Samples) -> np.ndarray:
        codes_of = self._stage_codes or self._codes_of
        assert codes_of is not None, "the loop gives the encoder before any sample"
        return codes_of(samples)

    def _enter(self, stage: int) -> None:
        """Put the simulator's bed at ``stage`` and encode from it (a replay's new table)."""
        sim = self._sim
        assert isinstance(sim, GrowingBed)
        sim.set_stage(stage)
        per_modality = [SampleCodes(sim, cae, name) for cae, name in zip(self.caes, self.names, strict=True)]
        self._stage_codes = lambda samples: np.concatenate([codes(samples) for codes in per_modality], axis=1)

    def aimed_goal_codes(self, codes: np.ndarray) -> np.ndarray:
        return self.goal_codes if self.stage and self.aims else codes

    def after_iteration(self, state: LoopView) -> None:
        if self.stage < len(self.growth.at) and state.iteration == self.growth.at[self.stage]:
            self.grow(state.iteration)

    def evaluation_targets(self, targets: Targets) -> Targets:
        if not self.stage:
            return targets
        return dataclasses.replace(targets, goal_codes=self.goal_codes, test_codes=self.test_codes)

    def grow(self, iteration: int) -> None:
        """Change to the next stage and image the goals and test set again on it."""
        sim = self._sim
        assert sim is not None, "the loop gives the simulator (encoder) before any iteration"
        camera_mm = sim.position()
        bed_goals = self.bed_goals
        positions = np.concatenate([self.goal_positions_mm[:bed_goals], self.test_positions_mm])
        before = [sim.render_at(*position) for position in positions]
        self._enter(self.stage + 1)
        after = [sim.render_at(*position) for position in positions]
        sim.render_at(*camera_mm)  # the camera back where the last move left it
        codes = np.concatenate([self.goal_codes[:bed_goals], self.test_codes])
        for index, (old, new) in enumerate(zip(before, after, strict=True)):
            if not _same_images(old, new):
                codes[index] = self._codes(new)[0]
        self.goal_codes = np.concatenate([codes[:bed_goals], self.goal_codes[bed_goals:]])
        self.test_codes = codes[bed_goals:]
        self.stage += 1
        self.iterations.append(iteration)
        goal_changed = self.changed(self.goal_positions_mm)
        goal_changed[bed_goals:] = False
        self.goal_changed.append(goal_changed)
        self.test_changed.append(self.changed(self.test_positions_mm))

    def changed(self, positions_mm: np.ndarray) -> np.ndarray:
        """(N,) bool: whether the camera's footprint at each (x, y) mm reaches the growth region
        (elsewhere every stage looks the same, pixel for pixel)."""
        if self._view_half_mm is None:
            raise ValueError("changed() needs the camera's view: the part learns it when the loop starts")
        low, high = (np.asarray(corner) for corner in self.growth.region_mm)
        positions = np.asarray(positions_mm, np.float64).reshape(-1, 2)
        reaches = (positions + self._view_half_mm >= low) & (positions - self._view_half_mm <= high)
        return reaches.all(axis=1)

    def arrays(self) -> dict[str, np.ndarray]:
        """``growth_iteration`` (C,), ``growth_goal_changed`` (C, G), ``growth_test_changed`` (C, T)."""
        goals, tests = len(self.goal_positions_mm), len(self.test_positions_mm)
        return {
            "growth_iteration": np.array(self.iterations, np.int64),
            "growth_goal_changed": np.array(self.goal_changed, bool).reshape(-1, goals),
            "growth_test_changed": np.array(self.test_changed, bool).reshape(-1, tests),
        }

    def state_dict(self) -> dict:
        return {
            "stage": self.stage,
            "goal_codes": self.goal_codes.copy(),
            "test_codes": self.test_codes.copy(),
            "iterations": list(self.iterations),
            "goal_changed": [changed.copy() for changed in self.goal_changed],
            "test_changed": [changed.copy() for changed in self.test_changed],
        }

    def load_state_dict(self, state: dict) -> None:
        self.stage = int(state["stage"])
        self.goal_codes, self.test_codes = np.array(state["goal_codes"]), np.array(state["test_codes"])
        self.iterations = [int(iteration) for iteration in state["iterations"]]
        self.goal_changed = [np.array(changed, bool) for changed in state["goal_changed"]]
        self.test_changed = [np.array(changed, bool) for changed in state["test_changed"]]


def _same_images(first: Samples, second: Samples) -> bool:
    """Whether two samples carry the same pixels in every channel."""
    return all(np.array_equal(first.images[c], second.images[c], equal_nan=True) for c in first.images)
