"""Sweeps: a grid of configurations x seeds, each a run directory, on a process pool or Ray.

A sweep file (TOML) names a base config, the seeds, the grid and fixed overrides::

    base = "paper"                       # a config preset or a path
    seeds = [0, 1, 2, 3, 4]
    [grid]                               # dotted config keys -> values to cross
    "memory.mem_size" = [0, 10, 20]
    "memory.p_em" = [0.1, 0.01]
    arm = [                              # or tables of keys set together (arms)
        {"interest.mode" = "lp", "interest.lp_rule" = "paper"},
        {"interest.mode" = "random-goal", "interest.lp_rule" = "paper"},
    ]
    [set]                                # dotted config keys -> one value for every run
    iterations = 5000
    [analysis]                           # optional: the pre-registered analysis
    ...                                  # (agent.runs.analysis_plan)

The output folder holds ``sweep.json`` (the sweep and the layout version) and one run
directory per configuration and seed: ``<out>/<config name>/seed-<n>/``. Running a sweep
again skips finished runs and resumes interrupted ones; with an archive folder
(agent.runs.archive) it copies each finished run's compact record there and skips the runs
already archived, run directory or not.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
import re
import tomllib
from collections.abc import Iterator
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from agent.checkpoint import save_json
from agent.runs.analysis_plan import AnalysisPlan, parse_analysis
from agent.runs.archive import archive_run, is_archived, record_dir
from agent.runs.config import RunConfig, load_config, resolve_config_path, to_dict, with_overrides
from agent.runs.config_diff import config_differences
from agent.runs.planned_runs import PlannedRun, execute, input_key
from agent.runs.run import configure_torch
from agent.runs.run_files import run_status
from lettuce_mj.files import exclusive_lock
from lettuce_mj.workers import process_map, ray_session  # stdlib only (Ray imported when used)

SWEEP_FORMAT = "lettuce-agent-sweep/1"
SWEEP_KEYS = {"base", "seeds", "grid", "set", "analysis"}
DEFAULT_SWEEP = Path(__file__).resolve().parents[1] / "sweeps" / "paper.toml"


@dataclass(frozen=True)
class SweepSpec:
    """What to run: ``base`` config crossed with ``grid``, each at every seed."""

    base: str = "paper"
    """A config preset name or a TOML path, as for ``lettuce-agent run --config``."""
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """Seeds run for every configuration."""
    grid: dict[str, tuple[Any, ...]] = field(default_factory=dict)
    """Dotted config key -> the values to cross."""
    overrides: dict[str, Any] = field(default_factory=dict)
    """Dotted config key -> one value for every run (the file's ``[set]`` table)."""
    analysis: AnalysisPlan | None = None
    """The pre-registered analysis (the file's ``[analysis]`` table), if it has one."""

    def to_json(self) -> dict:
        return {
            "base": self.base,
            "seeds": list(self.seeds),
            "grid": {k: list(v) for k, v in self.grid.items()},
            "set": self.overrides,
            "analysis": None if self.analysis is None else self.analysis.to_json(),
        }

    def digest(self) -> str:
        """What the runs' slots name: the base, grid and fixed overrides (not the seeds, which
        a sweep may extend, nor the analysis, which changes no run)."""
        what = {key: value for key, value in self.to_json().items() if key in ("base", "grid", "set")}
        return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:16]


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file; every error names the file and the key."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep file {path} does not exist; the paper's sweep is {DEFAULT_SWEEP}")
    try:
        values = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"sweep file {path} is not valid TOML: {error}") from error
    unknown = set(values) - SWEEP_KEYS
    if unknown:
        raise ValueError(
            f"sweep file {path}: unknown key(s) {', '.join(sorted(unknown))}; "
            f"a sweep file has {', '.join(sorted(SWEEP_KEYS))}"
        )
    seeds = values.get("seeds", list(SweepSpec.seeds))
    if not (isinstance(seeds, list) and seeds and all(type(s) is int and s >= 0 for s in seeds)):
        raise ValueError(f"sweep file {path}: seeds must be a non-empty list of integers >= 0")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"sweep file {path}: seeds {seeds} repeat a seed")
    grid = values.get("grid", {})
    for key, options in grid.items():
        if not isinstance(options, list) or not options or len(set(map(repr, options))) != len(options):
            raise ValueError(f"sweep file {path}: grid.{key} must be a non-empty list of distinct values")
        bundles = [option for option in options if isinstance(option, dict)]
        if bundles and (len(bundles) != len(options) or len({tuple(b) for b in bundles}) != 1):
            raise ValueError(
                f"sweep file {path}: grid.{key} mixes values and tables, or tables of different keys; "
                "a grid entry of tables (an arm each) gives every table the same dotted keys"
            )
    grid = {key: tuple(options) for key, options in grid.items()}
    try:
        analysis = parse_analysis(values["analysis"], key_values(grid)) if "analysis" in values else None
    except ValueError as error:
        raise ValueError(f"sweep file {path}: {error}") from error
    spec = SweepSpec(
        base=str(values.get("base", "paper")),
        seeds=tuple(seeds),
        grid=grid,
        overrides=dict(values.get("set", {})),
        analysis=analysis,
    )
    try:
        plan(spec, Path("."))  # resolves every config: unknown keys and bad values surface now
    except (ValueError, FileNotFoundError) as error:
        raise ValueError(f"sweep file {path}: {error}") from error
    return spec


def config_name(point: dict[str, Any]) -> str:
    """A folder name for a grid point, e.g. ``mem_size-20_p_em-0.1``.

    A value that is not a plain word or number (a path, say) is shortened to its safe
    characters plus a digest, so a name never holds a separator or ``..``.
    """
    if not point:
        return "base"
    return "_".join(f"{key.rsplit('.', 1)[-1]}-{_name_part(value)}" for key, value in point.items())


def _name_part(value: Any) -> str:
    text = str(value)
    if re.fullmatch(r"[A-Za-z0-9+-]+(\.[A-Za-z0-9+-]+)*", text):
        return text
    safe = re.sub(r"[^A-Za-z0-9+-]+", ".", text).strip(".")[-24:]
    return f"{safe}.{hashlib.sha256(text.encode()).hexdigest()[:8]}".lstrip(".")


def grid_choices(spec: SweepSpec) -> Iterator[dict[str, Any]]:
    """Every combination of the grid's values, as grid entry (an axis: a dotted config key, or
    the name of a list of tables such as ``arm``) -> the value or table it takes."""
    axes = list(spec.grid)
    for values in itertools.product(*(spec.grid[axis] for axis in axes)):
        yield dict(zip(axes, values, strict=True))


def point_of(choices: dict[str, Any]) -> dict[str, Any]:
    """A combination's dotted config keys -> values; a table contributes each of its keys."""
    point: dict[str, Any] = {}
    for axis, value in choices.items():
        point |= value if isinstance(value, dict) else {axis: value}
    return point


def grid_points(spec: SweepSpec) -> Iterator[dict[str, Any]]:
    """Every combination of the grid's values, as dotted config keys -> values."""
    return map(point_of, grid_choices(spec))


def key_values(grid: dict[str, tuple[Any, ...]]) -> dict[str, tuple[Any, ...]]:
    """The values each dotted config key takes over the grid (an arm table's keys included)."""
    values: dict[str, tuple[Any, ...]] = {}
    for key, options in grid.items():
        for option in options:
            for name, value in (option if isinstance(option, dict) else {key: option}).items():
                values[name] = (*values.get(name, ()), value)
    return values


def base_config(spec: SweepSpec) -> RunConfig:
    """The sweep's base config with its ``[set]`` overrides: what every run starts from."""
    return load_config(resolve_config_path(spec.base), spec.overrides)


def plan(spec: SweepSpec, out_dir: Path) -> list[PlannedRun]:
    """Every run of the sweep, seed by seed, configurations in grid order within a seed.

    Seeds outermost: a sweep stopped part way has every configuration at its first seeds,
    which is what a report can compare."""
    base = base_config(spec)
    points = list(grid_points(spec))
    names = [config_name(point) for point in points]
    if len(set(names)) != len(names):
        clash = next(name for name in names if names.count(name) > 1)
        raise ValueError(
            f"two grid points share the folder name {clash!r}; make the grid values distinct as text"
        )
    runs, digest = [], spec.digest()
    for seed in spec.seeds:
        for point in points:
            config = with_overrides(base, {**point, "seed": seed})
            run_dir = out_dir / config_name(point) / f"seed-{seed}"
            runs.append(PlannedRun(point, seed, config, run_dir, digest))
    return runs


def check_sweep_dirs(spec: SweepSpec, *folders: Path) -> None:
    """Check that each folder (the -o folder, an archive) is new, empty, or holds a
    ``sweep.json`` of this same sweep on the same base config (keys its runs never read
    aside, agent.runs.config_diff); writes nothing."""
    base = base_config(spec)
    for folder in map(Path, folders):
        record = folder / "sweep.json"
        if record.exists():
            recorded = load_sweep_record(folder)
            if recorded.analysis != spec.analysis and dataclasses.replace(recorded, analysis=None) == (
                dataclasses.replace(spec, analysis=None)
            ):
                raise ValueError(
                    f"the [analysis] table differs from the one {record} recorded when the sweep began "
                    "(it is pre-registered); restore it, or run the sweep into another folder"
                )
            if recorded != spec:
                raise ValueError(
                    f"{folder} holds a different sweep ({record}); use the same sweep file or another folder"
                )
            _check_same_base(json.loads(record.read_text()).get("base_config"), base, spec, folder)
        elif folder.exists() and any(folder.iterdir()):
            raise FileExistsError(
                f"{folder} is not empty and holds no sweep.json; choose an empty or new folder"
            )


def prepare_sweep_dir(spec: SweepSpec, *folders: Path) -> None:
    """:func:`check_sweep_dirs`, then write ``sweep.json`` (the sweep and its resolved base
    config) in each folder that has none, or one without a base config; every folder is
    checked before any is written. An existing record is kept as it is: it says what the
    sweep's first runs ran on."""
    check_sweep_dirs(spec, *folders)
    base = base_config(spec)
    for folder in map(Path, folders):
        record = folder / "sweep.json"
        if record.exists() and "base_config" in json.loads(record.read_text()):
            continue
        save_json(record, {"format": SWEEP_FORMAT, "sweep": spec.to_json(), "base_config": to_dict(base)})


def _check_same_base(recorded: dict | None, base: RunConfig, spec: SweepSpec, out_dir: Path) -> None:
    """Refuse a base config that changed since the sweep began: its runs would mix two configs
    (a sweep.json written before base configs were recorded is not checked)."""
    if recorded is None:
        return
    differing = [
        f"{key} (was {before!r}, now {now!r})" for key, before, now in config_differences(recorded, base)
    ]
    if differing:
        raise ValueError(
            f"the base config {spec.base} of the sweep in {out_dir} has changed since it began: "
            f"{'; '.join(differing)}. Restore it, or run the changed sweep into another -o"
        )


def load_sweep_record(out_dir: Path) -> SweepSpec:
    """The sweep that ``out_dir/sweep.json`` records (written by :func:`run_sweep`)."""
    record = Path(out_dir) / "sweep.json"
    if not record.is_file():
        raise FileNotFoundError(f"{out_dir} holds no sweep.json; is it the -o of `lettuce-agent sweep`?")
    try:
        found = json.loads(record.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{record} is corrupt ({error}); rerun the sweep into a new folder") from error
    if found.get("format") != SWEEP_FORMAT:
        raise ValueError(
            f"{out_dir} holds a sweep of format {found.get('format')!r}, this version reads "
            f"{SWEEP_FORMAT!r}; rerun it into a new folder (-o)"
        )
    sweep = found["sweep"]
    grid = {key: tuple(values) for key, values in sweep["grid"].items()}
    try:
        analysis = (
            None
            if sweep.get("analysis") is None
            else AnalysisPlan.from_json(sweep["analysis"], key_values(grid))
        )
    except ValueError as error:
        raise ValueError(
            f"{record}: {error}; restore the sweep's analysis as it was pre-registered"
        ) from error
    return SweepSpec(
        base=sweep["base"], seeds=tuple(sweep["seeds"]), grid=grid, overrides=sweep["set"], analysis=analysis
    )


def prepare_shared_inputs(runs: list[PlannedRun]) -> None:
    """Make the scans (a growing bed's of every stage), render the image sets and train the CAEs
    once, here, so parallel runs only read caches."""
    from agent.runs.run_inputs import image_set, modality_caes
    from agent.runs.shipped_inputs import LocalInputs

    seen = set()
    for run in runs:
        key = input_key(run)
        if key in seen or run_status(run.run_dir) == "done":
            continue
        seen.add(key)
        configure_torch(run.config)  # the runs' thread count: more threads only contend on a busy CPU
        sim = LocalInputs().simulator(run.config, progress=True)
        try:
            modality_caes(run.config, image_set(run.config, sim, progress=True), progress=True)
        finally:
            sim.close()


def sweep_runs(
    spec: SweepSpec, out_dir: Path, archive: Path | None = None
) -> tuple[list[PlannedRun], list[PlannedRun]]:
    """Every planned run of the sweep into ``out_dir`` and those whose whole record is in
    ``archive`` already (agent.runs.archive.is_archived), after checking both folders
    (:func:`check_sweep_dirs`); writes nothing (``lettuce-agent sweep --dry-run``)."""
    planned = plan(spec, Path(out_dir))
    check_sweep_dirs(spec, Path(out_dir), *([] if archive is None else [Path(archive)]))
    archived = [] if archive is None else [run for run in planned if is_archived(run, archive)]
    return planned, archived


def run_sweep(
    spec: SweepSpec,
    out_dir: Path,
    workers: int | None = None,
    ray_address: str | None = None,
    use_ray: bool = False,
    progress: bool = True,
    archive: Path | None = None,
) -> dict[str, str]:
    """Run every planned run not yet done; returns run directory -> what was done
    (``archived``: its record is in ``archive``, so it was not run here).

    On Ray (reached before any input is prepared) the runs need no file system shared with
    the driver: see :mod:`agent.runs.ray_runs`. With ``archive``, each finished run's compact
    record is copied there as it finishes (agent.runs.archive). The sweep holds the lock of
    ``out_dir`` while it runs: a second sweep into the same folder is refused at once."""
    out_dir = Path(out_dir)
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ValueError(f"--workers {workers}: use at least 1 worker")
    with exclusive_lock(out_dir, "sweep folder"):
        planned, archived = sweep_runs(spec, out_dir, archive)
        prepare_sweep_dir(spec, out_dir, *([] if archive is None else [Path(archive)]))
        outcomes = {str(run.run_dir): "archived" for run in archived}
        runs = [run for run in planned if str(run.run_dir) not in outcomes]
        with ray_session(ray_address) if use_ray else nullcontext():
            prepare_shared_inputs(runs)
            if use_ray:
                from agent.runs.ray_runs import ray_runs  # Ray is imported only when used

                done = ray_runs(runs, ray_address)
            else:
                done = process_map(execute, runs, workers)
            bar = tqdm(
                total=len(planned), initial=len(outcomes), unit="run", desc="sweep", disable=not progress
            )
            for run, outcome in done:
                if archive is not None and not outcome.startswith("failed"):
                    archive_run(run, record_dir(archive, run))
                outcomes[str(run.run_dir)] = outcome
                bar.update(1)
                left = len(planned) - len(outcomes)
                running = min(left, workers)
                bar.set_postfix(done=len(outcomes), running=running, left=left - running)
            bar.close()
    return outcomes
