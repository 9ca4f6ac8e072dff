"""Run the project's benchmarks and print one table (measured side by side in this run).

    python scripts/bench.py                 # every section
    python scripts/bench.py gantry agent    # some sections
    python scripts/bench.py --quick         # smaller sizes, for a smoke run

Sections live in ``scripts/bench_<section>.py``; each exposes ``run(quick) -> rows``.
"""

from __future__ import annotations

import argparse
import platform

import bench_agent
import bench_datasets
import bench_distractors
import bench_fit
import bench_gantry
import bench_grbl
import bench_options
import bench_plants
import bench_rerun
import bench_sweep
from bench_common import print_rows

SECTIONS = {
    "gantry": bench_gantry,
    "plants": bench_plants,
    "datasets": bench_datasets,
    "fit": bench_fit,
    "agent": bench_agent,
    "rerun": bench_rerun,
    "sweep": bench_sweep,
    "grbl": bench_grbl,
    "options": bench_options,
    "distractors": bench_distractors,
}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "sections", nargs="*", help=f"sections to run (default: all of {', '.join(SECTIONS)})"
    )
    parser.add_argument("--quick", action="store_true", help="smaller sizes for a quick check")
    args = parser.parse_args()
    unknown = set(args.sections) - set(SECTIONS)
    if unknown:
        parser.error(f"unknown section(s) {sorted(unknown)}; choose from {', '.join(SECTIONS)}")
    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}")
    for section in args.sections or SECTIONS:
        print(f"\n## {section}")
        print_rows(SECTIONS[section].run(quick=args.quick))


if __name__ == "__main__":
    main()
