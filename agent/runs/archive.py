"""Compact records of finished runs, small enough to commit: a sweep's archive folder.

``lettuce-agent sweep ... --archive DIR`` (or ``lettuce-agent archive RUNS_DIR DIR``) copies
each finished run's record to ``DIR/<config name>/seed-<n>/``: its ``summary.json``,
``config.toml``, its slot (``slot.json``, agent.runs.record_checks) and one ``evaluation.npz``
with the ``eval_*`` arrays, the bed's changes (``growth_*``), the per-iteration goal and
command columns and the setup's goal and test positions and classes (no camera samples,
images or checkpoints); ``DIR/sweep.json`` records the sweep. A sweep skips the runs whose
record is archived even where their run directories are gone (a damaged record is not
archived: the sweep runs it again), and ``lettuce-agent report`` reads an archive as it reads
a sweep folder (:func:`load_record` gives both, each record checked against its slot).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from agent.checkpoint import load_npz, save_npz
from agent.learner.metrics import sample_spread
from agent.learner.motor import MotorSpace
from agent.runs import run_files
from agent.runs.planned_runs import PlannedRun
from agent.runs.record_checks import SLOT, WrongSlotError, check_arrays, check_slot, read_summary, slot_of
from agent.runs.run_files import run_status
from lettuce_mj.files import atomic_write_bytes

EVALUATION = "evaluation.npz"
ITERATION_KEYS = ("it_goal", "it_goal_random", "it_command", "it_command_random", "it_fits", "it_modality")
SETUP_KEYS = (
    "goal_position_mm",
    "goal_class",
    "test_position_mm",
    "test_learnable",
    "test_code",  # the forward model's mean-predictor baseline on a subset of the test images
    "workspace_mm",
    "modality_names",
    "goal_block",  # a blocked goals.schedule's (agent.learner.schedule.schedule_setup)
    "block_phase_end",
)
REMEDY = "resume or rerun that run"


def _cumulative_at(per_iteration: np.ndarray, iterations: np.ndarray) -> np.ndarray:
    """The running total of a per-iteration count after each of ``iterations`` iterations."""
    return np.concatenate([[0], np.cumsum(per_iteration)])[iterations].astype(np.int64)


def compact_record(run_dir: Path) -> dict[str, np.ndarray]:
    """A finished run's compact arrays, read from its metrics.npz and setup.npz.

    Runs that predate ``eval_fits`` / ``eval_samples`` get them counted from ``it_fits`` and
    ``sample_iteration`` (the same totals); ``spread`` is the samples' cover of the workspace
    (agent.learner.metrics.sample_spread), the one thing kept of the samples. Per-evaluation
    codes (``eval_*_code``) are left out: they are large and no report reads them."""
    metrics = load_npz(run_dir / run_files.METRICS, REMEDY)
    missing = [key for key in ("eval_iteration", "it_goal", "sample_position_mm") if key not in metrics]
    if missing:
        raise ValueError(f"{run_dir / run_files.METRICS} has no array {missing[0]!r}; {REMEDY}")
    setup = load_npz(run_dir / run_files.SETUP, REMEDY, ("goal_position_mm", "test_position_mm"), SETUP_KEYS)
    record = {
        key: value
        for key, value in metrics.items()
        if (key.startswith(("eval_", "growth_")) and not key.endswith("_code")) or key in ITERATION_KEYS
    }
    iterations = metrics["eval_iteration"]
    if "eval_fits" not in record:
        record["eval_fits"] = _cumulative_at(metrics["it_fits"], iterations)
    if "eval_samples" not in record:
        per_iteration = np.bincount(metrics["sample_iteration"], minlength=len(metrics["it_goal"]))
        record["eval_samples"] = _cumulative_at(per_iteration, iterations)
    motor = MotorSpace.of_setup(setup)
    record["spread"] = np.array(sample_spread(metrics["sample_position_mm"], motor.low_mm, motor.high_mm))
    return record | setup


def record_dir(archive: Path, run: PlannedRun) -> Path:
    """Where ``run``'s record goes in the archive folder ``archive``."""
    return Path(archive) / run.config_name / run.run_dir.name


def _is_whole(record: Path) -> bool:
    """Whether ``record`` holds a record's files (its summary.json is written last)."""
    return (record / run_files.SUMMARY).is_file() and (record / EVALUATION).is_file()


def _remedy(folder: Path) -> str:
    if _is_whole(folder) and not (folder / run_files.METRICS).exists():
        return (
            f"delete {folder} and run the sweep again with the same --archive (or `lettuce-agent "
            "archive` of its sweep folder, where the run's folder is kept)"
        )
    return REMEDY


def load_record(run: PlannedRun) -> dict[str, np.ndarray] | None:
    """The compact arrays of ``run``, from an archived record or a run directory in
    ``run.run_dir``; None while the run is not finished. A record in another run's slot
    (agent.runs.record_checks.check_slot) or a damaged one is an error naming its file."""
    folder = run.run_dir
    if _is_whole(folder):
        record = load_npz(folder / EVALUATION, _remedy(folder))
    elif run_status(folder) == "done":
        record = compact_record(folder)
    else:
        return None
    check_slot(run, folder)
    source = folder / (EVALUATION if _is_whole(folder) else run_files.METRICS)
    check_arrays(record, read_summary(folder, _remedy(folder)), source, _remedy(folder))
    return record


def is_archived(run: PlannedRun, archive: Path) -> bool:
    """Whether ``archive`` holds ``run``'s whole record; a damaged one is not (the sweep runs
    the run again, or archives it again), one in the wrong slot is an error."""
    record = record_dir(archive, run)
    if not _is_whole(record):
        return False
    try:
        load_record(dataclasses.replace(run, run_dir=record))
    except WrongSlotError:
        raise
    except (ValueError, FileNotFoundError):
        return False
    return True


def archive_run(run: PlannedRun, record: Path) -> None:
    """Copy a finished run's compact record to ``record`` with its slot; summary.json last,
    so a record cut short is not taken for a whole one."""
    arrays = compact_record(run.run_dir)
    record.mkdir(parents=True, exist_ok=True)
    save_npz(record / EVALUATION, arrays)
    atomic_write_bytes(record / SLOT, json.dumps(slot_of(run), indent=2).encode())
    for name in (run_files.CONFIG, run_files.SUMMARY):
        atomic_write_bytes(record / name, (run.run_dir / name).read_bytes())


def archive_runs(runs: Iterable[PlannedRun], archive: Path, progress: bool = True) -> dict[str, int]:
    """Archive every finished run of ``runs`` not archived yet (a damaged record again);
    counts of ``archived``, ``already`` (in the archive) and ``unfinished`` runs."""
    counts = dict.fromkeys(("archived", "already", "unfinished"), 0)
    for run in tqdm(list(runs), unit="run", desc="archive", disable=not progress):
        if is_archived(run, archive):
            counts["already"] += 1
        elif run_status(run.run_dir) == "done":
            archive_run(run, record_dir(archive, run))
            counts["archived"] += 1
        else:
            counts["unfinished"] += 1
    return counts
