"""Sweep benchmark: one small sweep on the local pool with 1 and 2 workers and on local Ray.

    python scripts/bench_sweep.py [--quick]

The sweep is the paper's grid (mem_size {0, 10, 20} x p_em {0.1, 0.01}) at 2 seeds and
300 iterations (60 with --quick), at the paper's density (every 5 mm along a move, on the
replay of the default bed's cached 5 mm scan), with a 50 mm image set and a briefly
trained fast CAE shared by all runs for goals and tests. Ray's overhead per run is (Ray
wall time - 2-worker pool wall time) / runs; a row checks that all three wrote the
same metrics.

The paper-density rows run the paper sweep itself (agent/sweeps/paper.toml, its cached
scan and CAE, made first if missing) for one seed: 6 runs x 5000 iterations (500 with
--quick) on 2 workers. The full sweep (5 seeds, 30 runs) is projected from it: 2 workers
5x its wall time (seeds take about equally long), Ray that plus 30x Ray's overhead per
run, 1 worker 5x the sum of its runs' own times (each run had a core to itself).
Target on a 2-core CPU: the 30-run sweep <= 75 min on 2 workers.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_common import grid_and_cae, print_rows

from agent.runs.sweep import DEFAULT_SWEEP, SweepSpec, load_sweep, run_sweep


def run(quick: bool = False) -> list[dict]:
    rows = small_sweep(quick)
    ray_overhead = next(r["value"] for r in rows if r["benchmark"].startswith("Ray overhead"))
    return rows + paper_density_sweep(quick, ray_overhead)


def paper_density_sweep(quick: bool, ray_overhead_s: float) -> list[dict]:
    """One seed of the paper sweep on 2 workers, and the full sweep projected from it."""
    spec = load_sweep(DEFAULT_SWEEP)
    iterations = 500 if quick else spec.overrides["iterations"]
    one_seed = SweepSpec(
        base=spec.base,
        seeds=spec.seeds[:1],
        grid=spec.grid,
        overrides=spec.overrides | {"iterations": iterations},
    )
    seeds = len(spec.seeds)
    with tempfile.TemporaryDirectory() as temp:
        started = time.perf_counter()
        run_sweep(one_seed, Path(temp), workers=2, progress=False)
        wall = time.perf_counter() - started
        run_seconds = [
            json.loads(p.read_text())["seconds_this_session"]
            for p in Path(temp).glob("*/seed-*/summary.json")
        ]
    runs = len(run_seconds)
    label = f"paper sweep, 1 seed ({runs} runs x {iterations} it)"
    return [
        {"benchmark": f"{label}, 2 workers, wall", "value": wall, "unit": "s"},
        {"benchmark": f"{label}, its runs' loop times, sum", "value": sum(run_seconds), "unit": "s"},
        {
            "benchmark": f"  projected {seeds * runs}-run sweep, 2 workers",
            "value": seeds * wall / 60,
            "unit": "min",
        },
        {
            "benchmark": f"  projected {seeds * runs}-run sweep, Ray local (2 CPUs)",
            "value": (seeds * wall + seeds * runs * ray_overhead_s) / 60,
            "unit": "min",
        },
        {
            "benchmark": f"  projected {seeds * runs}-run sweep, 1 worker",
            "value": seeds * sum(run_seconds) / 60,
            "unit": "min",
        },
    ]


def small_sweep(quick: bool) -> list[dict]:
    """A 12-run sweep at 300 iterations on the pool (1 and 2 workers) and on local Ray."""
    iterations = 60 if quick else 300
    rows = []
    with tempfile.TemporaryDirectory() as temp:
        folder = Path(temp)
        spec = SweepSpec(
            base="paper",
            seeds=(0, 1),
            grid={"memory.mem_size": (0, 10, 20), "memory.p_em": (0.1, 0.01)},
            overrides={"iterations": iterations, "loop.checkpoint_every": 100}
            | grid_and_cae(folder, cae_epochs=1),
        )
        runs = len(spec.seeds) * 6
        seconds, outs = {}, []
        for name, options in (
            ("pool, 1 worker", {"workers": 1}),
            ("pool, 2 workers", {"workers": 2}),
            ("Ray local (2 CPUs)", {"use_ray": True}),
        ):
            started = time.perf_counter()
            out = folder / name.replace(" ", "_").replace(",", "").replace("(", "").replace(")", "")
            run_sweep(spec, out, progress=False, **options)
            seconds[name] = time.perf_counter() - started
            outs.append(out)
            rows.append(
                {
                    "benchmark": f"sweep {runs} runs x {iterations} it, {name}",
                    "value": seconds[name],
                    "unit": "s",
                }
            )
        rows.append(
            {
                "benchmark": "pool speed-up, 2 workers vs 1",
                "value": seconds["pool, 1 worker"] / seconds["pool, 2 workers"],
                "unit": "ratio",
            }
        )
        rows.append(
            {
                "benchmark": "Ray overhead per run vs 2-worker pool",
                "value": (seconds["Ray local (2 CPUs)"] - seconds["pool, 2 workers"]) / runs,
                "unit": "s/run",
            }
        )
        rows.append(
            {
                "benchmark": "identical metrics, pool 1 / pool 2 / Ray",
                "value": _identical(outs),
                "unit": "yes=1",
            }
        )
    return rows


def _identical(outs: list[Path]) -> float:
    """1.0 when every run directory's metrics.npz is equal across the sweeps in ``outs``."""
    names = sorted(p.relative_to(outs[0]) for p in outs[0].glob("*/seed-*/metrics.npz"))
    for name in names:
        with np.load(outs[0] / name) as first:
            for other in outs[1:]:
                with np.load(other / name) as second:
                    if any(not np.array_equal(first[k], second[k]) for k in first.files):
                        return 0.0
    return 1.0 if names else 0.0


if __name__ == "__main__":
    print_rows(run(quick="--quick" in sys.argv))
