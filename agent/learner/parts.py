"""The loop's options as parts: objects the loop calls at fixed points of every iteration.

:func:`agent.learner.loop.run_iterations` runs the paper's twelve steps and names no option;
each option (the online CAE, the self-organising goals, several modalities) is a
:class:`LoopPart` that overrides the hooks it needs, listed by name in
:data:`agent.learner.part_table.PARTS`. The hooks, in the order the loop calls them:

- :meth:`LoopPart.encoder`: how samples become codes (a chain: each part may wrap the last);
- :meth:`LoopPart.aimed_goal_codes`: the goals aimed at now (a chain, like the encoder);
- :meth:`LoopPart.on_samples`: what one iteration chose and saw, before its fits;
- :meth:`LoopPart.after_fit`: after every fit of the forward and inverse models;
- :meth:`LoopPart.after_iteration`: once the iteration is counted, before any evaluation;
- :meth:`LoopPart.evaluation_targets` and :meth:`LoopPart.on_evaluation`: at each evaluation;
- :meth:`LoopPart.learning_rates`: named when the models diverge;
- :meth:`LoopPart.arrays`, :meth:`LoopPart.state_dict`, :meth:`LoopPart.load_state_dict`: its
  columns in metrics.npz and its entry (``key``) in the checkpoint.

A new option is one module with its part, its entry in the table, its config section and
its tests. The hooks see the loop's state as a :class:`LoopView`: the state
(agent.learner.loop_state.LoopState) holds the parts, so naming it here would be a circle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from agent.learner.config import LearnerConfig
from agent.learner.memory import EpisodicMemory, FitBatcher
from agent.learner.simulator import Samples, Simulator
from agent.learner.targets import Targets
from agent.networks.cae import CAE
from agent.networks.fit_paths import Model, ModelPair

CodesOf = Callable[[Samples], np.ndarray]
"""A move's samples -> their codes (N, code width)."""


@dataclass(frozen=True)
class Step:
    """What one iteration chose and saw."""

    iteration: int
    goal: int
    modality: int
    samples: Samples
    codes: np.ndarray


@dataclass(frozen=True)
class PartInputs:
    """What parts are built from, once the run's inputs are ready."""

    cae: CAE  # the (first modality's) CAE
    caes: list[CAE]  # one per modality
    targets: Targets
    goal_gray: np.ndarray  # the goal images
    test_gray: np.ndarray  # the test images
    pairs: list[ModelPair]  # the model pair of each modality


class LoopView(Protocol):
    """What a part's hooks see of the loop's state (agent.learner.loop_state.LoopState)."""

    iteration: int
    pairs: list[ModelPair]
    memory: EpisodicMemory
    batcher: FitBatcher

    @property
    def inverse(self) -> Model: ...


class LoopPart:
    """An option of the loop. Every hook does nothing until a part overrides it."""

    key: ClassVar[str]
    """Its entry in the checkpoint's loop state (and its name in the parts table)."""
    keeps_images: ClassVar[bool] = False
    """Whether memory and the fit batcher must keep each sample's image for it."""
    fit_seconds_key: ClassVar[str | None] = None
    """The run log's timing entry of its :meth:`after_fit` (None: counted with the fits)."""

    @classmethod
    def enabled(cls, config: LearnerConfig) -> bool:
        """Whether ``config`` asks for this part."""
        raise NotImplementedError

    @classmethod
    def build(cls, config: LearnerConfig, inputs: PartInputs) -> LoopPart:
        raise NotImplementedError

    def encoder(self, codes_of: CodesOf, sim: Simulator, cae: CAE) -> CodesOf:
        return codes_of

    def aimed_goal_codes(self, codes: np.ndarray) -> np.ndarray:
        return codes

    def on_samples(self, step: Step) -> None:
        return None

    def after_fit(self) -> None:
        return None

    def after_iteration(self, state: LoopView) -> None:
        return None

    def evaluation_targets(self, targets: Targets) -> Targets:
        return targets

    def on_evaluation(self, state: LoopView, targets: Targets) -> None:
        return None

    def learning_rates(self, config: LearnerConfig) -> dict[str, float]:
        """The config keys and values of the learning rates it trains with (for a divergence
        message)."""
        return {}

    def arrays(self) -> dict[str, np.ndarray]:
        return {}

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        return None
