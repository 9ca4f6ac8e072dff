"""The report's "Forgetting and exploration around the goals" table: per configuration, the
seeds' forgetting and their commands' concentration around the goals
(agent.learner.retention, through agent.results.run_metrics)."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from agent.results.run_metrics import block_forgetting_summary, forgetting_mm, goal_density_windows
from agent.results.table_cells import cell, mean_sd_ci


class Configuration(Protocol):
    name: str
    records: list[dict[str, np.ndarray]]


MEMORY_COLUMNS = ("eval_memory_distinct", "eval_memory_spread", "eval_memory_code_variance")


def _last_logged(record: dict[str, np.ndarray], key: str) -> float | None:
    """The last evaluation's value of ``key``; None for runs that did not log it."""
    if key not in record or not len(record[key]):
        return None
    value = float(record[key][-1])
    return value if np.isfinite(value) and value >= 0 else None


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
        "fifth (1: no concentration). The memory at the last evaluation: how many distinct samples it "
        "holds (the paper's rule keeps duplicates), how evenly they cover the workspace (entropy over "
        "its 50 mm cells, 1 = even) and the total variance of their codes. Mean ± sd [95 % CI] over the "
        "seeds that define it.",
        "",
        "| configuration | forgetting (mm) | commands around the goals, first fifth | last fifth "
        "| memory: distinct samples | memory: cover | memory: code variance |",
        "|---|---|---|---|---|---|---|",
    ]
    for result in results:
        windows = [goal_density_windows(record) for record in result.records]
        values = [
            [forgetting_mm(record) for record in result.records],
            [None if w is None else w[0] for w in windows],
            [None if w is None else w[-1] for w in windows],
            *([_last_logged(record, key) for record in result.records] for key in MEMORY_COLUMNS),
        ]
        cells = [cell(_stat(column), of=len(result.records)) for column in values]
        lines.append(f"| {result.name} | {' | '.join(cells)} |")
    return "\n".join(lines) + "\n"


def blocked_markdown(results: list[Configuration]) -> str:
    """Per configuration under a blocked goal schedule and per block, the goal error at the end
    of the block's phase and of the run, and the rise between them; nothing without one."""
    lines = []
    for result in results:
        summaries = [s for s in map(block_forgetting_summary, result.records) if s is not None]
        for block in range(len(summaries[0]["by_block"]) if summaries else 0):
            rows = [summary["by_block"][block] for summary in summaries]
            cells = [
                cell(_stat([row[key] for row in rows]), of=len(result.records))
                for key in ("error_at_phase_end", "error_at_run_end", "rise")
            ]
            lines.append(f"| {result.name} | {block + 1} | {rows[0]['phase_end']} | {' | '.join(cells)} |")
    if not lines:
        return ""
    header = [
        "",
        "## Forgetting under a blocked goal schedule",
        "",
        "Each block's mean goal error (mm) at the last evaluation of its phase and at the end of the run, "
        "and the rise between them (positive: forgotten while the later blocks were practised); the last "
        "block's phase ends with the run. Mean ± sd [95 % CI] over seeds.",
        "",
        "| configuration | block | phase ends at iteration | error at the end of its phase | error at the "
        "end of the run | rise |",
        "|---|---|---|---|---|---|",
    ]
    return "\n".join(header + lines) + "\n"
