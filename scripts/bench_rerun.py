"""Rerun benchmark: the same live run with and without live recording, side by side.

    python scripts/bench_rerun.py [--quick]

Both runs use the default bed, live kinematic rendering and an untrained fast CAE; the
recorded one streams to a ``save:`` sink at the default throttle (images every 10
iterations). After a short warm-up run, each variant runs ``repeats`` times, alternating,
and the fastest of each counts (the machine is shared). Overhead is given in wall time and
in process CPU time (all threads, rerun's encoder included). Target: overhead <= 10%.
Also: the recording's size and the time of ``lettuce-agent view`` on the finished run.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_common import grid_and_cae

from agent.recording import APPLICATION_ID, DEFAULT_IMAGE_EVERY, RerunOptions, record_run_dir
from agent.run_logger import run_blueprint
from agent.runs.config import RunConfig, with_overrides
from agent.runs.run import start_run
from lettuce_mj.viewing.rerun_sink import open_recording, parse_sink


def _assets(folder: Path) -> RunConfig:
    return with_overrides(
        RunConfig(),
        grid_and_cae(folder)
        | {
            "simulator.kind": "live",
            "simulator.spacing_mm": 100.0,
        },
    )


def _timed_run(config: RunConfig, run_dir: Path, rerun: RerunOptions | None) -> tuple[float, float]:
    """(wall, CPU) seconds of one run; CPU time covers all of the process's threads (rerun
    encodes and writes in its own) and is less disturbed by other work on a shared machine."""
    shutil.rmtree(run_dir, ignore_errors=True)
    wall, cpu = time.perf_counter(), time.process_time()
    start_run(config, run_dir, progress=False, rerun=rerun)
    return time.perf_counter() - wall, time.process_time() - cpu


def run(quick: bool = False) -> list[dict]:
    iterations, repeats = (300, 1) if quick else (1500, 2)
    with tempfile.TemporaryDirectory() as temporary:
        folder = Path(temporary)
        config = with_overrides(_assets(folder), {"iterations": iterations})
        recording = folder / "run.rrd"
        live = RerunOptions(parse_sink(f"save:{recording}"), DEFAULT_IMAGE_EVERY)
        # Warm-up: the first run in a process pays for lazy imports, GL contexts and caches.
        _timed_run(with_overrides(config, {"iterations": 20}), folder / "warm-up", live)
        plain, recorded = [], []
        for _ in range(repeats):
            plain.append(_timed_run(config, folder / "plain", None))
            recorded.append(_timed_run(config, folder / "recorded", live))
        size_mb = recording.stat().st_size / 2**20
        started = time.perf_counter()
        with open_recording(
            parse_sink(f"save:{folder / 'view.rrd'}"), APPLICATION_ID, run_blueprint()
        ) as rec:
            record_run_dir(rec, folder / "recorded", DEFAULT_IMAGE_EVERY, progress=False)
        view_s = time.perf_counter() - started
    (plain_wall, plain_cpu), (recorded_wall, recorded_cpu) = np.min(plain, axis=0), np.min(recorded, axis=0)
    label = f"{iterations} it, images every {DEFAULT_IMAGE_EVERY}"
    return [
        {"benchmark": f"rerun: run without recording ({label})", "value": plain_wall, "unit": "s"},
        {"benchmark": f"rerun: run with live save: recording ({label})", "value": recorded_wall, "unit": "s"},
        {
            "benchmark": "rerun: live recording overhead, wall time (target <= 10)",
            "value": 100 * (recorded_wall / plain_wall - 1),
            "unit": "%",
        },
        {
            "benchmark": "rerun: live recording overhead, CPU time (target <= 10)",
            "value": 100 * (recorded_cpu / plain_cpu - 1),
            "unit": "%",
        },
        {"benchmark": f"rerun: recording size ({iterations} it)", "value": size_mb, "unit": "MiB"},
        {"benchmark": f"rerun: view of the finished run dir ({iterations} it)", "value": view_s, "unit": "s"},
    ]


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="a shorter run, once")
    arguments = parser.parse_args()
    for row in run(arguments.quick):
        print(f"{row['benchmark']}: {row['value']:.4g} {row['unit']}")
