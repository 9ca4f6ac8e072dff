"""Fit-step benchmark: the fused fit path against autograd and the arithmetic floor.

    python scripts/bench_fit.py [--quick]

One minibatch step of both models (batch 16; a mem-20 fit is 2 epochs over 336 samples,
42 steps) on the fused path (agent/networks/fused.py), on the autograd reference
(agent/networks/models.py), and the floor: only the matrix products of a step's shapes, forward
and backward, into preallocated tensors. All on one thread, interleaved rounds, best of
each. Targets on a 2-core CPU: fused >= 2x faster than autograd, within 1.5x of the
floor. The lockstep rows time the largest product of 5 runs as one batched ``bmm`` (runs
of a sweep trained as one stacked model) against 5 separate products.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import torch
from bench_common import print_rows

from agent.networks.fused import FusedMLP
from agent.networks.models import OnlineModel, forward_model, inverse_model
from agent.runs.config import ModelsConfig

FIT_ROWS = 336  # a mem-20 fit: 16 new samples + 320 in memory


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


def fit_speed(quick: bool) -> list[dict]:
    """Milliseconds per minibatch step of both models: fused, autograd, and the matmul floor."""
    torch.set_num_threads(1)
    rounds = 3 if quick else 7
    data = torch.Generator().manual_seed(0)
    motor, code = torch.rand(FIT_ROWS, 2, generator=data), torch.randn(FIT_ROWS, 32, generator=data)
    steps = 2 * FIT_ROWS // 16
    rows = []
    for optimizer, lr in (("sgd", 0.0014), ("adam", 1e-3)):
        paths = {}
        for name, kind in (("fused", FusedMLP), ("autograd", OnlineModel)):
            config = ModelsConfig(optimizer=optimizer, lr=lr)
            models = [kind(make(), config) for make in (forward_model, inverse_model)]
            shuffle = torch.Generator().manual_seed(1)

            def fit(models: list = models, shuffle: torch.Generator = shuffle) -> None:
                models[0].fit(motor, code, shuffle)
                models[1].fit(code, motor, shuffle)

            paths[name] = (fit, steps)
        floors = [_matmul_floor(make(), 16) for make in (forward_model, inverse_model)]
        paths["matmul floor"] = (lambda floors=floors: [f() for f in floors for _ in range(steps)], steps)
        best = dict.fromkeys(paths, float("inf"))
        for _ in range(rounds):  # interleaved rounds, best of each: the same machine state for all
            for name, (fit, count) in paths.items():
                fit()
                started = time.perf_counter()
                for _ in range(5):
                    fit()
                best[name] = min(best[name], (time.perf_counter() - started) / (5 * count) * 1e3)
        for name, value in best.items():
            rows.append(
                {"benchmark": f"fit step, both models ({optimizer}): {name}", "value": value, "unit": "ms"}
            )
        rows.append(
            {
                "benchmark": f"  autograd / fused ({optimizer})",
                "value": best["autograd"] / best["fused"],
                "unit": "x",
            }
        )
        rows.append(
            {
                "benchmark": f"  fused / floor ({optimizer})",
                "value": best["fused"] / best["matmul floor"],
                "unit": "x",
            }
        )
    return rows


def run(quick: bool = False) -> list[dict]:
    return fit_speed(quick) + lockstep_speed(quick)


if __name__ == "__main__":
    print_rows(run(quick="--quick" in sys.argv))
