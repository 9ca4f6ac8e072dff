"""One run of a sweep, and how it is brought to completion (in a worker, locally or on Ray)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agent.runs import run_files
from agent.runs.config import RunConfig
from agent.runs.config_diff import config_differences
from agent.runs.run import LOCAL_INPUTS, resume_run, start_run
from agent.runs.run_files import run_status
from agent.runs.shipped_inputs import RunInputs


@dataclass(frozen=True)
class PlannedRun:
    """One run of a sweep: its grid point, seed, resolved config and directory."""

    point: dict[str, Any]
    seed: int
    config: RunConfig
    run_dir: Path
    sweep: str = ""
    """The sweep's digest (agent.runs.sweep.SweepSpec.digest): its records' slot names it."""

    @property
    def config_name(self) -> str:
        return self.run_dir.parent.name


def execute(run: PlannedRun, inputs: RunInputs = LOCAL_INPUTS) -> str:
    """Bring one run to completion; returns what was done (``skipped``, ``resumed``, ``ran``,
    or ``failed: <why>`` for a run that stopped with a user-level error, e.g. diverging models,
    or whose folder holds a run of another config, so that one bad configuration does not hold
    up or hide the rest of the sweep). ``inputs``: where its simulator, image set and CAEs come
    from."""
    status = run_status(run.run_dir)
    if status != "new":
        other = _other_config(run)
        if other:
            return f"failed: {other}"
    try:
        if status == "done":
            return "skipped"
        if status == "interrupted":
            resume_run(run.run_dir, progress=False, inputs=inputs)
            return "resumed"
        start_run(run.config, run.run_dir, progress=False, inputs=inputs)
        return "ran"
    except (ValueError, FileNotFoundError, FileExistsError) as error:
        return f"failed: {error}"


def _other_config(run: PlannedRun) -> str:
    """Why the run folder holds another run than ``run`` (its config.toml differs from the
    planned config in a key the run reads), or nothing."""
    path = run.run_dir / run_files.CONFIG
    try:
        recorded = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        return f"{path} cannot be read ({error}); move {run.run_dir} away and run the sweep again"
    differing = [
        f"{key} (there {before!r}, planned {now!r})"
        for key, before, now in config_differences(recorded, run.config)
    ]
    if not differing:
        return ""
    return (
        f"{path} holds another run than the sweep plans there: {'; '.join(differing)}. Move {run.run_dir} "
        "away (or restore the sweep's config) and run the sweep again"
    )


def input_key(run: PlannedRun) -> str:
    """The config sections a run's inputs (the replayed scan and a growing bed's scan of each
    stage, the image set, the CAEs) depend on, as text (a growth schedule is a list)."""
    config = run.config
    return repr((config.simulator, config.data, config.cae, config.modality, config.world, config.growth))
