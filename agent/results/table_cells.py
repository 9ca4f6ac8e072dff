"""Numbers as the report's tables show them: mean ± sd with a 95 % interval of the mean."""

from __future__ import annotations

import numpy as np

from agent.results.stats import mean_interval


def mean_sd_ci(values: np.ndarray) -> dict:
    """Mean, sd (ddof 1; 0 for one value), the 95 % interval of the mean (t below 10 values,
    BCa bootstrap from 10 up: agent.results.stats.mean_interval) and ``n``, the values' count."""
    sd = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
    return {"mean": float(np.mean(values)), "sd": sd, "ci95": mean_interval(values), "n": len(values)}


def number(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}g}"


def interval(ci: tuple[float, float] | None, digits: int = 3) -> str:
    return "–" if ci is None else f"[{ci[0]:.{digits}g}, {ci[1]:.{digits}g}]"


def cell(stat: dict | None, digits: int = 3, of: int | None = None) -> str:
    """``mean ± sd [low, high]``, or a dash for no value; ``(n of N seeds)`` after it where
    the stat averages fewer than ``of`` seeds."""
    if stat is None:
        return "–"
    text = f"{stat['mean']:.{digits}g} ± {stat['sd']:.2g} {interval(stat['ci95'], digits)}"
    return text if of is None or stat["n"] >= of else f"{text} ({stat['n']} of {of} seeds)"


def difference_cell(test: dict) -> str:
    """``difference [low, high]`` of a comparison row (agent.results.comparisons.compare)."""
    return f"{number(test['difference'])} {interval(test['difference_ci95'])}"


def tost_cell(test: dict) -> str:
    """``TOST p (± margin)`` of a comparison row, or a dash where no margin was declared."""
    return "–" if test["margin"] is None else f"{number(test['tost_p'])} (± {test['margin']:g})"
