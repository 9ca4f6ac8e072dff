"""The default fit path: the forward and the inverse model stepped together, as one stacked MLP.

The two networks (2-32-320-320-32 and 32-32-320-320-2) share their hidden shapes, so with the
forward model's input and the inverse model's output zero-padded to 32 they stack into one
network of two members: every layer is one batched product (``baddbmm``/``bmm``) for both, and
the optimiser is one pass (torch's fused Adam or SGD kernel where it exists) over one flat
tensor of both models' parameters. The padding stays exactly zero: its inputs and its targets
are zero, so its gradients are zero, and so are its Adam moments and its updates.

Each model sees the same minibatches as on the reference paths
(:class:`agent.networks.fused.FusedMLP`, :class:`agent.networks.models.OnlineModel`), which
fit the inverse model first and then the forward model: the inverse model's shuffles are
drawn first from the generator, then the forward model's, and the steps then run in
lockstep. Results agree with the reference paths to float rounding.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from agent.networks.config import ModelsConfig
from agent.networks.models import epoch_orders

ADAM_BETAS = (0.9, 0.999)
ADAM_EPS = 1e-8
INVERSE, FORWARD = 0, 1  # member order in the stacked tensors


def fused_kernels_available() -> bool:
    """Whether this torch build has the single-kernel CPU optimiser steps (``_fused_adam_``,
    ``_fused_sgd_``); without them the update runs as a few element-wise ops."""
    try:
        probe = [torch.zeros(1)]
        torch._fused_sgd_(
            probe,
            [torch.zeros(1)],
            [],
            weight_decay=0.0,
            momentum=0.0,
            lr=0.0,
            dampening=0.0,
            nesterov=False,
            maximize=False,
            is_first_step=False,
        )
    except (AttributeError, RuntimeError, NotImplementedError):
        return False
    return True


_tanh_backward = torch.ops.aten.tanh_backward.grad_input  # d tanh, from tanh's output


class _Buffers:
    """Per-minibatch-size scratch: each layer's activations and gradients for both members."""

    def __init__(self, rows: int, sizes: list[int], output_sizes: tuple[int, int]) -> None:
        self.activations = [torch.empty(2, rows, size) for size in sizes[1:]]
        self.gradients = [torch.empty(2, rows, size) for size in sizes[1:]]
        self.hidden = [torch.empty(2, rows, size) for size in sizes[1:-1]]
        # d(MSE)/d(output): each model's loss is the mean over its own (unpadded) outputs
        self.scale = torch.tensor([2.0 / (rows * size) for size in output_sizes]).view(2, 1, 1)


class _Member:
    """One model of the pair, seen on its own: ``predict`` and its state in the reference
    paths' format, so evaluation and checkpoints treat it like any other fit path."""

    def __init__(self, pair: BatchedPair, index: int, network: nn.Sequential) -> None:
        self.pair, self.index, self.network = pair, index, network

    @torch.inference_mode()
    def predict(self, inputs: torch.Tensor) -> torch.Tensor:
        return self.network(inputs)

    def state_dict(self) -> dict:
        return {"network": self.network.state_dict(), "optimizer": self.pair.optimizer_state(self.index)}

    def load_state_dict(self, state: dict) -> None:
        self.network.load_state_dict(state["network"])  # copies into the views of the stacked tensors
        self.pair.load_optimizer_state(self.index, state["optimizer"])


class BatchedPair:
    """Both models of one modality, fitted in lockstep; ``inverse`` and ``forward`` are its members."""

    def __init__(
        self, forward: nn.Sequential, inverse: nn.Sequential, config: ModelsConfig, kernels: str = "auto"
    ) -> None:
        """The networks' parameters become views into the pair's stacked tensors.

        ``kernels``: ``fused`` (torch's single-kernel optimiser steps), ``element-wise``, or
        ``auto`` (fused where this torch build has them)."""
        if kernels == "auto":
            kernels = "fused" if fused_kernels_available() else "element-wise"
        self.kernels = kernels
        self.optimizer, self.lr = config.optimizer, config.lr
        self.momentum, self.nesterov = config.momentum, config.nesterov
        self.epochs, self.minibatch = config.epochs, config.minibatch
        networks = {INVERSE: inverse, FORWARD: forward}
        linears = {i: [m for m in net if isinstance(m, nn.Linear)] for i, net in networks.items()}
        width = max(linears[INVERSE][0].in_features, linears[FORWARD][0].in_features)
        self.sizes = [width] + [
            max(linears[INVERSE][k].out_features, linears[FORWARD][k].out_features)
            for k in range(len(linears[INVERSE]))
        ]
        shapes = [((2, o, i), (2, 1, o)) for i, o in zip(self.sizes, self.sizes[1:], strict=False)]
        total = sum(math.prod(w) + math.prod(b) for w, b in shapes)
        self.flat, self.grad = torch.zeros(total), torch.zeros(total)
        self.weights: list[torch.Tensor] = []
        self.biases: list[torch.Tensor] = []
        self.weight_grads: list[torch.Tensor] = []
        self.bias_grads: list[torch.Tensor] = []
        self.output_sizes = (linears[INVERSE][-1].out_features, linears[FORWARD][-1].out_features)
        # where each member's parameters lie in the flat tensors: (span, stacked shape, region)
        self._member_slices: dict[int, list[tuple[slice, tuple[int, ...], tuple]]] = {
            INVERSE: [],
            FORWARD: [],
        }
        offset = 0
        for k, (w_shape, b_shape) in enumerate(shapes):
            for shape, values, grads, attr in (
                (w_shape, self.weights, self.weight_grads, "weight"),
                (b_shape, self.biases, self.bias_grads, "bias"),
            ):
                size = math.prod(shape)
                stacked = self.flat[offset : offset + size].view(shape)
                values.append(stacked)
                grads.append(self.grad[offset : offset + size].view(shape))
                for member in (INVERSE, FORWARD):
                    param = getattr(linears[member][k], attr)
                    rows = slice(0, param.shape[0])
                    region = (
                        (member, rows, slice(0, param.shape[1])) if attr == "weight" else (member, 0, rows)
                    )
                    view = stacked[region]
                    view.copy_(param.detach())
                    param.data = view
                    self._member_slices[member].append((slice(offset, offset + size), shape, region))
                offset += size
        self.transposed = [w.transpose(1, 2) for w in self.weights]
        self.step = 0
        self._step_tensor = torch.zeros(1)
        self._m, self._v = torch.zeros(total), torch.zeros(total)  # Adam's moments, or SGD's momentum in _m
        self._scratch = torch.empty(total)
        self._buffers: dict[int, _Buffers] = {}
        self.inverse = _Member(self, INVERSE, networks[INVERSE])
        self.forward = _Member(self, FORWARD, networks[FORWARD])

    # -- fitting ---------------------------------------------------------------------------------

    def fit(self, motor: torch.Tensor, code: torch.Tensor, generator: torch.Generator) -> None:
        """``epochs`` shuffled passes of both models over the samples (motor, code): the inverse
        model maps code to motor, the forward model motor to code."""
        count, steps = len(motor), self.epochs * len(motor)
        orders = [torch.cat(epoch_orders(count, self.epochs, generator)) for _ in (INVERSE, FORWARD)]
        # every epoch's samples in shuffled order, zero-padded: each minibatch is then a view
        inputs = torch.zeros(2, steps, self.sizes[0])
        targets = torch.zeros(2, steps, self.sizes[-1])
        for member, source, target in ((INVERSE, code, motor), (FORWARD, motor, code)):
            inputs[member, :, : source.shape[1]] = source.float()[orders[member]]
            targets[member, :, : target.shape[1]] = target.float()[orders[member]]
        for start in range(0, steps, count):
            for first in range(start, start + count, self.minibatch):
                stop = min(first + self.minibatch, start + count)
                self._gradient(inputs[:, first:stop], targets[:, first:stop], self._buffers_for(stop - first))
                self._update()

    def _buffers_for(self, rows: int) -> _Buffers:
        if rows not in self._buffers:
            self._buffers[rows] = _Buffers(rows, self.sizes, self.output_sizes)
        return self._buffers[rows]

    def _gradient(self, inputs: torch.Tensor, targets: torch.Tensor, b: _Buffers) -> None:
        """Forward and backward of both models' MSE losses on one minibatch into ``self.grad``."""
        last = len(self.weights) - 1
        below = inputs
        for i in range(last + 1):
            out = b.activations[i]
            torch.baddbmm(self.biases[i], below, self.transposed[i], out=out)
            if i < last:
                torch.tanh(out, out=out)
            below = out
        delta = b.gradients[last]
        torch.sub(b.activations[last], targets, out=delta)
        delta.mul_(b.scale)
        for i in range(last, -1, -1):
            below = b.activations[i - 1] if i > 0 else inputs
            torch.bmm(delta.transpose(1, 2), below, out=self.weight_grads[i])
            torch.sum(delta, 1, keepdim=True, out=self.bias_grads[i])
            if i == 0:
                break
            upstream, summed = b.gradients[i - 1], b.hidden[i - 1]
            torch.bmm(delta, self.weights[i], out=upstream)
            _tanh_backward(upstream, below, grad_input=summed)
            delta = summed

    def _update(self) -> None:
        self.step += 1
        if self.optimizer == "adam":
            self._adam()
        else:
            self._sgd()

    def _adam(self) -> None:
        beta1, beta2 = ADAM_BETAS
        if self.kernels == "fused":
            self._step_tensor.fill_(self.step)
            torch._fused_adam_(
                [self.flat], [self.grad], [self._m], [self._v], [], [self._step_tensor],
                lr=self.lr, beta1=beta1, beta2=beta2, weight_decay=0.0, eps=ADAM_EPS,
                amsgrad=False, maximize=False,
            )  # fmt: skip
            return
        self._m.lerp_(self.grad, 1 - beta1)
        self._v.mul_(beta2).addcmul_(self.grad, self.grad, value=1 - beta2)
        denom = torch.sqrt(self._v, out=self._scratch)
        denom.mul_(1 / math.sqrt(1 - beta2**self.step)).add_(ADAM_EPS)
        self.flat.addcdiv_(self._m, denom, value=-self.lr / (1 - beta1**self.step))

    def _sgd(self) -> None:
        if self.momentum == 0:
            self.flat.add_(self.grad, alpha=-self.lr)
        elif self.kernels == "fused":
            torch._fused_sgd_(
                [self.flat], [self.grad], [self._m], weight_decay=0.0, momentum=self.momentum,
                lr=self.lr, dampening=0.0, nesterov=self.nesterov, maximize=False, is_first_step=False,
            )  # fmt: skip
        else:
            self._m.mul_(self.momentum).add_(self.grad)
            if self.nesterov:
                self.flat.add_(self.grad, alpha=-self.lr).add_(self._m, alpha=-self.lr * self.momentum)
            else:
                self.flat.add_(self._m, alpha=-self.lr)

    def describe(self) -> str:
        return f"batched, {self.kernels} optimiser kernels"

    # -- state in the reference format -----------------------------------------------------------

    def _gather(self, member: int, flat: torch.Tensor) -> torch.Tensor:
        """``member``'s entries of a flat tensor laid out like ``self.flat``, in the reference
        paths' order (each layer's weight, then its bias) and without the padding."""
        return torch.cat(
            [
                flat[span].view(shape)[region].reshape(-1)
                for span, shape, region in self._member_slices[member]
            ]
        )

    def optimizer_state(self, member: int) -> dict:
        if self.optimizer == "adam":
            return {"step": self.step, "m": self._gather(member, self._m), "v": self._gather(member, self._v)}
        return {"step": self.step, "momentum": self._gather(member, self._m)}

    def load_optimizer_state(self, member: int, state: dict) -> None:
        self.step = state["step"]
        names = ("m", "v") if self.optimizer == "adam" else ("momentum",)
        for name, flat in zip(names, (self._m, self._v), strict=False):
            values, offset = state[name], 0
            for span, shape, region in self._member_slices[member]:
                target = flat[span].view(shape)[region]
                target.copy_(values[offset : offset + target.numel()].view_as(target))
                offset += target.numel()
