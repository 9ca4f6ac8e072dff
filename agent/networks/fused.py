"""The fast fit path: the same MLP fits as :class:`agent.networks.models.OnlineModel`, by hand.

Every parameter of the network is a view into one flat tensor (and every gradient into
another), so an optimiser step is a handful of element-wise ops on two flat vectors.
Forward and backward passes of the tanh MLP are written out with ``out=`` tensors
preallocated per minibatch size, so a step allocates nothing and runs about a third of
the kernels autograd would. The math is that of the reference path: the same shuffles
(one ``randperm`` per epoch from the same generator), the same minibatches, MSE loss
averaged over all elements, and torch's SGD (momentum, optional Nesterov) or Adam
update; results agree with the reference to float rounding.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from agent.networks.config import ModelsConfig
from agent.networks.models import minibatches

ADAM_BETAS = (0.9, 0.999)
ADAM_EPS = 1e-8


class _Buffers:
    """Per-minibatch-size scratch: the gathered batch, each layer's activation and gradient."""

    def __init__(self, rows: int, sizes: list[int]) -> None:
        self.inputs = torch.empty(rows, sizes[0])
        self.targets = torch.empty(rows, sizes[-1])
        self.activations = [torch.empty(rows, size) for size in sizes[1:]]
        self.gradients = [torch.empty(rows, size) for size in sizes[1:]]  # of activations
        self.hidden = [torch.empty(rows, size) for size in sizes[1:-1]]  # of pre-tanh sums


class FusedMLP:
    """A tanh MLP (``nn.Sequential`` of Linear/Tanh, linear output) with its optimiser, fused."""

    def __init__(self, network: nn.Sequential, config: ModelsConfig) -> None:
        self.network = network
        self.linears = [layer for layer in network if isinstance(layer, nn.Linear)]
        self.sizes = [self.linears[0].in_features] + [layer.out_features for layer in self.linears]
        self.optimizer, self.lr = config.optimizer, config.lr
        self.momentum, self.nesterov = config.momentum, config.nesterov
        self.epochs, self.minibatch = config.epochs, config.minibatch
        parameters = [p for layer in self.linears for p in (layer.weight, layer.bias)]
        self.flat = torch.cat([p.detach().reshape(-1) for p in parameters])
        self.grad = torch.zeros_like(self.flat)
        self.weights: list[torch.Tensor] = []
        self.biases: list[torch.Tensor] = []
        self.weight_grads: list[torch.Tensor] = []
        self.bias_grads: list[torch.Tensor] = []
        offset = 0
        for layer in self.linears:
            for param, values, grads in (
                (layer.weight, self.weights, self.weight_grads),
                (layer.bias, self.biases, self.bias_grads),
            ):
                view = slice(offset, offset + param.numel())
                param.data = self.flat[view].view_as(param)
                values.append(param.data)
                grads.append(self.grad[view].view_as(param))
                offset += param.numel()
        self.transposed = [w.t() for w in self.weights]
        self.state = self._fresh_optimizer_state()
        self._buffers: dict[int, _Buffers] = {}

    def _fresh_optimizer_state(self) -> dict:
        self._denominator = torch.empty_like(self.flat)  # Adam's scratch
        if self.optimizer == "adam":
            return {"step": 0, "m": torch.zeros_like(self.flat), "v": torch.zeros_like(self.flat)}
        return {"step": 0, "momentum": torch.zeros_like(self.flat)}

    def _buffers_for(self, rows: int) -> _Buffers:
        if rows not in self._buffers:
            self._buffers[rows] = _Buffers(rows, self.sizes)
        return self._buffers[rows]

    def fit(self, inputs: torch.Tensor, targets: torch.Tensor, generator: torch.Generator) -> None:
        """``epochs`` shuffled passes of minibatch MSE steps over (inputs, targets)."""
        inputs, targets = inputs.float(), targets.float()
        for index in minibatches(len(inputs), self.epochs, self.minibatch, generator):
            buffers = self._buffers_for(len(index))
            torch.index_select(inputs, 0, index, out=buffers.inputs)
            torch.index_select(targets, 0, index, out=buffers.targets)
            self._gradient(buffers)
            self._update()

    def _gradient(self, b: _Buffers) -> None:
        """Forward and backward of the MSE loss on one minibatch into ``self.grad``."""
        last = len(self.linears) - 1
        below = b.inputs
        for i in range(last + 1):
            out = b.activations[i]
            torch.addmm(self.biases[i], below, self.transposed[i], out=out)
            if i < last:
                torch.tanh(out, out=out)
            below = out
        delta = b.gradients[last]
        torch.sub(b.activations[last], b.targets, out=delta)
        delta.mul_(2.0 / delta.numel())
        for i in range(last, -1, -1):
            below = b.activations[i - 1] if i > 0 else b.inputs
            torch.mm(delta.t(), below, out=self.weight_grads[i])
            torch.sum(delta, 0, out=self.bias_grads[i])
            if i == 0:
                break
            upstream, summed = b.gradients[i - 1], b.hidden[i - 1]
            torch.mm(delta, self.weights[i], out=upstream)
            torch.ops.aten.tanh_backward.grad_input(upstream, below, grad_input=summed)
            delta = summed

    def _update(self) -> None:
        state, grad, flat = self.state, self.grad, self.flat
        state["step"] += 1
        if self.optimizer == "adam":
            beta1, beta2 = ADAM_BETAS
            m, v, step = state["m"], state["v"], state["step"]
            m.lerp_(grad, 1 - beta1)
            v.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            denom = torch.sqrt(v, out=self._denominator)
            denom.mul_(1 / math.sqrt(1 - beta2**step)).add_(ADAM_EPS)
            flat.addcdiv_(m, denom, value=-self.lr / (1 - beta1**step))
            return
        buf = state["momentum"]
        if self.momentum == 0:
            flat.add_(grad, alpha=-self.lr)
            return
        torch.add(grad, buf, alpha=self.momentum, out=buf)  # buf = momentum * buf + grad
        if self.nesterov:
            flat.add_(grad, alpha=-self.lr).add_(buf, alpha=-self.lr * self.momentum)
        else:
            flat.add_(buf, alpha=-self.lr)

    @torch.inference_mode()
    def predict(self, inputs: torch.Tensor) -> torch.Tensor:
        return self.network(inputs)

    def state_dict(self) -> dict:
        state = {k: v.clone() if isinstance(v, torch.Tensor) else v for k, v in self.state.items()}
        return {"network": self.network.state_dict(), "optimizer": state}

    def load_state_dict(self, state: dict) -> None:
        self.network.load_state_dict(state["network"])  # copies into the views of self.flat
        for key, value in state["optimizer"].items():
            if isinstance(value, torch.Tensor):
                self.state[key].copy_(value)
            else:
                self.state[key] = value
