"""Agent benchmarks: fit steps, CAE training and encoding per preset, and loop iterations/s.

    python scripts/bench_agent.py [--quick]

Fit rows: one minibatch step (batch 16, both models, 2 epochs over a mem-20 fit of 336
samples) on the fused path, on the autograd reference, and the arithmetic floor (only the
matrix products of the same shapes, forward and backward, into preallocated tensors), on
one thread. Loop rows are whole runs (5000 iterations, p_em 0.1, fast CAE) at the paper's
density (every 5 mm along a move, on the replay of the default bed's 5 mm scan) at
mem_size 0, 10 and 20, and on live rendering every 100 mm (mem 20), with the share of
their time spent rendering (or looking up the path's images), encoding (or looking up
codes), fitting and in the rest (bookkeeping). Targets on a 2-core CPU: fit step >= 2x
faster than autograd and within 1.5x of the floor; a paper-density mem-20 run <= 8 min;
live <= 5 min; the paper CAE encodes >= 100 images/s.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from agent.cae import CAE, autocast, to_tensor
from agent.checkpoint import save_torch
from agent.config import ModelsConfig, RunConfig, SimulatorConfig, with_overrides
from agent.data import render_grid, save_images
from agent.environment import make_simulator, replay_dataset
from agent.fused import FusedMLP
from agent.models import OnlineModel, forward_model, inverse_model
from agent.run import start_run

FIT_ROWS = 336  # a mem-20 fit: 16 new samples + 320 in memory


def _matmul_floor(network: torch.nn.Sequential, rows: int) -> callable:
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


def cae_speed(preset: str, quick: bool) -> list[dict]:
    """Adam steps (bf16 autocast, channels_last) and encoding, in images/s, on 2 threads."""
    torch.set_num_threads(2)
    model = CAE(preset).to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters())
    gray = np.random.default_rng(0).integers(0, 256, (256, 64, 64), dtype=np.uint8)
    batch = 16 if preset == "paper" else 32
    steps = (2 if quick else 6) if preset == "paper" else (10 if quick else 40)
    for step in range(steps + 1):
        if step == 1:  # the first step warms up
            started = time.perf_counter()
        images = to_tensor(gray[(step * batch) % 224 :][:batch])
        with autocast("cpu"):
            loss = torch.nn.functional.mse_loss(model(images).float(), images)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    train = steps * batch / (time.perf_counter() - started)
    model.eval()
    encode_count = 64 if preset == "paper" else 256
    model.encode(gray[:8])
    started = time.perf_counter()
    model.encode(gray[:encode_count])
    encode = encode_count / (time.perf_counter() - started)
    return [
        {"benchmark": f"CAE {preset}: train (batch {batch})", "value": train, "unit": "img/s"},
        {"benchmark": f"CAE {preset}: encode", "value": encode, "unit": "img/s"},
    ]


def loop_speed(quick: bool, folder: Path, simulator: str, mem_size: int = 20) -> list[dict]:
    """Iterations/s of a run (live every 100 mm, or the paper-density replay) and where its time goes."""
    iterations = 500 if quick else 5000
    images = folder / "images.npz"
    if not images.exists():
        sim = make_simulator(SimulatorConfig(kind="live"))
        try:
            save_images(images, render_grid(sim, 50.0, progress=False))
        finally:
            sim.close()
        torch.manual_seed(0)
        save_torch(
            folder / "cae.pt",
            {"format": "lettuce-agent-cae", "preset": "fast", "model": CAE("fast").state_dict()},
        )
    overrides = {
        "iterations": iterations,
        "memory.mem_size": mem_size,
        "memory.p_em": 0.1,
        "data.images": str(images),
        "cae.checkpoint": str(folder / "cae.pt"),
        "simulator.kind": simulator,
    }
    if simulator == "live":
        overrides["simulator.spacing_mm"] = 100.0
    else:  # the paper's density on the default bed's cached 5 mm scan
        overrides["simulator.dataset"] = str(replay_dataset(SimulatorConfig(), progress=False))
    started = time.perf_counter()
    run_dir = folder / f"{simulator}-{mem_size}"
    summary = start_run(with_overrides(RunConfig(), overrides), run_dir, progress=False)
    seconds = time.perf_counter() - started
    loop_seconds = summary["seconds_this_session"]
    density = "every 100 mm" if simulator == "live" else "replay every 5 mm"
    label = f"agent loop, {simulator} {density} ({iterations} it, mem {mem_size})"
    rows = [
        {
            "benchmark": label,
            "value": summary["iterations_per_s_this_session"],
            "unit": "it/s",
            "seconds": loop_seconds,
            "setup_seconds": seconds - loop_seconds,
            "samples": summary["samples"],
        },
        {
            "benchmark": "  samples, fits",
            "value": summary["samples"],
            "unit": f"samples, {summary['fits']} fits",
        },
    ]
    parts = summary["seconds_by_part_all_sessions"]
    parts["bookkeeping"] = loop_seconds - sum(parts.values())
    for part, value in parts.items():
        name = "path + nearest image" if part == "render" and simulator == "replay" else part
        rows.append(
            {"benchmark": f"  share of time: {name}", "value": 100 * value / loop_seconds, "unit": "%"}
        )
    rows.append({"benchmark": f"  {iterations} iterations, whole loop", "value": loop_seconds, "unit": "s"})
    return rows


def run(quick: bool) -> list[dict]:
    """Every agent benchmark as rows {benchmark, value, unit, ...}."""
    rows = fit_speed(quick) + lockstep_speed(quick) + cae_speed("fast", quick) + cae_speed("paper", quick)
    with tempfile.TemporaryDirectory() as folder:
        rows += loop_speed(quick, Path(folder), "live")
        for mem_size in (0, 10, 20):
            rows += loop_speed(quick, Path(folder), "replay", mem_size)
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="500 iterations and fewer CAE steps")
    for row in run(parser.parse_args().quick):
        print(f"{row['benchmark']:<50} {row['value']:>10.4g} {row['unit']}")
