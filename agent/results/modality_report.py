"""The report's per-modality table: for configurations with ``modality.use`` other than gray,
each modality's final forward and inverse R², goal error, and how often it was chosen.

The report's main table follows each run's first modality (its ``eval_*`` arrays); this one
reads ``eval_modality_*`` and ``it_modality`` (agent.learner.modalities).
"""

from __future__ import annotations

import numpy as np

from agent.checkpoint import load_npz
from agent.results.table_cells import cell, mean_sd_ci
from agent.runs import run_files

SCORES = ("forward_r2", "inverse_r2", "goal_error_mm")


def modality_rows(results: list) -> list[dict]:
    """One row per (configuration, modality) of the configurations whose runs kept per-modality
    scores (``results``: the report's ConfigResults)."""
    rows = []
    for result in results:
        remedy = "resume or rerun that run"
        keys = ("it_modality", *(f"eval_modality_{score}" for score in SCORES))
        metrics = [load_npz(run_dir / run_files.METRICS, remedy, (), keys) for run_dir in result.run_dirs]
        if any(len(m) < len(keys) for m in metrics):
            continue  # a gray-only configuration: its scores are the main table's
        names = load_npz(result.run_dirs[0] / run_files.SETUP, remedy, ("modality_names",))["modality_names"]
        for index, name in enumerate(names):
            row = {"config": result.name, "modality": str(name), "seeds": len(metrics)}
            for score in SCORES:
                row[score] = mean_sd_ci(np.array([m[f"eval_modality_{score}"][-1, index] for m in metrics]))
            row["chosen_share"] = mean_sd_ci(np.array([np.mean(m["it_modality"] == index) for m in metrics]))
            rows.append(row)
    return rows


def modality_markdown(rows: list[dict]) -> str:
    """The table as markdown (empty without rows)."""
    if not rows:
        return ""
    lines = [
        "",
        "| config | modality | seeds | final forward R² | final inverse R² | final goal error (mm) "
        "| share of iterations choosing it |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['config']} | {row['modality']} | {row['seeds']} | {cell(row['forward_r2'], 2)} "
            f"| {cell(row['inverse_r2'], 2)} | {cell(row['goal_error_mm'], 3)} "
            f"| {cell(row['chosen_share'], 2)} |"
        )
    return "\n".join(lines) + "\n"
