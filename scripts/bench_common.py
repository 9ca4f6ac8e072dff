"""What the benchmarks share: the table printer, and a live-rendered image grid of the default
bed with a CAE.

Not a section of its own (scripts/bench.py does not list it).
"""

from __future__ import annotations

from pathlib import Path

import torch

from agent.checkpoint import save_torch
from agent.networks.cae import CAE
from agent.networks.cae_train import CAETrainConfig, train_cae
from agent.runs.config import SimulatorConfig
from agent.runs.data import render_grid, save_images
from agent.runs.run_inputs import make_simulator


def grid_and_cae(folder: Path, cae_epochs: int = 0) -> dict[str, str]:
    """Render the default bed every 50 mm into ``folder/images.npz`` and make a ``fast`` CAE
    (seeded initial weights, or trained ``cae_epochs`` epochs on the grid); return the config
    overrides that point a run at both."""
    sim = make_simulator(SimulatorConfig(kind="live"))
    try:
        images = render_grid(sim, 50.0, progress=False)
    finally:
        sim.close()
    save_images(folder / "images.npz", images)
    cae = folder / "cae" / "cae.pt"
    if cae_epochs:
        train_cae(images.gray, CAETrainConfig(epochs=cae_epochs, batch_size=32), cae.parent, progress=False)
    else:
        torch.manual_seed(0)
        save_torch(cae, {"format": "lettuce-agent-cae", "preset": "fast", "model": CAE("fast").state_dict()})
    return {"data.images": str(folder / "images.npz"), "cae.checkpoint": str(cae)}


def print_rows(rows: list[dict]) -> None:
    """One markdown table: benchmark, value, unit."""
    width = max(len(row["benchmark"]) for row in rows)
    print(f"| {'benchmark'.ljust(width)} | {'value':>12} | unit |")
    print(f"|{'-' * (width + 2)}|{'-' * 14}|------|")
    for row in rows:
        print(f"| {row['benchmark'].ljust(width)} | {row['value']:>12.4g} | {row['unit']} |")
