"""Numbers as the report's tables show them: mean ± sd with a 95 % interval of the mean."""

from __future__ import annotations

import numpy as np

from agent.results.stats import mean_interval


def mean_sd_ci(values: np.ndarray) -> dict:
    """Mean, sd (ddof 1; 0 for one value) and the 95 % interval of the mean (t below 10
    values, BCa bootstrap from 10 up: agent.results.stats.mean_interval)."""
    sd = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
    return {"mean": float(np.mean(values)), "sd": sd, "ci95": mean_interval(values)}


def number(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}g}"


def interval(ci: tuple[float, float] | None, digits: int = 3) -> str:
    return "–" if ci is None else f"[{ci[0]:.{digits}g}, {ci[1]:.{digits}g}]"


def cell(stat: dict | None, digits: int = 3) -> str:
    """``mean ± sd [low, high]``, or a dash for no value."""
    if stat is None:
        return "–"
    return f"{stat['mean']:.{digits}g} ± {stat['sd']:.2g} {interval(stat['ci95'], digits)}"


def difference_cell(test: dict) -> str:
    """``difference [low, high]`` of a comparison row (agent.results.comparisons.compare)."""
    return f"{number(test['difference'])} {interval(test['difference_ci95'])}"


def tost_cell(test: dict) -> str:
    """``TOST p (± margin)`` of a comparison row, or a dash where no margin was declared."""
    return "–" if test["margin"] is None else f"{number(test['tost_p'])} (± {test['margin']:g})"
