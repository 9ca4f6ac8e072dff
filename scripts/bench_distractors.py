"""What a distractor world costs a replay run per fit, against the default bed, side by side.

The recommended configuration (``one-slot-adam``, mem 20, the same seed and iterations) on the
replay of the default bed and of each distractor world (``[world]``: a noisy TV, wind, a
flicker, dose 0.1 at the workspace's centre, K = 8 variants), with the same image set and
fast CAE (seeded weights: the cost of a fit does not depend on what the CAE learned). The
scans are made on first use and cached (every 10 mm, or 20 with --quick: a world's scan
renders K variants of each view that sees it); their time is not counted. The time per fit
is the loop's from the end of its first iteration to its last, so the code table the loop
starts with (every recorded image encoded once; a world's variants make it up to K times
larger) has a row of its own. It is measured in this process's CPU time, which other
processes on a busy machine do not inflate, and in wall time; the runs go round twice, the
second time in reverse order, and each world keeps its faster round. Target: a world's time
per fit at most 10 % above the default bed's.

    python scripts/bench_distractors.py [--quick]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from bench_common import grid_and_cae, print_rows

from agent.learner.codes import RecordedGrid
from agent.learner.loop_state import LoopState
from agent.runs.config import load_config
from agent.runs.run import start_run

WORLDS = ("none", "noisy-tv", "wind", "flicker")


class LoopClock:
    """A run's observer that notes CPU and wall time and the fits after every iteration."""

    def __init__(self, recorded: int) -> None:
        self.recorded, self.started, self.marks = recorded, time.perf_counter(), []

    def on_iteration(self, state: LoopState, *_: object) -> None:
        self.marks.append((time.process_time(), time.perf_counter(), sum(state.log.fits)))

    def measured(self) -> dict:
        (cpu0, wall0, fits0), (cpu1, wall1, fits1) = self.marks[0], self.marks[-1]
        fits = fits1 - fits0
        return {
            "cpu": (cpu1 - cpu0) / fits,
            "wall": (wall1 - wall0) / fits,
            "fits": fits,
            "start": wall0 - self.started,
            "recorded": self.recorded,
        }


class ClockedRuns:
    """``start_run``'s recorder: a :class:`LoopClock` on the run, kept to be read afterwards."""

    clock: LoopClock

    @contextmanager
    def __call__(self, out_dir: Path, sim: object, cae: object) -> Iterator[LoopClock]:
        self.clock = LoopClock(len(sim.recorded) if isinstance(sim, RecordedGrid) else 0)
        yield self.clock


def run(quick: bool) -> list[dict]:
    """Per world: CPU and wall milliseconds per fit of both models, their ratios to the default
    bed's, and the loop's start (the code table)."""
    iterations = 100 if quick else 400
    scan_spacing = 20.0 if quick else 10.0
    best: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as folder:
        inputs = grid_and_cae(Path(folder))
        for round_ in range(2):
            for world in WORLDS if round_ == 0 else WORLDS[::-1]:
                settings = inputs | {
                    "iterations": iterations,
                    "memory.mem_size": 20,
                    "simulator.scan_spacing_mm": scan_spacing,
                    "world.distractor": world,
                }
                config = load_config("one-slot-adam", settings)
                clocked = ClockedRuns()
                start_run(config, Path(folder) / f"{world}-{round_}", progress=False, recorder=clocked)
                measured = clocked.clock.measured()
                if world not in best or measured["cpu"] < best[world]["cpu"]:
                    best[world] = measured
    rows = []
    reference = best["none"]
    for world in WORLDS:
        name, m = ("default bed" if world == "none" else f"{world} world"), best[world]
        rows += [
            {
                "benchmark": f"replay of the {name} ({scan_spacing:g} mm scan), {iterations} it: per fit",
                "value": 1000 * m["cpu"],
                "unit": f"CPU ms ({m['fits']} fits)",
            },
            {
                "benchmark": "  per fit, against the default bed",
                "value": m["cpu"] / reference["cpu"],
                "unit": "x CPU",
            },
            {"benchmark": "  per fit, wall time", "value": 1000 * m["wall"], "unit": "ms"},
            {
                "benchmark": "  per fit, wall, against the default bed",
                "value": m["wall"] / reference["wall"],
                "unit": "x",
            },
            {
                "benchmark": "  loop start: code table, first evaluation and iteration",
                "value": m["start"],
                "unit": f"s ({m['recorded']} recorded images)",
            },
        ]
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="100 iterations on 20 mm scans")
    print_rows(run(parser.parse_args().quick))
