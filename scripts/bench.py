"""Run the project's benchmarks and print one table (measured side by side in this run).

    python scripts/bench.py                 # every section
    python scripts/bench.py gantry agent    # some sections
    python scripts/bench.py --quick         # smaller sizes, for a smoke run

Sections live in ``scripts/bench_<section>.py``; each exposes ``run(quick) -> rows``.
"""

from __future__ import annotations

import argparse
import importlib
import platform
import sys
from pathlib import Path

SECTIONS = ("gantry", "plants", "datasets", "fit", "agent", "rerun", "sweep", "grbl")


def print_rows(rows: list[dict]) -> None:
    width = max(len(row["benchmark"]) for row in rows)
    print(f"| {'benchmark'.ljust(width)} | {'value':>12} | unit |")
    print(f"|{'-' * (width + 2)}|{'-' * 14}|------|")
    for row in rows:
        print(f"| {row['benchmark'].ljust(width)} | {row['value']:>12.4g} | {row['unit']} |")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "sections", nargs="*", help=f"sections to run (default: all of {', '.join(SECTIONS)})"
    )
    parser.add_argument("--quick", action="store_true", help="smaller sizes for a quick check")
    args = parser.parse_args()
    sys.path.insert(0, str(Path(__file__).parent))
    unknown = set(args.sections) - set(SECTIONS)
    if unknown:
        parser.error(f"unknown section(s) {sorted(unknown)}; choose from {', '.join(SECTIONS)}")
    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}")
    for section in args.sections or SECTIONS:
        module = importlib.import_module(f"bench_{section}")
        print(f"\n## {section}")
        print_rows(module.run(quick=args.quick))


if __name__ == "__main__":
    main()
