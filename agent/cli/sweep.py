"""The ``sweep`` and ``report`` commands of ``lettuce-agent``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from agent.runs.sweep import DEFAULT_SWEEP
from lettuce_mj.cli.app import RayAddressOption, UseRayOption


def sweep_command(
    sweep_file: Annotated[
        Path,
        typer.Argument(
            help="A sweep TOML file; default: the paper's sweep, agent/sweeps/paper.toml in the package.",
            show_default=False,
        ),
    ] = DEFAULT_SWEEP,
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder of the sweep's run directories.")] = Path(
        "runs/paper"
    ),
    workers: Annotated[
        int | None, typer.Option("--workers", "-j", help="Local worker processes (default: cores).")
    ] = None,
    ray: UseRayOption = False,
    ray_address: RayAddressOption = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Run a grid of configurations x seeds; finished runs are skipped, interrupted ones resumed.

    The default is the paper's sweep: mem_size {0, 10, 20} x p_em {0.1, 0.01} x 5 seeds x
    5000 iterations at the paper's density (replay of the default bed's 5 mm scan). Stop it
    at any time (Ctrl-C) and run the same command again to continue.
    """
    from agent.runs.sweep import load_sweep, run_sweep

    spec = load_sweep(sweep_file)
    outcomes = run_sweep(
        spec,
        out,
        workers=workers,
        ray_address=ray_address,
        use_ray=ray or ray_address is not None,
        progress=not quiet,
    )
    counts = {what: list(outcomes.values()).count(what) for what in ("ran", "resumed", "skipped")}
    failed = {run: outcome for run, outcome in outcomes.items() if outcome.startswith("failed")}
    typer.echo(
        f"{out}: {counts['ran']} ran, {counts['resumed']} resumed, {counts['skipped']} already done, "
        f"{len(failed)} failed"
    )
    for run, outcome in failed.items():
        typer.echo(f"  {run}: {outcome}", err=True)
    if failed:
        raise typer.Exit(2)


def report_command(
    sweep_dir: Annotated[Path, typer.Argument(help="The -o folder of `lettuce-agent sweep`.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the figures and tables.")] = Path(
        "report"
    ),
) -> None:
    """Figures (MSE mean +- std per pivot, per-run figures) and the summary table of a sweep."""
    from agent.results.report import write_report

    written = write_report(sweep_dir, out)
    for path in written["figures"]:
        typer.echo(path)
    typer.echo(out / "summary.md")
