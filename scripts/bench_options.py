"""What the agent's options beyond the paper cost per iteration, measured side by side.

The recommended configuration (``one-slot-adam``, mem 20) on the default bed's cached 5 mm
scan, the same seed and iterations for each option: the frozen CAE (the reference), the
online CAE (from the pretrained CAE and from random weights), the moving goals, and the
depth modality alone and beside gray (the first depth run scans the bed with depth and
trains its CAE: minutes, once, cached and not counted here).

    python scripts/bench_options.py [--quick]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from bench_common import print_rows

from agent.runs.config import load_config
from agent.runs.run import start_run

OPTIONS = {
    "frozen CAE (reference)": {},
    "online CAE, pretrained start": {"cae.online": True},
    "online CAE, random start": {"cae.online": True, "cae.start": "random"},
    "self-organising goals": {"goals.strategy": "som-online"},
    "depth camera alone": {"modality.use": "depth"},
    "gray and depth": {"modality.use": "gray+depth"},
}


def run(quick: bool) -> list[dict]:
    """Per option: milliseconds per iteration and per fit (moves differ in length between
    options, and so do their samples and fits), the ratio per fit to the frozen CAE, and the
    share of the online CAE's own steps."""
    iterations = 100 if quick else 400
    rows, reference = [], None
    with tempfile.TemporaryDirectory() as folder:
        for index, (name, overrides) in enumerate(OPTIONS.items()):
            settings = {"iterations": iterations, "memory.mem_size": 20} | overrides
            summary = start_run(
                load_config("one-slot-adam", settings), Path(folder) / str(index), progress=False
            )
            seconds, fits = summary["seconds_this_session"], summary["fits"]
            per_fit = 1000 * seconds / fits
            reference = reference or per_fit
            rows += [
                {
                    "benchmark": f"{name}, {iterations} it",
                    "value": 1000 * seconds / iterations,
                    "unit": "ms/iteration",
                },
                {"benchmark": "  per fit of both models", "value": per_fit, "unit": f"ms ({fits} fits)"},
                {"benchmark": "  per fit, against the frozen CAE", "value": per_fit / reference, "unit": "x"},
            ]
            cae_seconds = summary["seconds_by_part_all_sessions"].get("cae_fit")
            if cae_seconds is not None:
                rows.append(
                    {
                        "benchmark": "  share of the CAE's steps",
                        "value": 100 * cae_seconds / seconds,
                        "unit": "%",
                    }
                )
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="100 iterations per option")
    print_rows(run(parser.parse_args().quick))
