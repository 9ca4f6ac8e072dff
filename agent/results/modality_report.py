"""The report's per-modality table: for configurations with ``modality.use`` other than gray,
each modality's final forward and inverse R², goal error, and how often it was chosen.

The report's main table follows each run's first modality (its ``eval_*`` arrays); this one
reads ``eval_modality_*`` and ``it_modality`` (agent.learner.modalities).
"""

from __future__ import annotations

import numpy as np

from agent.results.table_cells import cell, mean_sd_ci

SCORES = ("forward_r2", "inverse_r2", "goal_error_mm")


def modality_rows(results: list) -> list[dict]:
    """One row per (configuration, modality) of the configurations whose runs kept per-modality
    scores (``results``: the report's ConfigResults, with their compact records)."""
    rows = []
    for result in results:
        keys = ("it_modality", "modality_names", *(f"eval_modality_{score}" for score in SCORES))
        records = result.records
        if not all(key in record for record in records for key in keys):
            continue  # a gray-only configuration: its scores are the main table's
        for index, name in enumerate(records[0]["modality_names"]):
            row = {"config": result.name, "modality": str(name), "seeds": len(records)}
            for score in SCORES:
                row[score] = mean_sd_ci(np.array([r[f"eval_modality_{score}"][-1, index] for r in records]))
            row["chosen_share"] = mean_sd_ci(np.array([np.mean(r["it_modality"] == index) for r in records]))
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
