"""Agent benchmarks: CAE training and encoding per preset, and loop iterations/s.

    python scripts/bench_agent.py [--quick]

Fit steps are their own section (scripts/bench_fit.py). Loop rows are whole runs (5000
iterations, p_em 0.1, fast CAE, one thread): on live rendering every 100 mm (mem 20), and
at the paper's density (every 5 mm along a move, on the replay of the default bed's 5 mm
scan) with the ``one-slot-adam`` preset at mem 20, on the reference fit path
(``models.implementation = "fused"``) and on the default (``batched``), side by side; each
with the share of its time spent rendering (or looking up the path's images), encoding (or
looking up codes), fitting and in the rest (bookkeeping). Targets on a 2-core CPU: the
default path's paper-density run >= 2x faster than the reference's and <= 6 min; live <= 5
min; the paper CAE encodes >= 100 images/s.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from bench_common import grid_and_cae

from agent.networks.cae import CAE, training_speed
from agent.networks.precision import PRECISIONS, cae_precision
from agent.runs.config import SimulatorConfig, load_config, with_overrides
from agent.runs.run import start_run
from agent.runs.run_inputs import replay_dataset


def cae_speed(preset: str, quick: bool) -> list[dict]:
    """Adam steps (channels_last) in bf16 autocast and in float32 side by side, the precision
    the CAE picks here (agent.networks.precision), and encoding in it, in images/s, on 2 threads."""
    torch.set_num_threads(2)
    batch = 16 if preset == "paper" else 32
    steps = (2 if quick else 6) if preset == "paper" else (10 if quick else 40)
    rows = [
        {
            "benchmark": f"CAE {preset}: train {which} (batch {batch})",
            "value": training_speed(which, preset, steps=steps, batch=batch, budget_s=math.inf),
            "unit": "img/s",
        }
        for which in PRECISIONS
    ]
    picked = cae_precision("cpu", preset, training_speed)  # the default's own (cached) measurement
    ratio = rows[0]["value"] / rows[1]["value"]
    rows.append(
        {"benchmark": f"CAE {preset}: bf16 / float32 speed", "value": ratio, "unit": f"x; default: {picked}"}
    )
    model = CAE(preset).to(memory_format=torch.channels_last).eval()
    gray = np.random.default_rng(0).integers(0, 256, (256, 64, 64), dtype=np.uint8)
    encode_count = 64 if preset == "paper" else 256
    model.encode(gray[:8])
    started = time.perf_counter()
    model.encode(gray[:encode_count])
    encode = encode_count / (time.perf_counter() - started)
    return [*rows, {"benchmark": f"CAE {preset}: encode ({picked})", "value": encode, "unit": "img/s"}]


def _inputs_in(folder: Path) -> dict[str, str]:
    return {"data.images": str(folder / "images.npz"), "cae.checkpoint": str(folder / "cae" / "cae.pt")}


def loop_speed(
    quick: bool, folder: Path, simulator: str, preset: str = "paper", implementation: str = "batched"
) -> list[dict]:
    """Iterations/s of a mem-20 run (live every 100 mm, or the paper-density replay) of
    ``preset`` on the fit path ``implementation``, and where its time goes."""
    iterations = 500 if quick else 5000
    inputs = grid_and_cae(folder) if not (folder / "images.npz").exists() else _inputs_in(folder)
    overrides = inputs | {
        "iterations": iterations,
        "memory.mem_size": 20,
        "memory.p_em": 0.1,
        "simulator.kind": simulator,
        "models.implementation": implementation,
    }
    if simulator == "live":
        overrides["simulator.spacing_mm"] = 100.0
    else:  # the paper's density on the default bed's cached 5 mm scan
        overrides["simulator.dataset"] = str(replay_dataset(SimulatorConfig(), progress=False))
    started = time.perf_counter()
    run_dir = folder / f"{simulator}-{preset}-{implementation}"
    summary = start_run(with_overrides(load_config(preset), overrides), run_dir, progress=False)
    seconds = time.perf_counter() - started
    loop_seconds = summary["seconds_this_session"]
    density = "every 100 mm" if simulator == "live" else "replay every 5 mm"
    label = f"agent loop, {simulator} {density}, {preset}, {implementation} ({iterations} it, mem 20)"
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
    rows = cae_speed("fast", quick) + cae_speed("paper", quick)
    with tempfile.TemporaryDirectory() as folder:
        rows += loop_speed(quick, Path(folder), "live")
        seconds = {}
        for implementation in ("fused", "batched"):
            rows += loop_speed(quick, Path(folder), "replay", "one-slot-adam", implementation)
            seconds[implementation] = next(r["value"] for r in reversed(rows) if r["unit"] == "s")
    rows.append(
        {
            "benchmark": "  one-slot-adam replay: reference (fused) / default (batched) time",
            "value": seconds["fused"] / seconds["batched"],
            "unit": "x",
        }
    )
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="500 iterations and fewer CAE steps")
    for row in run(parser.parse_args().quick):
        print(f"{row['benchmark']:<50} {row['value']:>10.4g} {row['unit']}")
