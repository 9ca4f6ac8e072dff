"""Benchmarks of grid scans and recorded-grid replay, on the shipped default bed.

    python scripts/bench_datasets.py           # the full default scan (24,964 gray 64x64), 1 and 2 workers
    python scripts/bench_datasets.py --quick   # a 20 mm grid (1,600 positions)

Rows: scan wall time and images/s per worker count, their ratio to bare rendering
(``Gantry.render_at`` in one process on the same scene), and replay vs live samples/s
for the same kinematic moves (5 mm spacing).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from lettuce_mj.datasets.grid import Grid
from lettuce_mj.datasets.replay import ReplaySimulator
from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan
from lettuce_mj.sim.gantry import Gantry, GantryConfig


def bare_render_rate(source: SceneSource, count: int) -> float:
    points = np.random.default_rng(0).uniform(0, 750, (count, 2))
    with Gantry(source.build()) as gantry:
        gantry.render_at(points[0])  # GL context creation is not rendering
        start = time.perf_counter()
        for point in points:
            gantry.render_at(point)
        return count / (time.perf_counter() - start)


def moves_rate(simulator: Gantry, targets: np.ndarray) -> float:
    simulator.teleport(375.0, 375.0)
    start, samples = time.perf_counter(), 0
    for target in targets:
        samples += len(simulator.move_to(target))
    return samples / (time.perf_counter() - start)


def run(quick: bool) -> list[dict]:
    source = SceneSource.from_file(None)
    grid = Grid(20.0) if quick else Grid()
    bare = bare_render_rate(source, 200 if quick else 1000)
    rows = [{"benchmark": "bare render, gray 64x64, default bed", "value": bare, "unit": "images/s"}]
    with tempfile.TemporaryDirectory() as folder:
        for workers in (1, 2):
            output = Path(folder) / f"scan{workers}.zarr"
            start = time.perf_counter()
            scan(output, source, ScanConfig(grid=grid), workers=workers, progress=False)
            seconds = time.perf_counter() - start
            label = f"scan {len(grid)} gray 64x64, {workers} worker{'s' * (workers > 1)}"
            rows += [
                {"benchmark": f"{label}: wall time", "value": seconds, "unit": "s"},
                {"benchmark": f"{label}: throughput", "value": len(grid) / seconds, "unit": "images/s"},
                {"benchmark": f"{label}: / bare render", "value": len(grid) / seconds / bare, "unit": "x"},
            ]
        targets = np.random.default_rng(1).uniform(0, 750, (10 if quick else 40, 2))
        config = GantryConfig(spacing_mm=5.0)
        with Gantry(source.build(), config) as live, ReplaySimulator(output, spacing_mm=5.0) as replay:
            live.render_at(0.0, 0.0)
            live_rate, replay_rate = moves_rate(live, targets), moves_rate(replay, targets)
    rows += [
        {"benchmark": "live moves (kinematic, 5 mm)", "value": live_rate, "unit": "samples/s"},
        {"benchmark": "replay moves (same targets)", "value": replay_rate, "unit": "samples/s"},
        {"benchmark": "replay / live", "value": replay_rate / live_rate, "unit": "x"},
    ]
    return rows


if __name__ == "__main__":  # the scan's worker processes are spawned: keep the guard
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="a 20 mm grid instead of the full 5 mm one")
    for row in run(parser.parse_args().quick):
        print(f"{row['benchmark']:<48} {row['value']:>10.4g} {row['unit']}")
