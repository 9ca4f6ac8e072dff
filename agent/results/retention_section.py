"""The report's "Forgetting and exploration around the goals" table: per configuration, the
seeds' forgetting and their commands' concentration around the goals
(agent.learner.retention, through agent.results.run_metrics)."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from agent.results.run_metrics import forgetting_mm, goal_density_windows
from agent.results.table_cells import cell, mean_sd_ci


class Configuration(Protocol):
    name: str
    records: list[dict[str, np.ndarray]]


def _stat(values: list[float | None]) -> dict | None:
    defined = np.array([value for value in values if value is not None])
    return mean_sd_ci(defined) if len(defined) else None


def retention_markdown(results: list[Configuration]) -> str:
    """The table, one row per configuration."""
    lines = [
        "",
        "## Forgetting and exploration around the goals",
        "",
        "Forgetting: the change of a goal's error (mm) from the first evaluation after it was last "
        "chosen, 100 or more iterations later, while other goals were chosen (positive: forgotten, "
        "negative: it got easier unpractised). Around the goals: the share of commands within 50 mm "
        "of a learnable goal over the share a uniform command gives, over the run's first and last "
        "fifth (1: no concentration). Mean ± sd [95 % CI] over the seeds that define it.",
        "",
        "| configuration | forgetting (mm) | commands around the goals, first fifth | last fifth |",
        "|---|---|---|---|",
    ]
    for result in results:
        windows = [goal_density_windows(record) for record in result.records]
        values = [
            [forgetting_mm(record) for record in result.records],
            [None if w is None else w[0] for w in windows],
            [None if w is None else w[-1] for w in windows],
        ]
        cells = [cell(_stat(column), of=len(result.records)) for column in values]
        lines.append(f"| {result.name} | {' | '.join(cells)} |")
    return "\n".join(lines) + "\n"
