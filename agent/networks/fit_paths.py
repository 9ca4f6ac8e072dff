"""The fit paths of the forward and inverse models, chosen by ``models.implementation``.

Each path builds one modality's pair of models and fits both on the same samples: the
inverse model first (code -> motor), then the forward model (motor -> code), each with its
own shuffles drawn in that order from the run's generator. The paths compute the same fits
to float rounding:

- ``batched`` (the default): both models stacked and stepped together
  (:class:`agent.networks.batched.BatchedPair`), torch's fused optimiser kernel where it exists;
- ``fused``: each model on its own hand-written path (:class:`agent.networks.fused.FusedMLP`),
  the default of earlier releases and the reference the batched path is tested against;
- ``autograd``: plain torch.optim steps (:class:`agent.networks.models.OnlineModel`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch

from agent.networks.batched import BatchedPair
from agent.networks.config import ModelsConfig
from agent.networks.fused import FusedMLP
from agent.networks.models import OnlineModel, forward_model, inverse_model


class Model(Protocol):
    """One online model as the loop, the evaluation and the checkpoints see it."""

    def predict(self, inputs: torch.Tensor) -> torch.Tensor: ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


class ModelPair(Protocol):
    """A modality's forward and inverse model and their joint fit."""

    @property
    def forward(self) -> Model: ...

    @property
    def inverse(self) -> Model: ...

    def fit(self, motor: torch.Tensor, code: torch.Tensor, generator: torch.Generator) -> None: ...

    def describe(self) -> str:
        """The path and the kernels it runs on, for the run's summary."""
        ...


@dataclass
class SeparatePair:
    """Two models fitted one after the other (the ``fused`` and ``autograd`` paths)."""

    forward: OnlineModel | FusedMLP
    inverse: OnlineModel | FusedMLP
    name: str

    def fit(self, motor: torch.Tensor, code: torch.Tensor, generator: torch.Generator) -> None:
        self.inverse.fit(code, motor, generator)
        self.forward.fit(motor, code, generator)

    def describe(self) -> str:
        return self.name


def model_pair(config: ModelsConfig) -> ModelPair:
    """A freshly initialised pair on ``config.implementation``'s path. The networks are built
    forward first, then inverse, so a seed gives the same initial weights on every path."""
    forward, inverse = forward_model(), inverse_model()
    if config.implementation == "batched":
        return BatchedPair(forward, inverse, config)
    kind = FusedMLP if config.implementation == "fused" else OnlineModel
    return SeparatePair(kind(forward, config), kind(inverse, config), config.implementation)
