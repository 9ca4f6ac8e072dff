"""The report's "The paper's direct comparisons" section: each comparison the paper makes, made
wherever the sweep has its axis.

:data:`QUESTIONS`: a bigger memory against a smaller one (mem 20 against mem 10, at every other
setting); p_em 0.01 against 0.1 over the first and the last 1000 iterations (the paper's
plasticity against stability) on both models; p_em 0.1 against 0.01 on the memory's
duplicates and code variance; and, under a blocked goal schedule, memory against none on
forgetting. Each configuration is paired over the seeds it shares with the configuration equal
to it but for the question's key (agent.results.comparisons, as the report's comparison table
does), with Benjamini-Hochberg q values within each question, a TOST p within the metric's
margin, and the verdict and seeds for power of the curiosity section (better or worse at q <
0.05; "as good" only where TOST says so; else inconclusive).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from agent.learner.config import GoalsConfig
from agent.results.comparisons import add_family_q, compare, matching_configuration
from agent.results.curiosity_section import Configuration as CuriosityConfiguration
from agent.results.curiosity_section import metric_values, plan_and_verdict
from agent.results.table_cells import cell, difference_cell, mean_sd_ci, number, tost_cell

ALPHA = 0.05
R2_MARGIN = 0.05  # the comparison table's margin for R² (agent.results.report.MARGINS)
MM_MARGIN = 10.0  # and for a goal error in mm
SHARE_MARGIN = 0.05


@dataclass(frozen=True)
class Question:
    """A comparison of the paper: configurations with ``key`` = ``mine`` (any value but
    ``versus`` where None) against those with ``versus``, on ``metrics`` (name -> TOST margin,
    None for no equivalence test)."""

    name: str
    key: str
    mine: object
    versus: object
    metrics: dict[str, float | None]
    blocked_only: bool = False
    """Only configurations whose goals.schedule is blocked."""


QUESTIONS = (
    Question(
        "a bigger memory: mem 20 against mem 10",
        "memory.mem_size",
        20,
        10,
        {"late_forward_r2": R2_MARGIN, "late_inverse_r2": R2_MARGIN, "learnable_goal_error_mm": MM_MARGIN},
    ),
    Question(
        "plasticity against stability: p_em 0.01 against 0.1, early and late",
        "memory.p_em",
        0.01,
        0.1,
        {
            name: R2_MARGIN
            for name in ("early_forward_r2", "late_forward_r2", "early_inverse_r2", "late_inverse_r2")
        },
    ),
    Question(
        "duplicates: p_em 0.1 against 0.01",
        "memory.p_em",
        0.1,
        0.01,
        {"memory_duplicate_share": SHARE_MARGIN, "memory_code_variance": None},
    ),
    Question(
        "forgetting under a blocked schedule: memory against none",
        "memory.mem_size",
        None,
        0,
        {"block_forgetting_mm": MM_MARGIN, "forgetting_mm": MM_MARGIN},
        blocked_only=True,
    ),
)


class _RunConfig(Protocol):
    @property
    def goals(self) -> GoalsConfig: ...


class Configuration(CuriosityConfiguration, Protocol):
    """The curiosity section's configuration with its run config (the report's ConfigResult)."""

    @property
    def config(self) -> _RunConfig: ...


def _asks(question: Question, result: Configuration) -> bool:
    """Whether ``result`` is one of the configurations ``question`` compares with its reference."""
    value = result.point.get(question.key, question.versus)
    if value == question.versus or (question.mine is not None and value != question.mine):
        return False
    return not question.blocked_only or result.config.goals.schedule != "free"


def _stat(values: dict[int, float | None]) -> dict | None:
    defined = [value for value in values.values() if value is not None]
    return mean_sd_ci(np.array(defined)) if defined else None


def claims_rows(results: list[Configuration]) -> list[dict]:
    """One row per question, configuration and metric where the sweep has the configuration's
    reference and a seed of either defines the metric: both sides' mean ± sd, the paired
    comparison, q within the question, TOST p, verdict and seeds for power."""
    rows = []
    for question in QUESTIONS:
        for result in results:
            reference = matching_configuration(result, question.key, question.versus, results)
            if reference is None or not _asks(question, result):
                continue
            condition = ", ".join(f"{k} = {v}" for k, v in result.point.items() if k != question.key)
            for name, margin in question.metrics.items():
                mine, theirs = metric_values(result, name), metric_values(reference, name)
                if _stat(mine) is None and _stat(theirs) is None:
                    continue
                rows.append(
                    {
                        "family": question.name,
                        "condition": condition or "all runs",
                        "config": result.name,
                        "versus": reference.name,
                        "metric": name,
                        "mine": _stat(mine),
                        "theirs": _stat(theirs),
                    }
                    | compare(mine, theirs, margin)
                )
    add_family_q(rows)
    for row in rows:
        plan_and_verdict(row, rows, ALPHA)
    return rows


def claims_markdown(rows: list[dict]) -> str:
    """The section as markdown, one table per question; nothing where the sweep has no axis of one."""
    if not rows:
        return ""
    lines = [
        "",
        "## The paper's direct comparisons",
        "",
        "Each configuration against the one equal to it but for the question's setting, paired over "
        'shared seeds; q: Benjamini-Hochberg within the question; verdict at 0.05 ("as good" only '
        "where the TOST within the margin says so). Early and late: the first and the last 1000 "
        "iterations (a fifth of a shorter run); R² on the learnable test images, 1 - MSE over the "
        "mean predictor's MSE.",
    ]
    for question in dict.fromkeys(row["family"] for row in rows):
        lines += [
            "",
            f"### {question}",
            "",
            "| condition | configuration | versus | metric | configuration: mean ± sd | versus: mean ± sd "
            "| test | difference [95 % CI] | p | q | TOST p (± margin) | verdict | seeds for 80 % power |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {r['condition']} | {r['config']} | {r['versus']} | {r['metric']} | {cell(r['mine'])} "
            f"| {cell(r['theirs'])} | {r['test']} | {difference_cell(r)} | {number(r['p'])} "
            f"| {number(r['q'])} | {tost_cell(r)} | {r['verdict']} "
            f"| {'–' if r['seeds_for_power'] is None else r['seeds_for_power']} |"
            for r in rows
            if r["family"] == question
        ]
    return "\n".join(lines) + "\n"
