"""The online forward (motor -> code) and inverse (code -> motor) models, and their fits.

Motor values are positions scaled to [0, 1] over the workspace's travel
(:class:`agent.learner.motor.MotorSpace`); codes are the CAE's 32-d latent vectors, not normalised.
"""

from __future__ import annotations

from collections.abc import Iterator

import torch
from torch import nn

from agent.networks.cae import LATENT_SIZE
from agent.networks.config import ModelsConfig

MOTOR_SIZE = 2


def _mlp(sizes: list[int]) -> nn.Sequential:
    """Dense layers with tanh between them and a linear output."""
    layers: list[nn.Module] = []
    for index, (size_in, size_out) in enumerate(zip(sizes, sizes[1:], strict=False)):
        layers.append(nn.Linear(size_in, size_out))
        if index < len(sizes) - 2:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def forward_model() -> nn.Sequential:
    """2 -> 32 tanh -> 320 tanh -> 320 tanh -> 32 linear."""
    return _mlp([MOTOR_SIZE, 32, 320, 320, LATENT_SIZE])


def inverse_model() -> nn.Sequential:
    """32 -> 32 tanh -> 320 tanh -> 320 tanh -> 2 linear."""
    return _mlp([LATENT_SIZE, 32, 320, 320, MOTOR_SIZE])


def epoch_orders(count: int, epochs: int, generator: torch.Generator) -> list[torch.Tensor]:
    """The sample order of each of ``epochs`` shuffled passes over ``count`` samples."""
    return [torch.randperm(count, generator=generator) for _ in range(epochs)]


def minibatches(
    count: int, epochs: int, minibatch: int, generator: torch.Generator
) -> Iterator[torch.Tensor]:
    """Index tensors of ``epochs`` shuffled passes over ``count`` samples, ``minibatch`` at a time."""
    for order in epoch_orders(count, epochs, generator):
        for start in range(0, count, minibatch):
            yield order[start : start + minibatch]


class OnlineModel:
    """The reference fit path: a network and a torch optimiser, plain autograd minibatch steps.

    :class:`agent.networks.fused.FusedMLP` computes the same fits faster; this one is kept as the
    readable definition that the fused path is tested against.
    """

    def __init__(self, network: nn.Module, config: ModelsConfig) -> None:
        self.network = network
        self.optimizer: torch.optim.Optimizer
        if config.optimizer == "adam":
            self.optimizer = torch.optim.Adam(network.parameters(), lr=config.lr)
        else:
            self.optimizer = torch.optim.SGD(
                network.parameters(), lr=config.lr, momentum=config.momentum, nesterov=config.nesterov
            )
        self.epochs = config.epochs
        self.minibatch = config.minibatch

    def fit(self, inputs: torch.Tensor, targets: torch.Tensor, generator: torch.Generator) -> None:
        """``epochs`` shuffled passes of MSE minibatch steps over (inputs, targets)."""
        inputs, targets = inputs.float(), targets.float()
        for index in minibatches(len(inputs), self.epochs, self.minibatch, generator):
            loss = nn.functional.mse_loss(self.network(inputs[index]), targets[index])
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()

    @torch.inference_mode()
    def predict(self, inputs: torch.Tensor) -> torch.Tensor:
        return self.network(inputs)

    def state_dict(self) -> dict:
        return {"network": self.network.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.network.load_state_dict(state["network"])
        self.optimizer.load_state_dict(state["optimizer"])
