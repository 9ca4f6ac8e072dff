"""The report's "When curiosity helps" section, for a sweep with a pre-registered analysis
(the sweep file's ``[analysis]`` table, agent.runs.analysis_plan).

Each grid point is an arm (its values of the analysis's arm keys, e.g. ``interest.mode`` x
``interest.lp_rule``) under a condition (its values of the other grid keys, e.g.
``world.distractor``). Per condition and arm: the primary and secondary metrics
(agent.results.run_metrics) with their 95 % intervals over seeds. Per condition, each arm
against the reference arm and, those two aside, against the baseline arm: the paired
comparison of every metric (agent.results.comparisons), its Benjamini-Hochberg q within the
family of the question (the arm keys' family, primary and secondary metrics apart), the TOST
p within the declared margin, a verdict at the analysis's alpha, and the seeds a paired test
would need for 80 % power against a difference of one margin, from the measured sd of the
paired differences, at the Bonferroni level alpha / m of the family's m tests (conservative
for BH).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from agent.results.comparisons import add_family_q, compare
from agent.results.label_check import RATIO, label_rows, outcome_mode
from agent.results.recovery import NOISE_EVALUATIONS, NOISE_SDS, recovery_times_beyond_noise
from agent.results.run_metrics import RUN_METRICS, bed_changed, random_changed_goal_share, random_goal_share
from agent.results.stats import planning_alpha, seeds_for_power
from agent.results.table_cells import cell, difference_cell, mean_sd_ci, number, tost_cell
from agent.runs.analysis_plan import METRICS, AnalysisPlan, family_of


class Configuration(Protocol):
    """What the section reads of a configuration's results (the report's ConfigResult)."""

    name: str
    point: dict
    seeds: list[int]
    records: list[dict[str, np.ndarray]]
    summaries: list[dict]


def _label(values: dict[str, Any]) -> str:
    return ", ".join(f"{key} = {value}" for key, value in values.items()) or "all runs"


def metric_values(result: Configuration, name: str) -> dict[int, float | None]:
    """Seed -> the run metric ``name`` (agent.results.run_metrics.RUN_METRICS) of each run."""
    compute = RUN_METRICS[name].compute
    return {seed: compute(record) for seed, record in zip(result.seeds, result.records, strict=True)}


def _mean_defined(values: list[float | None]) -> float | None:
    defined = [value for value in values if value is not None]
    return float(np.mean(defined)) if defined else None


DIAGNOSTICS = ("choice_share", "lp_positive", "mean_lp", "change_snr")


def _mean_diagnostics(summaries: list[dict]) -> dict | None:
    """The seeds' mean of each interest diagnostic (agent.learner.interest_diagnostics) per
    goal class, over the seeds that define it; None for runs that predate them."""
    found = [summary["interest_diagnostics"] for summary in summaries if "interest_diagnostics" in summary]
    if not found:
        return None
    classes = dict.fromkeys(kind for diagnostics in found for kind in diagnostics["by_class"])
    return {
        "seeds": len(found),
        "by_class": {
            kind: {
                name: _mean_defined([d["by_class"].get(kind, {}).get(name) for d in found])
                for name in DIAGNOSTICS
            }
            for kind in classes
        },
        "uniform_fallback_share": _mean_defined([d["uniform_fallback_share"] for d in found]),
    }


def _changes_beyond_noise(records: list[dict[str, np.ndarray]]) -> tuple[int, int] | None:
    """(changes of the bed that raised the changed goals' error beyond its noise, changes), over
    the seeds (agent.results.recovery.recovery_beyond_noise); None without growth."""
    changes = [rose for r in records if bed_changed(r) for rose, _ in recovery_times_beyond_noise(r, r)]
    return (sum(changes), len(changes)) if changes else None


def curiosity_rows(
    results: list[Configuration],
    analysis: AnalysisPlan,
    exploratory: Mapping[str, float | None] | None = None,
) -> dict:
    """The section's numbers: ``arms`` (one row per condition and arm), ``tests`` (one row per
    condition, arm, compared arm and metric) and the plan they follow. ``exploratory``: metrics
    named after the runs (agent.runs.analysis_plan.METRICS) with their TOST margins (None: no
    equivalence test), tested in a family of their own wherever a run of the condition defines
    them; the planned families are left as they are."""
    planned = (*analysis.primary, *analysis.secondary)
    added = {name: margin for name, margin in (exploratory or {}).items() if name not in planned}
    margins = analysis.margins | added
    metrics = (*planned, *added)
    arm_family = " + ".join(dict.fromkeys(family_of(key, analysis.families) for key in analysis.arms))
    by_condition: dict[str, dict[str, Configuration]] = {}
    for result in results:
        condition = _label({k: v for k, v in result.point.items() if k not in analysis.arms})
        by_condition.setdefault(condition, {})[_label({k: result.point[k] for k in analysis.arms})] = result
    reference = _label(analysis.reference)
    baseline = None if analysis.baseline is None else _label(analysis.baseline)
    arm_rows, tests, labels = [], [], {}
    for condition, arms in by_condition.items():
        judge = outcome_mode([result.point.get("interest.mode", "lp") for result in arms.values()])
        if judge is not None:
            result = next(r for r in arms.values() if r.point.get("interest.mode") == judge)
            labels[condition] = {"mode": judge, "seeds": label_rows(result.seeds, result.records)}
        values = {label: {m: metric_values(result, m) for m in metrics} for label, result in arms.items()}
        for label, result in arms.items():
            row: dict[str, Any] = {"condition": condition, "arm": label, "seeds": len(result.seeds)}
            for name in metrics:
                defined = [v for v in values[label][name].values() if v is not None]
                row[name] = mean_sd_ci(np.array(defined)) if defined else None
            row["random_goal_share"] = float(np.mean([random_goal_share(r) for r in result.records]))
            row["interest"] = _mean_diagnostics(result.summaries)
            row["changes_beyond_noise"] = _changes_beyond_noise(result.records)
            row["random_changed_goal_share"] = _mean_defined(
                [random_changed_goal_share(r) for r in result.records]
            )
            arm_rows.append(row)
        # the questions: every arm against the reference, and every other arm against the baseline
        pairs = [(label, reference) for label in arms if label != reference]
        pairs += [
            (label, baseline) for label in arms if baseline is not None and label not in (reference, baseline)
        ]
        for label, other in pairs:
            if label not in arms or other not in arms:
                continue
            for name in metrics:
                tier = (
                    "primary"
                    if name in analysis.primary
                    else "secondary"
                    if name in planned
                    else "exploratory"
                )
                if tier == "exploratory" and not any(
                    value is not None for arm in (label, other) for value in values[arm][name].values()
                ):
                    continue
                tests.append(
                    {"condition": condition, "arm": label, "versus": other, "metric": name}
                    | {"family": f"{arm_family}, {tier}"}
                    | compare(values[label][name], values[other][name], margins.get(name))
                )
    add_family_q(tests)
    for test in tests:
        plan_and_verdict(test, tests, analysis.alpha)
    return {
        "plan": analysis.to_json(),
        "exploratory": list(added),
        "arms": arm_rows,
        "tests": tests,
        "labels": labels,
    }


def plan_and_verdict(test: dict, tests: list[dict], alpha: float) -> None:
    """The seed count for 80 % power against one margin, and the verdict at ``alpha``."""
    family_size = sum(t["family"] == test["family"] for t in tests)
    if test["margin"] is not None and test["sd_difference"] is not None:
        test["seeds_for_power"] = seeds_for_power(
            test["sd_difference"], test["margin"], planning_alpha(alpha, family_size)
        ).seeds
    else:
        test["seeds_for_power"] = None
    test["planning_alpha"] = planning_alpha(alpha, family_size)
    better_if_higher = RUN_METRICS[test["metric"]].higher_is_better
    if test["q"] is not None and test["q"] < alpha:
        test["verdict"] = "better" if (test["difference"] > 0) == better_if_higher else "worse"
    elif test["tost_p"] is not None and test["tost_p"] < alpha:
        test["verdict"] = f"as good (within ± {test['margin']:g})"
    else:
        test["verdict"] = "inconclusive"


def _changed_chance(arms: list[dict]) -> str:
    chance = _mean_defined([row["random_changed_goal_share"] for row in arms])
    return "" if chance is None else f" and {chance:.3g} on the goals the bed's changes altered"


def _changes_line(arms: list[dict]) -> list[str]:
    """Per arm, how many of the bed's changes raised the changed goals' error beyond its noise."""
    risen = [(row["arm"], row["changes_beyond_noise"]) for row in arms if row.get("changes_beyond_noise")]
    if not risen:
        return []
    counts = "; ".join(f"{arm}: {k} of {n}" for arm, (k, n) in risen)
    return [
        "",
        f"Changes of the bed that raised the changed goals' error beyond its noise (the mean + {NOISE_SDS:g} "
        f"sd of the {NOISE_EVALUATIONS} evaluations before; recovery_beyond_noise_iterations counts only "
        f"these): {counts}.",
    ]


def _diagnostics_table(arms: list[dict]) -> list[str]:
    """The interest signal of each arm per goal class (seeds' means), for runs that log it."""
    logged = [row for row in arms if row.get("interest")]
    if not logged:
        return []
    lines = [
        "",
        "Interest signal (means over seeds; agent.learner.interest_diagnostics): the share of choices "
        "on the class's goals, P(LP > 0), the mean LP, the rule's change over its standard error "
        "(SNR), and the share of choices drawn uniformly because no LP could choose.",
        "",
        "| arm | goal class | choices | P(LP > 0) | mean LP | change SNR | uniform fallbacks |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in logged:
        interest = row["interest"]
        for kind, values in interest["by_class"].items():
            lines.append(
                f"| {row['arm']} | {kind} | "
                + " | ".join(number(values[name]) for name in DIAGNOSTICS)
                + f" | {number(interest['uniform_fallback_share'])} |"
            )
    return lines


def _labels_table(labels: dict | None) -> list[str]:
    """Per seed, whether the goals labelled not learnable are so in the outcome arm's runs."""
    if labels is None or not any(row["k"] for row in labels["seeds"]):
        return []
    rows = labels["seeds"]
    lines = [
        "",
        f"Labels by outcome (agent.results.label_check), from the {labels['mode']} arm's final goal "
        f"errors: the labels hold in a seed where every goal labelled not learnable is missed by at least "
        f"{RATIO:g} times the learnable goals' median; they hold in {sum(r['holds'] for r in rows)} of "
        f"{len(rows)} seeds.",
        "",
        "| seed | k | learnable median (mm) | labelled: smallest (mm) | labelled: median (mm) "
        "| smallest ratio | holds |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['seed']} | {r['k']} | {number(r['learnable_median_mm'])} | {number(r['labelled_min_mm'])} "
        f"| {number(r['labelled_median_mm'])} | {number(r['min_ratio'])} | {'yes' if r['holds'] else 'no'} |"
        for r in rows
    ]
    return lines


def curiosity_markdown(section: dict) -> str:
    """The section as markdown: the plan, then per condition the arms' metrics and the tests."""
    plan = section["plan"]
    metrics = [*plan["primary"], *plan["secondary"], *section["exploratory"]]
    lines = [
        "",
        "## When curiosity helps",
        "",
        f"Pre-registered in the sweep file's [analysis]: arms {', '.join(plan['arms'])}; reference "
        f"{_label(plan['reference'])}"
        + (f"; baseline {_label(plan['baseline'])}" if plan["baseline"] else "")
        + f"; alpha {plan['alpha']:g}; primary {', '.join(plan['primary'])}"
        + (f"; secondary {', '.join(plan['secondary'])}" if plan["secondary"] else "")
        + "; TOST margins "
        + ", ".join(f"{name} ± {margin:g}" for name, margin in plan["margins"].items())
        + ".",
        "",
        "Metrics: " + "; ".join(f"{name}: {METRICS[name]}" for name in metrics) + ".",
    ]
    if section["exploratory"]:
        lines += [
            "",
            "Exploratory (named when the report was drawn, not pre-registered): "
            + ", ".join(section["exploratory"])
            + "; tested in families of their own, which leave the planned families' q values as they are.",
        ]
    for condition in dict.fromkeys(row["condition"] for row in section["arms"]):
        arms = [row for row in section["arms"] if row["condition"] == condition]
        chance = np.mean([row["random_goal_share"] for row in arms])
        lines += [
            "",
            f"### {condition}",
            "",
            f"A random goal puts {chance:.3g} of its choices off the learnable goals (k/G, by construction)"
            + _changed_chance(arms)
            + ".",
            "",
            "| arm | seeds | " + " | ".join(metrics) + " |",
            "|---|---|" + "---|" * len(metrics),
        ]
        lines += [
            f"| {row['arm']} | {row['seeds']} | "
            + " | ".join(cell(row[name], of=row["seeds"]) for name in metrics)
            + " |"
            for row in arms
        ]
        lines += _changes_line(arms)
        lines += _diagnostics_table(arms)
        lines += _labels_table(section.get("labels", {}).get(condition))
        tests = [test for test in section["tests"] if test["condition"] == condition]
        if tests:
            lines += [
                "",
                "| arm | versus | metric | family | test | difference [95 % CI] | p | q (BH in family) "
                "| TOST p (± margin) | verdict | seeds for 80 % power against one margin (sd of the "
                "paired differences; alpha) |",
                "|---|---|---|---|---|---|---|---|---|---|---|",
            ]
            lines += [
                f"| {t['arm']} | {t['versus']} | {t['metric']} | {t['family']} | {t['test']} "
                f"| {difference_cell(t)} | {number(t['p'])} | {number(t['q'])} | {tost_cell(t)} "
                f"| {t['verdict']} "
                f"| {'–' if t['seeds_for_power'] is None else t['seeds_for_power']} "
                f"({'–' if t['sd_difference'] is None else number(t['sd_difference'])}; "
                f"{t['planning_alpha']:.2g}) |"
                for t in tests
            ]
    return "\n".join(lines) + "\n"
