"""The online forward (motor -> code) and inverse (code -> motor) models, and their fits.

Motor values are normalised positions, mm / 750, so in [0, 1]; codes are the CAE's
32-d latent vectors, not normalised.
"""

from __future__ import annotations

import torch
from torch import nn

from agent.cae import LATENT_SIZE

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


class OnlineModel:
    """The reference fit path: a network and a torch optimiser, plain autograd minibatch steps.

    :class:`agent.fused.FusedMLP` computes the same fits faster; this one is kept as the
    readable definition that the fused path is tested against.
    """

    def __init__(
        self,
        network: nn.Module,
        optimizer: str,
        lr: float,
        momentum: float,
        nesterov: bool,
        epochs: int,
        minibatch: int,
    ) -> None:
        self.network = network
        if optimizer == "adam":
            self.optimizer = torch.optim.Adam(network.parameters(), lr=lr)
        else:
            self.optimizer = torch.optim.SGD(
                network.parameters(), lr=lr, momentum=momentum, nesterov=nesterov
            )
        self.epochs = epochs
        self.minibatch = minibatch

    def fit(self, inputs: torch.Tensor, targets: torch.Tensor, generator: torch.Generator) -> None:
        """``epochs`` shuffled passes of MSE minibatch steps over (inputs, targets)."""
        inputs, targets = inputs.float(), targets.float()
        for _ in range(self.epochs):
            order = torch.randperm(len(inputs), generator=generator)
            for start in range(0, len(order), self.minibatch):
                index = order[start : start + self.minibatch]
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
