"""Fit-step benchmark: every fit path of the forward and inverse models against the floor.

    python scripts/bench_fit.py [--quick]

One minibatch step of both models (batch 16; a mem-20 fit is 2 epochs over 336 samples,
42 steps), per path, all on one thread, in interleaved rounds (best of each):

- reference: each model on its own hand-written path (agent/networks/fused.py), the
  default of earlier releases, which the other paths are tested against;
- autograd: plain torch.optim steps (agent/networks/models.py);
- each route alone: torch's fused optimiser kernel on the reference path; both models as one
  batched product with element-wise optimiser steps; the batched step under torch.compile;
- default: the batched path on the fused optimiser kernel (agent/networks/batched.py);
- floor: only the matrix products of a step's shapes, forward and backward, one ``mm`` each,
  into preallocated tensors;
- the optimiser kernel alone: one fused Adam or SGD update of both models' parameters, which
  every path that takes the same steps must also run: the floor plus it bounds what any
  exact path can gain over the reference.

Targets on a 2-core CPU: the default within 1.5x of the floor with SGD, 2x with Adam. The
lockstep rows time the largest product of 5 runs as one batched ``bmm`` (runs of a sweep
trained as one stacked model) against 5 separate products.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import torch
from bench_common import print_rows

from agent.networks.batched import ADAM_BETAS, ADAM_EPS, BatchedPair
from agent.networks.config import ModelsConfig
from agent.networks.fit_paths import SeparatePair
from agent.networks.fused import FusedMLP
from agent.networks.models import OnlineModel, forward_model, inverse_model

FIT_ROWS = 336  # a mem-20 fit: 16 new samples + 320 in memory
OPTIMISER_ALONE = "optimiser kernel alone (both models' parameters)"


def _matmul_floor(network: torch.nn.Sequential, rows: int) -> Callable[[], None]:
    """The matrix products of one step of ``network`` on ``rows`` inputs, into fixed tensors."""
    sizes = [network[0].in_features] + [m.out_features for m in network if isinstance(m, torch.nn.Linear)]
    weights = [torch.randn(o, i) for i, o in zip(sizes, sizes[1:], strict=False)]
    acts = [torch.randn(rows, n) for n in sizes]
    grads = [torch.randn(rows, n) for n in sizes]
    weight_grads = [torch.empty_like(w) for w in weights]

    def step() -> None:
        for i, w in enumerate(weights):
            torch.mm(acts[i], w.t(), out=acts[i + 1])
        for i in range(len(weights) - 1, -1, -1):
            torch.mm(grads[i + 1].t(), acts[i], out=weight_grads[i])
            if i:
                torch.mm(grads[i + 1], weights[i], out=grads[i])

    return step


class _FusedKernelMLP(FusedMLP):
    """The reference path with torch's single-kernel optimiser step: that route alone."""

    def _update(self) -> None:
        state = self.state
        state["step"] += 1
        if self.optimizer == "adam":
            step = torch.tensor([float(state["step"])])
            torch._fused_adam_(
                [self.flat], [self.grad], [state["m"]], [state["v"]], [], [step],
                lr=self.lr, beta1=ADAM_BETAS[0], beta2=ADAM_BETAS[1], weight_decay=0.0, eps=ADAM_EPS,
                amsgrad=False, maximize=False,
            )  # fmt: skip
        else:
            torch._fused_sgd_(
                [self.flat], [self.grad], [state["momentum"]], weight_decay=0.0, momentum=self.momentum,
                lr=self.lr, dampening=0.0, nesterov=self.nesterov, maximize=False, is_first_step=False,
            )  # fmt: skip


def _compiled(pair: BatchedPair) -> BatchedPair | str:
    """``pair`` with its forward/backward under torch.compile, or why that could not be built."""
    try:
        pair._gradient = torch.compile(pair._gradient)
        pair.fit(torch.rand(32, 2), torch.randn(32, 32), torch.Generator().manual_seed(0))
    except Exception as error:  # noqa: BLE001 (any failure to build means the route is unavailable)
        return f"{type(error).__name__}: {str(error).splitlines()[0][:60]}"
    return pair


def _paths(config: ModelsConfig) -> dict[str, Callable[[], object]]:
    """name -> a fresh object with ``fit(motor, code, generator)``, both models."""

    def separate(kind: type) -> Callable[[], SeparatePair]:
        return lambda: SeparatePair(
            kind(forward_model(), config), kind(inverse_model(), config), kind.__name__
        )

    def pair(kernels: str) -> Callable[[], BatchedPair]:
        return lambda: BatchedPair(forward_model(), inverse_model(), config, kernels=kernels)

    return {
        "reference (fused, one model at a time)": separate(FusedMLP),
        "autograd": separate(OnlineModel),
        "route: fused optimiser kernel alone": separate(_FusedKernelMLP),
        "route: batched products alone": pair("element-wise"),
        "route: batched + torch.compile": lambda: _compiled(pair("fused")()),
        "default (batched + fused kernel)": pair("fused"),
    }


def fit_speed(quick: bool) -> list[dict]:
    """Milliseconds per minibatch step of both models on each path, and the matmul floor."""
    torch.set_num_threads(1)
    rounds = 3 if quick else 7
    data = torch.Generator().manual_seed(0)
    motor, code = torch.rand(FIT_ROWS, 2, generator=data), torch.randn(FIT_ROWS, 32, generator=data)
    steps = 2 * FIT_ROWS // 16
    rows = []
    for optimizer, lr in (("sgd", 0.0014), ("adam", 1e-3)):
        config = ModelsConfig(optimizer=optimizer, lr=lr)
        fits: dict[str, Callable[[], None]] = {}
        for name, make in _paths(config).items():
            if quick and "compile" in name:
                continue
            model = make()
            if isinstance(model, str):
                rows.append({"benchmark": f"fit step ({optimizer}): {name}", "value": float("nan"),
                             "unit": f"unavailable ({model})"})  # fmt: skip
                continue
            shuffle = torch.Generator().manual_seed(1)
            fits[name] = lambda model=model, shuffle=shuffle: model.fit(motor, code, shuffle)
        floors = [_matmul_floor(make(), 16) for make in (forward_model, inverse_model)]
        fits["matmul floor"] = lambda floors=floors: [f() for f in floors for _ in range(steps)]
        kernel = BatchedPair(forward_model(), inverse_model(), config, kernels="fused")
        fits[OPTIMISER_ALONE] = lambda kernel=kernel: [kernel._update() for _ in range(steps)]
        best = dict.fromkeys(fits, float("inf"))
        for _ in range(rounds):  # interleaved rounds, best of each: the same machine state for all
            for name, fit in fits.items():
                fit()
                started = time.perf_counter()
                for _ in range(5):
                    fit()
                best[name] = min(best[name], (time.perf_counter() - started) / (5 * steps) * 1e3)
        floor, default = best.pop("matmul floor"), "default (batched + fused kernel)"
        optimiser, reference = best.pop(OPTIMISER_ALONE), best["reference (fused, one model at a time)"]
        for name, value in best.items():
            rows.append({"benchmark": f"fit step ({optimizer}): {name}", "value": value, "unit": "ms"})
        rows += [
            {"benchmark": f"fit step ({optimizer}): matmul floor", "value": floor, "unit": "ms"},
            {"benchmark": f"fit step ({optimizer}): {OPTIMISER_ALONE}", "value": optimiser, "unit": "ms"},
            {"benchmark": f"  default / floor ({optimizer})", "value": best[default] / floor, "unit": "x"},
            {
                "benchmark": f"  reference / default ({optimizer})",
                "value": reference / best[default],
                "unit": "x",
            },
            {
                "benchmark": f"  reference / (floor + optimiser kernel): best exact gain ({optimizer})",
                "value": reference / (floor + optimiser),
                "unit": "x",
            },
        ]
    return rows


def lockstep_speed(quick: bool, runs: int = 5) -> list[dict]:
    """The largest product of a step (16 x 320 by 320 x 320) for ``runs`` runs: one batched
    ``bmm`` (runs trained in lockstep as one stacked model) against one ``mm`` per run."""
    torch.set_num_threads(1)
    stacked = torch.randn(runs, 16, 320), torch.randn(runs, 320, 320), torch.empty(runs, 16, 320)
    single = [(torch.randn(16, 320), torch.randn(320, 320), torch.empty(16, 320)) for _ in range(runs)]
    cases = {
        "bmm": lambda: torch.bmm(stacked[0], stacked[1], out=stacked[2]),
        "mm": lambda: [torch.mm(a, w, out=o) for a, w, o in single],
    }
    best = dict.fromkeys(cases, float("inf"))
    for _ in range(3 if quick else 7):
        for name, case in cases.items():
            case()
            started = time.perf_counter()
            for _ in range(200):
                case()
            best[name] = min(best[name], (time.perf_counter() - started) / 200 * 1e6)
    return [
        {
            "benchmark": f"lockstep: 320x320 product of {runs} runs, one bmm",
            "value": best["bmm"],
            "unit": "us",
        },
        {
            "benchmark": f"lockstep: 320x320 product of {runs} runs, {runs} mm",
            "value": best["mm"],
            "unit": "us",
        },
    ]


def run(quick: bool = False) -> list[dict]:
    return fit_speed(quick) + lockstep_speed(quick)


if __name__ == "__main__":
    print_rows(run(quick="--quick" in sys.argv))
