"""The ``sweep``, ``archive`` and ``report`` commands of ``lettuce-agent``."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Annotated

import typer

from agent.runs.sweep import DEFAULT_SWEEP, SweepSpec
from lettuce_mj.cli.app import RayAddressOption, UseRayOption

SHIPPED_SWEEPS = DEFAULT_SWEEP.parent


def shipped_sweeps() -> list[str]:
    """The names of the sweeps shipped in agent/sweeps (``paper``, ``one-slot``, ...)."""
    return sorted(path.stem for path in SHIPPED_SWEEPS.glob("*.toml"))


def sweep_spec(sweep: str, seeds: list[int] | None = None, iterations: int | None = None) -> SweepSpec:
    """The sweep of a file or a shipped sweep's name, with its seeds and iterations overridden
    when given."""
    from agent.runs.sweep import load_sweep

    path = Path(sweep)
    if not path.is_file() and (SHIPPED_SWEEPS / f"{sweep}.toml").is_file():
        path = SHIPPED_SWEEPS / f"{sweep}.toml"
    elif not path.is_file():
        raise FileNotFoundError(
            f"sweep {sweep} is neither a file nor a shipped sweep ({', '.join(shipped_sweeps())})"
        )
    spec = load_sweep(path)
    if seeds:
        if len(set(seeds)) != len(seeds) or min(seeds) < 0:
            raise ValueError(f"--seeds {seeds}: give distinct seeds >= 0")
        spec = dataclasses.replace(spec, seeds=tuple(seeds))
    if iterations is not None:
        spec = dataclasses.replace(spec, overrides=spec.overrides | {"iterations": iterations})
    return spec


def sweep_command(
    sweep: Annotated[
        str,
        typer.Argument(
            help=f"A sweep TOML file, or a shipped sweep: {', '.join(shipped_sweeps())}.",
            show_default="paper",
        ),
    ] = "paper",
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder of the sweep's run directories.")] = Path(
        "runs/paper"
    ),
    workers: Annotated[
        int | None, typer.Option("--workers", "-j", help="Local worker processes (default: cores).")
    ] = None,
    ray: UseRayOption = False,
    ray_address: RayAddressOption = None,
    seeds: Annotated[
        list[int] | None, typer.Option("--seeds", help="Run these seeds instead of the file's (repeatable).")
    ] = None,
    iterations: Annotated[
        int | None, typer.Option(min=1, help="Iterations of every run, instead of the file's.")
    ] = None,
    archive: Annotated[
        Path | None,
        typer.Option(
            help="Also copy each finished run's compact record (summary, config, evaluation.npz) to "
            "this folder, and skip the runs already recorded there."
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run",
            help="Check the folders and list the runs the sweep would run (those not in the archive); "
            "run nothing, write nothing.",
        ),
    ] = False,
) -> None:
    """Run a grid of configurations x seeds; finished runs are skipped, interrupted ones resumed.

    The default is the paper's sweep: mem_size {0, 10, 20} x p_em {0.1, 0.01} x 5 seeds x
    5000 iterations at the paper's density (replay of the default bed's 5 mm scan). Stop it
    at any time (Ctrl-C) and run the same command again to continue.
    """
    from agent.runs.sweep import run_sweep, sweep_runs

    spec = sweep_spec(sweep, seeds, iterations)
    if dry_run:
        planned, archived = sweep_runs(spec, out, archive)
        pending = [run for run in planned if run not in archived]
        for waiting in pending:
            typer.echo(f"  {waiting.run_dir}")
        in_archive = f", {len(archived)} in the archive" if archive else ""
        typer.echo(f"{out}: {len(pending)} to run{in_archive}")
        return
    outcomes = run_sweep(
        spec,
        out,
        workers=workers,
        ray_address=ray_address,
        use_ray=ray or ray_address is not None,
        progress=not quiet,
        archive=archive,
    )
    counts = {what: list(outcomes.values()).count(what) for what in ("ran", "resumed", "skipped", "archived")}
    failed = {run: outcome for run, outcome in outcomes.items() if outcome.startswith("failed")}
    typer.echo(
        f"{out}: {counts['ran']} ran, {counts['resumed']} resumed, {counts['skipped']} already done, "
        f"{len(failed)} failed" + (f", {counts['archived']} in the archive" if archive else "")
    )
    for run, outcome in failed.items():
        typer.echo(f"  {run}: {outcome}", err=True)
    if failed:
        raise typer.Exit(2)


def archive_command(
    sweep_dir: Annotated[Path, typer.Argument(help="The -o folder of `lettuce-agent sweep`.")],
    archive: Annotated[Path, typer.Argument(help="The archive folder (made if new).")],
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Copy the compact record of every finished run of a sweep folder to an archive folder
    (DIR/<config name>/seed-<n>/: summary.json, config.toml, evaluation.npz), small enough to
    commit; `report` reads the archive as it reads the sweep folder."""
    from agent.runs.archive import archive_runs
    from agent.runs.sweep import load_sweep_record, plan, prepare_sweep_dir

    spec = load_sweep_record(sweep_dir)
    prepare_sweep_dir(spec, archive)
    counts = archive_runs(plan(spec, sweep_dir), archive, progress=not quiet)
    typer.echo(
        f"{archive}: {counts['archived']} archived, {counts['already']} already there, "
        f"{counts['unfinished']} not finished"
    )


def _exploratory_metric(given: str) -> tuple[str, float | None]:
    """``METRIC`` or ``METRIC=MARGIN`` of ``--exploratory``, checked."""
    from agent.runs.analysis_plan import METRICS, check_margin

    name, _, margin = given.partition("=")
    if name not in METRICS:
        raise ValueError(f"--exploratory {given}: not a metric; choose from {', '.join(METRICS)}")
    if not margin:
        return name, None
    try:
        value = float(margin)
    except ValueError:
        value = math.nan
    try:
        return name, check_margin(name, value, "the margin")
    except ValueError as error:
        raise ValueError(f"--exploratory {given}: {error}") from None


def report_command(
    sweep_dir: Annotated[
        Path, typer.Argument(help="The -o folder of `lettuce-agent sweep`, or its --archive folder.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the figures and tables.")] = Path(
        "report"
    ),
    tables_only: Annotated[
        bool, typer.Option("--tables-only", help="Write the tables, draw no figures.")
    ] = False,
    exploratory: Annotated[
        list[str] | None,
        typer.Option(
            "--exploratory",
            help="METRIC or METRIC=MARGIN: a metric to test beside the pre-registered ones (repeatable), "
            "e.g. changed_goal_share=0.05 (the margin of its equivalence test); the report names it "
            "exploratory and tests it in a family of its own.",
        ),
    ] = None,
    seeds: Annotated[
        list[int] | None,
        typer.Option(
            "--seeds", help="Report only these seeds of the sweep (repeatable); default: every seed."
        ),
    ] = None,
) -> None:
    """Figures (MSE and R² mean +- sd per pivot against iterations and fits, goal choices, per-run
    figures) and the tables of a sweep: summary, paired comparisons and, for a sweep file with an
    \\[analysis] table, the When-curiosity-helps section."""
    from agent.results.report import write_report

    margins = dict(_exploratory_metric(given) for given in exploratory or [])
    written = write_report(sweep_dir, out, with_figures=not tables_only, exploratory=margins, seeds=seeds)
    for path in written["figures"]:
        typer.echo(path)
    typer.echo(out / "summary.md")
