"""Agent benchmarks: CAE training and encoding speed per preset, and loop iterations/s.

    python scripts/bench_agent.py [--quick]

The loop rows are whole runs (5000 iterations, mem_size 20, p_em 0.1, fast CAE) on live
rendering of the default bed and on the replay of a 50 mm grid of it, with the share of
their time spent rendering, encoding, fitting and in the rest (bookkeeping). Targets on a
2-core CPU: 5000 iterations in <= 5 min live and <= 2 min on replay; the paper CAE encodes
>= 100 images/s.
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
from agent.config import RunConfig, SimulatorConfig, with_overrides
from agent.data import render_grid, save_images
from agent.environment import make_simulator
from agent.run import start_run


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


def loop_speed(quick: bool, folder: Path, simulator: str) -> list[dict]:
    """Iterations/s of a run (live rendering, or the replay of a 50 mm grid) and where its time goes."""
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
        "memory.mem_size": 20,
        "memory.p_em": 0.1,
        "data.images": str(images),
        "cae.checkpoint": str(folder / "cae.pt"),
        "simulator.kind": simulator,
    }
    if simulator == "replay":
        overrides["simulator.dataset"] = str(images)
    started = time.perf_counter()
    summary = start_run(with_overrides(RunConfig(), overrides), folder / simulator, progress=False)
    seconds = time.perf_counter() - started
    loop_seconds = summary["seconds_this_session"]
    label = f"agent loop, {simulator} ({iterations} it, mem 20, p_em 0.1)"
    rows = [
        {
            "benchmark": label,
            "value": summary["iterations_per_s_this_session"],
            "unit": "it/s",
            "seconds": loop_seconds,
            "setup_seconds": seconds - loop_seconds,
            "samples": summary["samples"],
        }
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
    rows = cae_speed("fast", quick) + cae_speed("paper", quick)
    with tempfile.TemporaryDirectory() as folder:
        rows += loop_speed(quick, Path(folder), "live")
        rows += loop_speed(quick, Path(folder), "replay")
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="500 iterations and fewer CAE steps")
    for row in run(parser.parse_args().quick):
        print(f"{row['benchmark']:<50} {row['value']:>10.4g} {row['unit']}")
