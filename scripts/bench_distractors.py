"""What a distractor world costs a replay run per fit, against the default bed, side by side.

The recommended configuration (``one-slot-adam``, mem 20, the same seed and iterations) on the
replay of the default bed and of each distractor world (``[world]``: a noisy TV, wind, a
flicker, dose 0.1 at the workspace's centre, K = 8 variants), with the same image set and
fast CAE (seeded weights: the cost of a fit does not depend on what the CAE learned). The
scans are made on first use and cached (every 10 mm, or 20 with --quick: a world's scan
renders K variants of each view that sees it); their time is not counted. A replay's loop
starts by encoding every recorded image once (the code table; a world's variants make it up
to K times larger): the time per fit leaves it out, and it has rows of its own. The runs go
round twice, the second time in reverse order, and each world keeps its faster round, so
that a busy machine's drift is not taken for a world's cost. Target: a world's time per fit
at most 10 % above the default bed's.

    python scripts/bench_distractors.py [--quick]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from bench_common import grid_and_cae, print_rows

from agent.learner.codes import RecordedGrid, SampleCodes
from agent.networks.cae import load_cae
from agent.runs.config import RunConfig, load_config
from agent.runs.run import start_run
from agent.runs.run_inputs import run_simulator

WORLDS = ("none", "noisy-tv", "wind", "flicker")


def code_table(config: RunConfig) -> tuple[float, int]:
    """Seconds and images of the one-time encoding of the replay's recorded images (a world's
    variants among them) that the loop starts with."""
    sim = run_simulator(config, progress=False)
    try:
        assert isinstance(sim, RecordedGrid)
        cae = load_cae(Path(config.cae.checkpoint))
        started = time.perf_counter()
        SampleCodes(sim, cae)
        return time.perf_counter() - started, len(sim.recorded)
    finally:
        sim.close()


def run(quick: bool) -> list[dict]:
    """Per world: milliseconds per fit of both models with the code table's one-time encoding
    left out, its ratio to the default bed's, the code table, and the time per fit with it."""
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
                summary = start_run(config, Path(folder) / f"{world}-{round_}", progress=False)
                table_s, images = code_table(config)
                loop_s, fits = summary["seconds_this_session"], summary["fits"]
                measured = {"steady": (loop_s - table_s) / fits, "whole": loop_s / fits}
                measured |= {"table": table_s, "images": images, "fits": fits}
                if world not in best or measured["steady"] < best[world]["steady"]:
                    best[world] = measured
    rows = []
    for world in WORLDS:
        name, m = ("default bed" if world == "none" else f"{world} world"), best[world]
        rows += [
            {
                "benchmark": f"replay of the {name} ({scan_spacing:g} mm scan), {iterations} it: per fit",
                "value": 1000 * m["steady"],
                "unit": f"ms ({m['fits']} fits; code table left out)",
            },
            {
                "benchmark": "  per fit, against the default bed",
                "value": m["steady"] / best["none"]["steady"],
                "unit": "x",
            },
            {
                "benchmark": "  code table: recorded images encoded once",
                "value": m["table"],
                "unit": f"s ({m['images']} images)",
            },
            {"benchmark": "  per fit, the code table included", "value": 1000 * m["whole"], "unit": "ms"},
        ]
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="100 iterations on 20 mm scans")
    print_rows(run(parser.parse_args().quick))
