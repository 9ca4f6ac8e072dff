"""What changes during a run: the log of everything recorded (:class:`Log`) and the loop's
state (:class:`LoopState`) that a checkpoint holds. The loop (agent.learner.loop), its
budget and its evaluation read and write them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from agent.learner.interest import InterestModel
from agent.learner.memory import EpisodicMemory, FitBatcher
from agent.learner.parts import LoopPart
from agent.learner.targets import Targets
from agent.networks.fit_paths import Model, ModelPair

OLD_LOG_NAMES = ("agent.loop.Log", "agent.learner.loop.Log")
"""Where :class:`Log` lived in earlier releases: checkpoints pickle it under those names."""


@dataclass
class Log:
    """Everything recorded during a run, one list entry per iteration, evaluation or sample."""

    goal: list[int] = field(default_factory=list)
    goal_random: list[bool] = field(default_factory=list)
    goal_fallback: list[bool] = field(default_factory=list)
    command: list[np.ndarray] = field(default_factory=list)
    command_random: list[bool] = field(default_factory=list)
    pe: list[float] = field(default_factory=list)
    lp_change: list[float] = field(default_factory=list)
    lp: list[np.ndarray] = field(default_factory=list)
    fits: list[int] = field(default_factory=list)
    sample_iteration: list[np.ndarray] = field(default_factory=list)
    sample_position_mm: list[np.ndarray] = field(default_factory=list)
    eval_iteration: list[int] = field(default_factory=list)
    eval_forward_mse: list[float] = field(default_factory=list)
    eval_inverse_mse: list[float] = field(default_factory=list)
    eval_forward_r2: list[float] = field(default_factory=list)
    eval_inverse_r2: list[float] = field(default_factory=list)
    eval_goal_error_mm: list[float] = field(default_factory=list)
    eval_goal_prediction: list[np.ndarray] = field(default_factory=list)
    eval_memory_fill: list[int] = field(default_factory=list)
    eval_memory_distinct: list[int] = field(default_factory=list)
    eval_memory_spread: list[float] = field(default_factory=list)
    eval_memory_code_variance: list[float] = field(default_factory=list)
    eval_fits: list[int] = field(default_factory=list)
    eval_samples: list[int] = field(default_factory=list)
    eval_forward_sq_error: list[np.ndarray] = field(default_factory=list)
    eval_inverse_sq_error: list[np.ndarray] = field(default_factory=list)
    total_samples: int = 0
    total_fits: int = 0
    seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(("render", "encode", "fit"), 0.0))

    def arrays(self) -> dict[str, np.ndarray]:
        """Columnar arrays: ``it_*`` per iteration, ``eval_*`` per evaluation, ``sample_*`` per sample."""

        def stack(values: list, shape: tuple, dtype: type) -> np.ndarray:
            return np.array(values, dtype) if values else np.zeros((0, *shape), dtype)

        lp_shape = (len(self.lp[0]),) if self.lp else (0,)
        tests = (len(self.eval_forward_sq_error[0]),) if self.eval_forward_sq_error else (0,)
        goals = (len(self.eval_goal_prediction[0]), 2) if self.eval_goal_prediction else (0, 2)
        return {
            "it_goal": stack(self.goal, (), np.int64),
            "it_goal_random": stack(self.goal_random, (), bool),
            "it_goal_fallback": stack(self.goal_fallback, (), bool),
            "it_command": stack(self.command, (2,), np.float64),
            "it_command_random": stack(self.command_random, (), bool),
            "it_pe": stack(self.pe, (), np.float64),
            "it_lp_change": stack(self.lp_change, (), np.float64),
            "it_lp": stack(self.lp, lp_shape, np.float64),
            "it_fits": stack(self.fits, (), np.int64),
            "sample_iteration": np.concatenate(self.sample_iteration)
            if self.sample_iteration
            else np.zeros(0, np.int64),
            "sample_position_mm": np.concatenate(self.sample_position_mm)
            if self.sample_position_mm
            else np.zeros((0, 2)),
            "eval_iteration": stack(self.eval_iteration, (), np.int64),
            "eval_forward_mse": stack(self.eval_forward_mse, (), np.float64),
            "eval_inverse_mse": stack(self.eval_inverse_mse, (), np.float64),
            "eval_forward_r2": stack(self.eval_forward_r2, (), np.float64),
            "eval_inverse_r2": stack(self.eval_inverse_r2, (), np.float64),
            "eval_goal_error_mm": stack(self.eval_goal_error_mm, (), np.float64),
            "eval_goal_prediction": stack(self.eval_goal_prediction, goals, np.float64),
            "eval_memory_fill": stack(self.eval_memory_fill, (), np.int64),
            "eval_memory_distinct": stack(self.eval_memory_distinct, (), np.int64),
            "eval_memory_spread": stack(self.eval_memory_spread, (), np.float64),
            "eval_memory_code_variance": stack(self.eval_memory_code_variance, (), np.float64),
            "eval_fits": stack(self.eval_fits, (), np.int64),
            "eval_samples": stack(self.eval_samples, (), np.int64),
            "eval_forward_sq_error": stack(self.eval_forward_sq_error, tests, np.float64),
            "eval_inverse_sq_error": stack(self.eval_inverse_sq_error, tests, np.float64),
        }

    def __setstate__(self, state: dict) -> None:
        """A log from a checkpoint; those written before the budgets lack their counters, those
        before the interest diagnostics their columns (fallbacks unknown: False; changes: NaN),
        those before the memory's content its columns (distinct -1, spread and variance NaN)."""
        self.__dict__.update(state)
        if "eval_memory_distinct" not in state:  # unknown for the evaluations before: NaN
            unknown = len(self.eval_iteration)
            self.eval_memory_distinct = [-1] * unknown
            self.eval_memory_spread = [float("nan")] * unknown
            self.eval_memory_code_variance = [float("nan")] * unknown
        if "goal_fallback" not in state:
            self.goal_fallback = [False] * len(self.goal)
            self.lp_change = [float("nan")] * len(self.goal)
        if "total_fits" not in state:
            self.total_fits = int(sum(self.fits))
            self.total_samples = int(sum(len(s) for s in self.sample_iteration))
            self.eval_fits, self.eval_samples = [], []
            self.eval_forward_sq_error, self.eval_inverse_sq_error = [], []


@dataclass
class LoopState:
    """Everything that changes during a run; checkpointing it makes a resume exact."""

    pairs: list[ModelPair]  # the forward and inverse model of each modality, in order
    interest: InterestModel
    memory: EpisodicMemory
    batcher: FitBatcher
    rngs: dict[str, np.random.Generator]
    shuffle: torch.Generator
    log: Log = field(default_factory=Log)
    iteration: int = 0
    parts: list[LoopPart] = field(default_factory=list)  # the options in use (agent.learner.parts)

    @property
    def forward(self) -> Model:
        """The first modality's forward model."""
        return self.pairs[0].forward

    @property
    def inverse(self) -> Model:
        """The first modality's inverse model."""
        return self.pairs[0].inverse

    def part(self, key: str) -> LoopPart | None:
        """The part of that name (agent.learner.part_table.PARTS), if the run uses it."""
        return next((part for part in self.parts if part.key == key), None)

    def goal_codes(self, targets: Targets) -> np.ndarray:
        """The goals aimed at now: the goal images' codes, as the parts give them."""
        codes = targets.goal_codes
        for part in self.parts:
            codes = part.aimed_goal_codes(codes)
        return codes

    def arrays(self) -> dict[str, np.ndarray]:
        """What metrics.npz holds: the log's columns, and those of the parts."""
        return self.log.arrays() | {k: v for part in self.parts for k, v in part.arrays().items()}

    def state_dict(self) -> dict:
        return {
            "forward": self.forward.state_dict(),
            "inverse": self.inverse.state_dict(),
            "interest": self.interest.state_dict(),
            "memory": self.memory.state_dict(),
            "batcher": self.batcher.state_dict(),
            "rngs": {name: rng.bit_generator.state for name, rng in self.rngs.items()},
            "shuffle": self.shuffle.get_state(),
            "log": self.log,
            "iteration": self.iteration,
        } | {part.key: part.state_dict() for part in self.parts}

    def load_state_dict(self, state: dict) -> None:
        self.forward.load_state_dict(state["forward"])
        self.inverse.load_state_dict(state["inverse"])
        self.interest.load_state_dict(state["interest"])
        self.memory.load_state_dict(state["memory"])
        self.batcher.load_state_dict(state["batcher"])
        for name, rng_state in state["rngs"].items():
            self.rngs[name].bit_generator.state = rng_state
        self.shuffle.set_state(state["shuffle"])
        self.log, self.iteration = state["log"], state["iteration"]
        for part in self.parts:
            part.load_state_dict(state[part.key])
