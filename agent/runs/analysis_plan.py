"""A sweep's pre-registered analysis: the ``[analysis]`` table of a sweep file.

Written down before the runs, so the report tests what was planned::

    [analysis]
    primary = ["off_learnable_goal_share", "learnable_goal_error_mm", "learnable_inverse_r2"]
    secondary = ["travel_mm"]
    arms = ["interest.mode", "interest.lp_rule"]        # grid keys whose values make the arms
    reference = { "interest.mode" = "lp", "interest.lp_rule" = "paper" }      # the LP arm
    baseline = { "interest.mode" = "random-goal", "interest.lp_rule" = "paper" }  # optional
    alpha = 0.05
    [analysis.margins]                                  # TOST margin of each metric
    off_learnable_goal_share = 0.05
    [analysis.families]                                 # BH family of a grid key (default:
    "world.dose" = "options"                            # memory.*, interest.*, else options)

The grid keys that are not arms are the conditions: at every combination of their values,
each arm is compared with the reference arm and each arm but those two with the baseline. The
arm keys may come from a grid entry of tables (``arm = [{...}, ...]``). The metric names are
:data:`METRICS`; agent.results computes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

METRICS = {
    "off_learnable_goal_share": "share of goal choices on goals with goal_class != 0",
    "late_off_learnable_goal_share": "share of goal choices on goals with goal_class != 0, second half",
    "learnable_goal_error_mm": "goal error on learnable goals, mean over the last 20 % of evaluations",
    "learnable_goal_error_median_mm": "median over learnable goals of their error, last 20 % of evaluations",
    "learnable_goal_failure_share": "share of learnable goals missed by > 50 mm, last 20 % of evaluations",
    "learnable_forward_r2": (
        "forward R² on the learnable test images against their own variance, last 20 % of evaluations"
    ),
    "learnable_inverse_r2": (
        "inverse R² on the learnable test images against their own variance, last 20 % of evaluations"
    ),
    "learnable_forward_common_r2": (
        "forward R² on the learnable test images against the whole test set's variance (one per seed)"
    ),
    "learnable_inverse_common_r2": (
        "inverse R² on the learnable test images against the whole test set's variance (one per seed)"
    ),
    "travel_mm": "mean length of a move between consecutive commands",
    "same_goal_share": "share of iterations on the same goal as the one before",
    "recovery_iterations": "iterations after each change of the bed until the changed goals' error is back",
    "recovery_beyond_noise_iterations": (
        "iterations until the changed goals' error is back in its noise band, where a change raised it"
    ),
    "changed_goal_share": "share of goal choices, from the bed's first change on, on goals it changed",
    "forgetting_mm": "a goal's error change since its last practice, 100 or more iterations later",
    "goal_density_late": "commands within 50 mm of a learnable goal over the uniform share, last fifth",
    "block_forgetting_mm": "blocked schedule: a block's goal error rise from its phase's end to the run's",
    "early_forward_r2": "forward R², learnable test images, first 1000 iterations (first fifth if shorter)",
    "late_forward_r2": "forward R², learnable test images, last 1000 iterations (last fifth if shorter)",
    "early_inverse_r2": "inverse R², learnable test images, first 1000 iterations (first fifth if shorter)",
    "late_inverse_r2": "inverse R², learnable test images, last 1000 iterations (last fifth if shorter)",
    "memory_duplicate_share": "share of the memory's samples repeating another's position, last evaluation",
    "memory_code_variance": "total variance of the memory's codes at the last evaluation",
}
"""The metrics an analysis can name, with what each measures."""

MAX_MARGIN_MM = 1000.0
"""The largest margin of a metric in mm: more than the gantry's 750 mm workspace, so a
difference within it would say nothing."""


def margin_ceiling(metric: str) -> float:
    """The largest equivalence margin that means something for ``metric``: 1 for a share or an
    R² (``*_share``, ``*_r2``), :data:`MAX_MARGIN_MM` for a length (``*_mm``), else unbounded."""
    if metric.endswith(("_share", "_r2")):
        return 1.0
    return MAX_MARGIN_MM if metric.endswith("_mm") else math.inf


def check_margin(metric: str, margin: object, label: str) -> float:
    """``margin`` as a float if it is a finite number in (0, :func:`margin_ceiling`], else a
    ValueError that starts with ``label`` (the key or option that gave it)."""
    if (
        isinstance(margin, bool)
        or not isinstance(margin, float | int)
        or not math.isfinite(margin)
        or margin <= 0
    ):
        raise ValueError(f"{label} = {margin!r}: give a finite margin > 0 in the metric's units")
    ceiling = margin_ceiling(metric)
    if margin > ceiling:
        what = "a length in mm" if ceiling == MAX_MARGIN_MM else "a share or an R²"
        raise ValueError(
            f"{label} = {margin:g}: {metric} is {what}, so a margin above {ceiling:g} calls any two arms "
            "equivalent; give a margin of at most that (e.g. 0.05 for a share or an R², 10 for mm)"
        )
    return float(margin)


ANALYSIS_KEYS = {"primary", "secondary", "arms", "reference", "baseline", "alpha", "margins", "families"}
DEFAULT_ALPHA = 0.05


@dataclass(frozen=True)
class AnalysisPlan:
    """The checked ``[analysis]`` table (see the module docstring)."""

    primary: tuple[str, ...]
    arms: tuple[str, ...]
    reference: dict[str, Any]
    margins: dict[str, float]
    secondary: tuple[str, ...] = ()
    baseline: dict[str, Any] | None = None
    alpha: float = DEFAULT_ALPHA
    families: dict[str, str] = field(default_factory=dict)

    def to_json(self) -> dict:
        return {
            "primary": list(self.primary),
            "secondary": list(self.secondary),
            "arms": list(self.arms),
            "reference": self.reference,
            "baseline": self.baseline,
            "alpha": self.alpha,
            "margins": self.margins,
            "families": self.families,
        }

    @classmethod
    def from_json(cls, record: object, grid: dict[str, tuple[Any, ...]]) -> AnalysisPlan:
        """The plan :meth:`to_json` wrote, checked as :func:`parse_analysis` checks a sweep file's."""
        if isinstance(record, dict) and record.get("baseline", "") is None:
            record = {key: value for key, value in record.items() if key != "baseline"}
        return parse_analysis(record, grid)


def family_of(key: str, families: dict[str, str]) -> str:
    """The Benjamini-Hochberg family of a grid key: the analysis's name for it, else
    ``memory`` for memory.* keys, ``interest`` for interest.* keys and ``options`` for the rest."""
    if key in families:
        return families[key]
    prefix = key.split(".", 1)[0]
    return prefix if prefix in ("memory", "interest") else "options"


def parse_analysis(table: object, grid: dict[str, tuple[Any, ...]]) -> AnalysisPlan:
    """Check an ``[analysis]`` table against ``grid``, the values each dotted key takes over the
    sweep's grid (agent.runs.sweep.key_values: an arm table's keys are grid keys here); a
    ValueError names the bad key (``analysis.KEY``) and what it must be."""
    if not isinstance(table, dict):
        raise ValueError("analysis must be a table ([analysis])")
    unknown = set(table) - ANALYSIS_KEYS
    if unknown:
        raise ValueError(
            f"unknown key(s) {', '.join(f'analysis.{k}' for k in sorted(unknown))}; "
            f"[analysis] has {', '.join(sorted(ANALYSIS_KEYS))}"
        )
    for required in ("primary", "arms", "reference", "margins"):
        if required not in table:
            raise ValueError(f"analysis.{required} is missing; the [analysis] table needs it")
    primary = _metric_list(table, "primary", required=True)
    secondary = _metric_list(table, "secondary", required=False)
    arms = table["arms"]
    if not (isinstance(arms, list) and arms and all(isinstance(a, str) for a in arms)):
        raise ValueError("analysis.arms must be a non-empty list of grid keys")
    for arm in arms:
        if arm not in grid:
            raise ValueError(f"analysis.arms: {arm!r} is not a grid key ({', '.join(grid)})")
    reference = _arm(table, "reference", arms, grid)
    baseline = _arm(table, "baseline", arms, grid) if "baseline" in table else None
    alpha = table.get("alpha", DEFAULT_ALPHA)
    if not (isinstance(alpha, float | int) and not isinstance(alpha, bool) and 0 < alpha < 1):  # NaN too
        raise ValueError(f"analysis.alpha = {alpha!r}: give a level between 0 and 1, e.g. 0.05")
    margins = _margins(table["margins"], primary, secondary)
    families = table.get("families", {})
    if not isinstance(families, dict):
        raise ValueError("analysis.families must be a table of grid key -> family name")
    for key, name in families.items():
        if key not in grid:
            raise ValueError(f"analysis.families.{key}: not a grid key ({', '.join(grid)})")
        if not (isinstance(name, str) and name):
            raise ValueError(f"analysis.families.{key} = {name!r}: give a family name, e.g. 'options'")
    return AnalysisPlan(
        primary, tuple(arms), reference, margins, secondary, baseline, float(alpha), dict(families)
    )


def _metric_list(table: dict, key: str, required: bool) -> tuple[str, ...]:
    names = table.get(key, [])
    if not isinstance(names, list) or (required and not names) or len(set(map(str, names))) != len(names):
        raise ValueError(
            f"analysis.{key} must be a{' non-empty' if required else ''} list of distinct metrics"
        )
    for name in names:
        if name not in METRICS:
            raise ValueError(f"analysis.{key}: unknown metric {name!r}; the metrics are {', '.join(METRICS)}")
    return tuple(names)


def _arm(table: dict, key: str, arms: list[str], grid: dict[str, tuple[Any, ...]]) -> dict[str, Any]:
    arm = table[key]
    if not isinstance(arm, dict) or set(arm) != set(arms):
        raise ValueError(f"analysis.{key} must give a value for each arm key ({', '.join(arms)})")
    for name, value in arm.items():
        if value not in grid[name]:
            raise ValueError(f"analysis.{key}: {name} = {value!r} is not in grid.{name} {list(grid[name])}")
    return {name: arm[name] for name in arms}  # in the arms' order, as the report labels arms


def _margins(margins: object, primary: tuple[str, ...], secondary: tuple[str, ...]) -> dict[str, float]:
    if not isinstance(margins, dict):
        raise ValueError("analysis.margins must be a table of metric -> equivalence margin")
    for name, margin in margins.items():
        if name not in primary + secondary:
            raise ValueError(f"analysis.margins.{name}: not a primary or secondary metric of this analysis")
        check_margin(name, margin, f"analysis.margins.{name}")
    missing = [name for name in primary if name not in margins]
    if missing:
        raise ValueError(
            f"analysis.margins lacks {', '.join(missing)}: "
            "declare the equivalence margin of every primary metric"
        )
    return {name: float(margin) for name, margin in margins.items()}
