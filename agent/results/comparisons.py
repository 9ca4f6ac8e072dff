"""One comparison of two configurations on a per-run number, as the report's tables give it:
paired over the seeds both have, Welch's test where they share fewer than two; the difference
with its interval, p, the TOST equivalence p within a declared margin, and Benjamini-Hochberg
q values within each named family."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, TypeVar

import numpy as np

from agent.results.stats import (
    benjamini_hochberg_by_family,
    interval_method,
    mean_interval,
    paired_p,
    tost_p,
    welch_interval,
    welch_p,
)


def compare(mine: dict[int, float | None], theirs: dict[int, float | None], margin: float | None) -> dict:
    """``mine`` against ``theirs`` (seed -> value; None values are left out): ``test`` (which
    test and on how many seeds), ``difference`` (mean of mine - theirs) with its 95 %
    ``difference_ci95``, ``p``, ``margin``, ``tost_p`` and ``sd_difference`` (paired only)."""
    mine = {seed: value for seed, value in mine.items() if value is not None}
    theirs = {seed: value for seed, value in theirs.items() if value is not None}
    shared = sorted(set(mine) & set(theirs))
    paired = len(shared) >= 2
    if paired:
        a = np.array([mine[seed] for seed in shared])
        b = np.array([theirs[seed] for seed in shared])
        differences = a - b
        row = {
            "test": f"paired t, {len(shared)} seeds, {interval_method(len(shared))} interval",
            "difference": float(differences.mean()),
            "difference_ci95": mean_interval(differences),
            "p": paired_p(a, b),
            "sd_difference": float(differences.std(ddof=1)),
        }
    else:
        a, b = np.array(list(mine.values())), np.array(list(theirs.values()))
        row = {
            "test": f"Welch, {len(a)} and {len(b)} seeds ({_shared_words(len(shared))})",
            "difference": float(a.mean() - b.mean()) if len(a) and len(b) else None,
            "difference_ci95": welch_interval(a, b),
            "p": welch_p(a, b),
            "sd_difference": None,
        }
    row["margin"] = margin
    row["tost_p"] = None if margin is None else tost_p(a, b, margin, paired)
    return row


def _shared_words(count: int) -> str:
    return "no shared seeds" if count == 0 else "1 shared seed: too few to pair"


def add_family_q(rows: list[dict]) -> None:
    """Set each row's ``q``: Benjamini-Hochberg over the rows of its ``family``."""
    q = benjamini_hochberg_by_family([row["p"] for row in rows], [row["family"] for row in rows])
    for row, value in zip(rows, q, strict=True):
        row["q"] = value


class _Point(Protocol):
    @property
    def point(self) -> dict: ...


Configuration = TypeVar("Configuration", bound=_Point)


def matching_configuration(
    result: Configuration, key: str, value: object, results: Sequence[Configuration]
) -> Configuration | None:
    """The configuration of ``results`` equal to ``result`` but for the grid key ``key`` =
    ``value``, if the sweep has it (None where ``result`` already has that value)."""
    if key not in result.point or result.point[key] == value:
        return None
    if key == "memory.p_em" and result.point.get("memory.mem_size") == 0:
        return None  # p_em is unused without memory: those runs are the same runs
    for other in results:
        if other.point[key] == value and all(
            other.point[k] == v for k, v in result.point.items() if k != key
        ):
            return other
    return None
