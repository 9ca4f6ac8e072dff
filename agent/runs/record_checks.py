"""Checks of a run's compact record before anything is computed from it: that it belongs to
its slot of the sweep, and that its arrays are whole.

A record carries its slot in ``slot.json`` (the sweep's digest, the grid point, the seed;
written when it is archived), and every record carries its config (``config.toml``): a record
copied or moved into another configuration's or seed's folder is refused, naming the file,
instead of being counted for the wrong arm. Records archived before slots were written are
checked through their config alone.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from agent.runs import run_files
from agent.runs.config_diff import recorded_values
from agent.runs.planned_runs import PlannedRun

SLOT = "slot.json"
MAY_BE_NAN = {
    "eval_cae_recent_loss": "NaN while the online CAE's buffer of recent images is empty",
    "eval_memory_spread": "NaN at evaluations before a resumed run logged the memory's content",
    "eval_memory_code_variance": "NaN at evaluations before a resumed run logged the memory's content",
}
"""Columns whose NaN a whole run writes by design, with why."""
REQUIRED = (
    "eval_iteration",
    "eval_fits",
    "eval_samples",
    "eval_forward_mse",
    "eval_inverse_mse",
    "eval_goal_prediction",
    "it_goal",
    "it_command",
    "goal_position_mm",
    "test_position_mm",
    "spread",
)
"""The arrays every report reads of a record."""

Record = dict[str, np.ndarray]


class WrongSlotError(ValueError):
    """A record lies in the folder of another grid point, seed or sweep."""


def slot_of(run: PlannedRun) -> dict[str, Any]:
    """What ``slot.json`` holds for ``run``'s record (the point as JSON writes it)."""
    point = json.loads(json.dumps(run.point))
    return {"sweep": run.sweep, "config": run.config_name, "point": point, "seed": run.seed}


def _describe(slot: dict) -> str:
    return f"{slot.get('config')!r} seed {slot.get('seed')!r} of sweep {slot.get('sweep')!r}"


def read_summary(folder: Path, remedy: str) -> dict:
    """A record's summary.json, or an error naming it."""
    path = folder / run_files.SUMMARY
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path} cannot be read ({error}); {remedy}") from error
    if not isinstance(summary, dict):
        raise ValueError(f"{path} holds no summary (a JSON object); {remedy}")
    return summary


def check_slot(run: PlannedRun, folder: Path) -> None:
    """Refuse a record in ``folder`` that is not ``run``'s: its ``slot.json`` names another
    slot, or its config another grid point or seed."""
    moved = "it was copied or moved here; put it back in its own folder, or delete it and run the sweep again"
    slot_path = folder / SLOT
    if slot_path.is_file():
        try:
            slot = json.loads(slot_path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ValueError(
                f"{slot_path} is damaged ({error}); delete the record and run the sweep again"
            ) from error
        if not isinstance(slot, dict) or slot != slot_of(run):
            raise WrongSlotError(
                f"{slot_path} is the record of {_describe(slot if isinstance(slot, dict) else {})}, "
                f"not of its folder's {_describe(slot_of(run))}: {moved}"
            )
    config_path = folder / run_files.CONFIG
    try:
        values = recorded_values(tomllib.loads(config_path.read_text()))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ValueError(
            f"{config_path} cannot be read ({error}); delete the record and run the sweep again"
        ) from error
    planned = {**run.point, "seed": run.seed}
    differing = [
        f"{key} = {values.get(key, 'absent')!r} (its folder's: {value!r})"
        for key, value in planned.items()
        if not _same(values.get(key), value)
    ]
    if differing:
        raise WrongSlotError(f"{config_path} is the config of another run: {'; '.join(differing)}; {moved}")


def _same(recorded: Any, planned: Any) -> bool:
    """Equal as config values (a tuple and a list alike, an int and its float alike)."""
    if isinstance(planned, tuple | list) and isinstance(recorded, tuple | list):
        return len(planned) == len(recorded) and all(map(_same, recorded, planned))
    if isinstance(recorded, bool) or isinstance(planned, bool):
        return recorded is planned
    return bool(recorded == planned)


def check_arrays(record: Record, summary: dict, source: Path, remedy: str) -> None:
    """Refuse a record whose arrays cannot be what a whole run wrote: a missing array, a
    non-finite value, evaluation or iteration columns of unequal length, fewer iterations
    than summary.json counts, a goal index outside the goals; each error names ``source``."""
    missing = [key for key in REQUIRED if key not in record]
    if "eval_forward_mean_predictor_mse" not in record and "test_code" not in record:
        missing.append("test_code")
    if missing:
        raise ValueError(f"{source} has no array {missing[0]!r}; {remedy}")
    for key, values in record.items():
        if values.dtype.kind in "fc" and key not in MAY_BE_NAN and not np.isfinite(values).all():
            raise ValueError(f"{source}: {key} holds NaN or infinite values; {remedy}")
    iterations = summary.get("iterations")
    if iterations is not None and len(record["it_goal"]) != iterations:
        raise ValueError(
            f"{source}: it_goal has {len(record['it_goal'])} entries for the {iterations} iterations its "
            f"summary.json counts: the record is truncated; {remedy}"
        )
    for prefix, length_of in (("eval_", "eval_iteration"), ("it_", "it_goal")):
        length = len(record[length_of])
        for key, values in record.items():
            if key.startswith(prefix) and values.ndim and len(values) != length:
                raise ValueError(
                    f"{source}: {key} has {len(values)} entries, {length_of} {length}: the record is "
                    f"truncated; {remedy}"
                )
    goals = len(record["goal_position_mm"])
    chosen = record["it_goal"]
    if len(chosen) and not (chosen.dtype.kind in "iu" and chosen.min() >= 0 and chosen.max() < goals):
        raise ValueError(f"{source}: it_goal names goals outside the record's {goals}; {remedy}")
