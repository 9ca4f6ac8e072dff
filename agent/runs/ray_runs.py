"""A sweep's runs as Ray tasks on nodes that share no files with the driver.

The driver prepares every input (see :func:`agent.runs.sweep.prepare_shared_inputs`) and puts
them in Ray's object store once (:mod:`agent.runs.shipped_inputs`); each task runs in a
folder of its own node (with the files of an interrupted run, to resume it) and returns its
run folder's files, which the driver writes into its own sweep folder. A run therefore
reaches the driver's folder only when its task ends: a sweep killed meanwhile resumes such a
run from its last checkpoint that reached the driver (or from the start).
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from agent.runs.planned_runs import PlannedRun, execute, input_key
from agent.runs.run_files import run_status
from agent.runs.shipped_inputs import ShippedInputs, gather_inputs
from lettuce_mj.files import atomic_write_bytes
from lettuce_mj.workers import ray_map


@dataclass(frozen=True)
class ShippedRun:
    """A run for a Ray task: what to run, which of the sweep's inputs, its files so far."""

    run: PlannedRun
    inputs: int
    """Index into the sweep's shipped inputs."""
    files: dict[str, bytes]
    """The files of an interrupted run (to resume it), by name; empty for a new run."""


def folder_files(folder: Path) -> dict[str, bytes]:
    """The files of a run folder by name (no temporary files of atomic writes)."""
    if not folder.is_dir():
        return {}
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and not p.name.endswith(".tmp")}


def write_files(folder: Path, files: dict[str, bytes]) -> None:
    """Write ``files`` (name -> bytes) into ``folder``; every name must be a plain file name
    (another node sent them): a path, ``..`` or an absolute name is refused before any file
    is written."""
    for name in files:
        if not isinstance(name, str) or name in ("", ".", "..") or Path(name).name != name or "\\" in name:
            raise ValueError(
                f"file name {name!r} from a Ray task is not a plain name of a file in its run folder "
                f"{folder}; none of that run's files were written"
            )
    for name, data in files.items():
        atomic_write_bytes(folder / name, data)


def execute_shipped(inputs: tuple[ShippedInputs, ...], shipped: ShippedRun) -> tuple[str, dict[str, bytes]]:
    """Bring a shipped run to completion in a folder of this node; returns what was done (see
    :func:`agent.runs.planned_runs.execute`) and the run folder's files. Any other error (a
    full disk on this node, say) is this run's failure, ``failed: <type>: <error>``, not the
    sweep's: the other runs in flight go on, and the files so far come back to resume from."""
    with tempfile.TemporaryDirectory(prefix="lettuce-run-") as folder:
        run_dir = Path(folder) / "run"
        try:
            write_files(run_dir, shipped.files)
            outcome = execute(replace(shipped.run, run_dir=run_dir), inputs[shipped.inputs])
        except Exception as error:  # noqa: BLE001 - the task's boundary: one run's failure
            outcome = f"failed: {type(error).__name__}: {error}"
        return outcome, folder_files(run_dir)


def ray_runs(runs: list[PlannedRun], address: str | None) -> Iterator[tuple[PlannedRun, str]]:
    """``(run, what was done)`` for every run, as Ray tasks on the cluster at ``address`` (Ray
    connected already), finished ones skipped; each run's files land in its ``run_dir``."""
    keys: dict[str, int] = {}
    inputs: list[ShippedInputs] = []
    shipped = []
    for run in runs:
        if run_status(run.run_dir) == "done":
            yield run, "skipped"
            continue
        key = input_key(run)
        if key not in keys:
            keys[key] = len(inputs)
            inputs.append(gather_inputs(run.config))
        shipped.append(ShippedRun(run, keys[key], folder_files(run.run_dir)))
    for item, (outcome, files) in ray_map(execute_shipped, shipped, address, tuple(inputs)):
        try:
            write_files(item.run.run_dir, files)
        except ValueError as error:
            outcome = f"failed: {error}"
        yield item.run, outcome
