"""A sweep's report: learning curves mean +- sd across seeds against iterations and fits,
per-run figures, where each configuration spent its goal choices, tables.

R² is measured against predicting the test set's mean (each seed against its own test
set). The comparison table tests every configuration against its reference on each grid key
(no memory, the LP interest model, p_em 0.1, ...): paired t-tests over the seeds both have
(Welch's where they share none), t intervals below 10 seeds and BCa bootstrap ones from 10
up, a TOST equivalence p within :data:`MARGINS`, and Benjamini-Hochberg q values within one
family per question, named in each row: ``memory`` (memory.* keys), ``interest``
(interest.*) and ``options`` (the rest), or as the sweep's ``[analysis]`` names them. A sweep
with an ``[analysis]`` table also gets the "When curiosity helps" section
(agent.results.curiosity_section); a sweep with the axes of a comparison the paper makes gets
"The paper's direct comparisons" (agent.results.claims_section).

Everything is recomputed from the runs' compact records (agent.runs.archive.load_record), read
from the run directories or from an archive folder, so a report can be redrawn at any time
and gives the same numbers from either.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes

from agent.checkpoint import atomic_write
from agent.learner.metrics import mean_predictor_mse, r_squared
from agent.learner.motor import MotorSpace
from agent.results import figures
from agent.results.claims_section import claims_markdown, claims_rows
from agent.results.comparisons import add_family_q, compare, matching_configuration
from agent.results.curiosity_section import curiosity_markdown, curiosity_rows
from agent.results.curve_axes import shared_axis
from agent.results.goal_choices import goal_choice_figure
from agent.results.modality_report import modality_markdown, modality_rows
from agent.results.retention_section import blocked_markdown, retention_markdown
from agent.results.run_metrics import goal_errors_mm
from agent.results.table_cells import cell, difference_cell, mean_sd_ci, number, tost_cell
from agent.runs import run_files
from agent.runs.analysis_plan import family_of
from agent.runs.archive import load_record
from agent.runs.config import RunConfig
from agent.runs.record_checks import read_summary
from agent.runs.sweep import SweepSpec, config_name, grid_choices, load_sweep_record, plan, point_of

MODELS = ("forward", "inverse")
UNITS = {"forward": "latent units²", "inverse": "normalised motor units²"}
# Comparisons the table makes: a grid key, and the value every other value is tested against.
REFERENCES = (
    ("memory.mem_size", 0),
    ("interest.mode", "lp"),
    ("memory.p_em", 0.1),
    ("goals.strategy", "dataset"),
    ("cae.online", False),
    ("cae.start", "pretrained"),
    ("modality.use", "gray"),
)
TESTED = ("final_r2", "mean_r2", "roughness")
MARGINS = {"final_r2": 0.05, "mean_r2": 0.05, "roughness": 0.02, "final_goal_error_mm": 10.0}
"""The equivalence margins of the comparison table's TOST: differences smaller than these do
not matter (R² in R² units, goal error in mm)."""


@dataclass
class ConfigResult:
    """The finished runs of one grid point."""

    name: str
    point: dict  # dotted config key -> value
    choices: dict  # grid axis -> the value or table (an arm, a condition) this point takes
    seeds: list[int]
    iterations: np.ndarray  # (E,) evaluation iterations (the seeds' mean where they differ)
    fits: np.ndarray  # (E,) cumulative fits at each evaluation (the nominal grid under a fits budget)
    samples: np.ndarray  # (E,) cumulative samples at each evaluation (nominal under a samples budget)
    curve_axis: str  # "iteration", "fits" or "samples": the axis the seeds share, mean R²'s
    mse: dict[str, np.ndarray]  # model -> (seeds, E) test MSE
    baseline: dict[str, np.ndarray]  # model -> (seeds, E) MSE of predicting the test-set mean
    goal_error_mm: np.ndarray  # (seeds, E) mean distance of the goal predictions to the goals
    run_dirs: list[Path]
    records: list[dict[str, np.ndarray]]  # each seed's compact record (agent.runs.archive)
    summaries: list[dict]  # each seed's summary.json
    config: RunConfig  # of the first seed (the others differ only in their seed)
    cae_test_loss: np.ndarray | None  # (seeds, 2) an online CAE's test reconstruction MSE, first and last

    def r2(self, model: str) -> np.ndarray:
        """(seeds, E) R² = 1 - MSE / mean-predictor MSE, each seed against its own test set."""
        return r_squared(self.mse[model], self.baseline[model])

    def per_seed(self, model: str, statistic: str) -> np.ndarray:
        """(seeds,) one number per run: ``final_r2``, ``mean_r2`` (over the run's curve axis),
        ``roughness`` or (inverse) ``final_goal_error_mm``."""
        if statistic == "final_goal_error_mm":
            return self.goal_error_mm[:, -1]
        r2 = self.r2(model)
        if statistic == "final_r2":
            return r2[:, -1]
        if statistic == "mean_r2":
            axes = {"iteration": self.iterations, "fits": self.fits, "samples": self.samples}
            return area_under_curve(axes[self.curve_axis], r2)
        return roughness(r2)

    def totals(self, what: str) -> np.ndarray:
        """(seeds,) each run's total ``samples`` or ``fits`` (its summary.json)."""
        return np.array([summary[what] for summary in self.summaries], np.float64)


def statistics_of(model: str) -> tuple[str, ...]:
    """The per-run statistics compared for a model (goal error belongs to the inverse model)."""
    return (*TESTED, "final_goal_error_mm") if model == "inverse" else TESTED


def area_under_curve(iterations: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Mean value over the run: the trapezoid area divided by the axis' span (last axis)."""
    span = iterations[-1] - iterations[0]
    if span <= 0:
        return values[..., -1]
    return np.trapezoid(values, iterations, axis=-1) / span


def roughness(values: np.ndarray) -> np.ndarray:
    """Mean absolute change between consecutive evaluations (last axis): low means a smooth descent."""
    return np.abs(np.diff(values, axis=-1)).mean(axis=-1)


def collect(out_dir: Path, seeds: Sequence[int] | None = None) -> list[ConfigResult]:
    """The finished runs of the sweep (or archive folder) ``out_dir``, grouped by grid point
    in grid order; only those of ``seeds`` when given."""
    spec = load_sweep_record(out_dir)
    runs = [run for run in plan(spec, out_dir) if seeds is None or run.seed in seeds]
    results = []
    for choices in grid_choices(spec):
        name = config_name(point_of(choices))
        found = [(run, load_record(run)) for run in runs if run.config_name == name]
        mine = [(run, record) for run, record in found if record is not None]
        if mine:
            results.append(_config_result(name, choices, [run for run, _ in mine], [r for _, r in mine]))
    if not results:
        raise ValueError(f"{out_dir} holds no finished runs yet; run `lettuce-agent sweep` first")
    return results


def _config_result(name: str, choices: dict, runs: list, records: list[dict]) -> ConfigResult:
    for run, record in zip(runs, records, strict=True):
        if len(record["eval_iteration"]) != len(records[0]["eval_iteration"]):
            raise ValueError(f"{run.run_dir} was evaluated another number of times than {runs[0].run_dir}")
    config = runs[0].config
    budget = config.loop.budget  # iterations, samples or fits
    axes, shared = {}, {}
    try:
        for axis, key in (
            ("iteration", "eval_iteration"),
            ("fits", "eval_fits"),
            ("samples", "eval_samples"),
        ):
            nominal = budget == axis  # the budget's own axis: evaluations on its nominal grid
            step, end = (config.loop.metrics_every, config.loop.budget_amount) if nominal else (None, None)
            axes[axis], shared[axis] = shared_axis([r[key] for r in records], step, end)
    except ValueError as error:
        raise ValueError(f"{runs[0].run_dir.parent}: {error}") from error
    curve_axis = next((axis for axis in ("iteration", budget) if shared.get(axis)), None)
    if curve_axis is None:
        raise ValueError(
            f"the seeds of {runs[0].run_dir.parent} share neither evaluation iterations nor {budget}"
        )
    baselines = [_baselines(record) for record in records]
    return ConfigResult(
        name,
        point_of(choices),
        choices,
        [run.seed for run in runs],
        axes["iteration"],
        axes["fits"],
        axes["samples"],
        curve_axis,
        {m: np.stack([r[f"eval_{m}_mse"] for r in records]) for m in MODELS},
        {m: np.stack([b[m] for b in baselines]) for m in MODELS},
        np.stack([goal_errors_mm(r).mean(axis=1) for r in records]),
        [run.run_dir for run in runs],
        records,
        [read_summary(run.run_dir, "resume or rerun that run") for run in runs],
        config,
        np.array([r["eval_cae_test_loss"][[0, -1]] for r in records]) if config.cae.online else None,
    )


def _baselines(record: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Each model's mean-predictor MSE at each evaluation, from the run's test set (an online
    CAE's test codes change during the run, and with them the forward baseline)."""
    evaluations = len(record["eval_iteration"])
    forward = record.get("eval_forward_mean_predictor_mse")
    inverse = mean_predictor_mse(MotorSpace.of_setup(record).to_motor(record["test_position_mm"]))
    return {
        "forward": np.full(evaluations, mean_predictor_mse(record["test_code"]))
        if forward is None
        else forward,
        "inverse": np.full(evaluations, inverse),
    }


def summary_rows(results: list[ConfigResult]) -> list[dict]:
    """Per configuration and model: the runs' samples and fits, final MSE and its
    mean-predictor baseline, final and mean-over-run R², roughness, (inverse) the final mean
    goal error in mm, and how evenly the samples cover the workspace
    (:func:`agent.learner.metrics.sample_spread`); each as mean, sd (ddof 1) and a 95 %
    interval of the mean over the seeds (agent.results.stats.mean_interval)."""
    rows = []
    for result in results:
        loop_seconds = [sum(s["seconds_by_part_all_sessions"].values()) for s in result.summaries]
        for model in MODELS:
            row = {
                "config": result.name,
                "model": model,
                "seeds": len(result.seeds),
                "samples": mean_sd_ci(result.totals("samples")),
                "fits": mean_sd_ci(result.totals("fits")),
                "final_mse": mean_sd_ci(result.mse[model][:, -1]),
                "mean_predictor_mse": mean_sd_ci(result.baseline[model][:, -1]),
            }
            row |= {statistic: mean_sd_ci(result.per_seed(model, statistic)) for statistic in TESTED}
            row["goal_error_mm"] = mean_sd_ci(result.goal_error_mm[:, -1]) if model == "inverse" else None
            row["spread"] = mean_sd_ci(np.array([float(r["spread"]) for r in result.records]))
            online = result.cae_test_loss is not None and model == "forward"
            row["cae_test_loss_first"] = mean_sd_ci(result.cae_test_loss[:, 0]) if online else None
            row["cae_test_loss"] = mean_sd_ci(result.cae_test_loss[:, 1]) if online else None
            row["loop_seconds_min"] = float(min(loop_seconds))
            row["loop_seconds_max"] = float(max(loop_seconds))
            rows.append(row)
    return rows


def comparison_rows(results: list[ConfigResult], families: dict[str, str] | None = None) -> list[dict]:
    """Each configuration against its reference on every grid key of :data:`REFERENCES`
    (no memory, the LP interest model, p_em 0.1, the dataset goals, ...): per model and
    statistic, the difference with its 95 % interval, the p of a paired t-test over shared
    seeds (Welch's without), the TOST p within :data:`MARGINS` and the Benjamini-Hochberg q
    within the row's family: the family of the grid key that differs
    (agent.runs.analysis_plan.family_of, with the sweep's ``families``)."""
    rows = []
    for result in results:
        for key, value in REFERENCES:
            reference = matching_configuration(result, key, value, results)
            if reference is None:
                continue
            for model in MODELS:
                for statistic in statistics_of(model):
                    mine = dict(zip(result.seeds, result.per_seed(model, statistic).tolist(), strict=True))
                    theirs = dict(
                        zip(reference.seeds, reference.per_seed(model, statistic).tolist(), strict=True)
                    )
                    rows.append(
                        {
                            "config": result.name,
                            "versus": reference.name,
                            "family": family_of(key, families or {}),
                            "model": model,
                            "statistic": statistic,
                        }
                        | compare(mine, theirs, MARGINS[statistic])
                    )
    add_family_q(rows)
    return rows


def _first_to_last(first: dict | None, last: dict | None) -> str:
    return "–" if first is None else f"{cell(first, 2)} → {cell(last, 2)}"


def _markdown(rows: list[dict], tests: list[dict]) -> str:
    lines = [
        "| config | model | seeds | samples | fits | final MSE | mean predictor MSE | final R² "
        "| mean R² over run | roughness of R² | final goal error (mm) | spread of samples "
        "| online CAE test reconstruction MSE, first → final "
        "| loop time per run (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['config']} | {row['model']} | {row['seeds']} | {cell(row['samples'], 4)} "
            f"| {cell(row['fits'], 4)} | {cell(row['final_mse'], 4)} "
            f"| {cell(row['mean_predictor_mse'], 4)} | {cell(row['final_r2'], 2)} "
            f"| {cell(row['mean_r2'], 2)} | {cell(row['roughness'], 2)} | {cell(row['goal_error_mm'])} "
            f"| {cell(row['spread'], 2)} "
            f"| {_first_to_last(row['cae_test_loss_first'], row['cae_test_loss'])} "
            f"| {row['loop_seconds_min']:.0f}–{row['loop_seconds_max']:.0f} |"
        )
    if tests:
        lines += [
            "",
            "| config | versus | family | model | statistic | test | difference [95 % CI] | p "
            "| q (BH in family) | TOST p (± margin) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {t['config']} | {t['versus']} | {t['family']} | {t['model']} | {t['statistic']} "
            f"| {t['test']} | {difference_cell(t)} | {number(t['p'])} | {number(t['q'])} | {tost_cell(t)} |"
            for t in tests
        ]
    return "\n".join(lines) + "\n"


def _flat(row: dict) -> dict:
    """One CSV line: nested statistics as ``name_mean``, ``name_sd``, ``name_ci95_low`` ..."""
    flat = {}
    for key, value in row.items():
        if isinstance(value, dict):
            ci = value["ci95"] or (None, None)
            flat |= {f"{key}_mean": value["mean"], f"{key}_sd": value["sd"]}
            flat |= {f"{key}_ci95_low": ci[0], f"{key}_ci95_high": ci[1]}
        elif key.endswith("ci95"):
            ci = value or (None, None)
            flat |= {f"{key}_low": ci[0], f"{key}_high": ci[1]}
        elif value is None and key in ("goal_error_mm", "cae_test_loss_first", "cae_test_loss"):
            flat |= {f"{key}_{part}": None for part in ("mean", "sd", "ci95_low", "ci95_high")}
        else:
            flat[key] = value
    return flat


def _csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    flat = [_flat(row) for row in rows]
    writer = csv.DictWriter(buffer, fieldnames=list(flat[0]))
    writer.writeheader()
    writer.writerows(flat)
    return buffer.getvalue()


def pivot_figures(results: list[ConfigResult], report_dir: Path) -> list[Path]:
    """For each grid axis A (a config key, or a list of tables such as the arms): one figure per
    combination of the other axes' values, with a curve per value of A."""
    axes = list(results[0].choices)
    labels = {r.name: {axis: _choice_label(axis, r.choices[axis]) for axis in axes} for r in results}
    written = []
    for varied in axes:
        if len({labels[r.name][varied] for r in results}) < 2:
            continue  # nothing to compare along this axis
        others = [axis for axis in axes if axis != varied]
        for fixed in sorted({tuple(labels[r.name][axis] for axis in others) for r in results}):
            group = [r for r in results if tuple(labels[r.name][axis] for axis in others) == fixed]
            label = "_".join(fixed)
            short = varied.rsplit(".", 1)[-1]
            path = report_dir / f"mse_by_{short}{'_at_' + label if label else ''}.png"
            legends = [_choice_legend(varied, r.choices[varied]) for r in group]
            _mse_figure(group, legends, label, path)
            written.append(path)
    return written


def _choice_label(axis: str, value: object) -> str:
    """A value of a grid axis as a file-name part: ``mem_size-20``, ``mode-lp_lp_rule-paper``."""
    return config_name(value if isinstance(value, dict) else {axis: value})


def _choice_legend(axis: str, value: object) -> str:
    """A value of a grid axis as a legend entry: ``mem_size = 20``, ``mode = lp, lp_rule = paper``."""
    pairs = value.items() if isinstance(value, dict) else [(axis, value)]
    return ", ".join(f"{key.rsplit('.', 1)[-1]} = {v}" for key, v in pairs)


def _band(axis: Axes, x: np.ndarray, curves: np.ndarray, label: str) -> str:
    """Mean ± sd (ddof 1) over seeds on a linear axis; returns the line's colour."""
    mean = curves.mean(axis=0)
    sd = curves.std(axis=0, ddof=1) if len(curves) > 1 else np.zeros_like(mean)
    line = axis.plot(x, mean, label=label)[0]
    axis.fill_between(x, mean - sd, mean + sd, color=line.get_color(), alpha=0.2)
    return line.get_color()


def _mse_figure(group: list[ConfigResult], legends: list[str], label: str, path: Path) -> None:
    """Test MSE and R² against iterations, and R² against fits (the fits a seed had made at each
    evaluation: the nominal grid under a fits budget, else the seeds' mean)."""
    figure, axes = figures.new_figure(3, 2, (11, 10.4))
    for column, model in enumerate(MODELS):
        mse_axis, r2_axis, fits_axis = axes[0, column], axes[1, column], axes[2, column]
        for result, legend in zip(group, legends, strict=True):
            colour = _band(mse_axis, result.iterations, result.mse[model], legend)
            mse_axis.plot(result.iterations, result.baseline[model].mean(0), color=colour, ls=":", lw=1)
            _band(r2_axis, result.iterations, result.r2(model), legend)
            _band(fits_axis, result.fits, result.r2(model), legend)
        mse_axis.set(
            xlabel="iteration",
            ylabel=f"test MSE ({UNITS[model]})",
            title=f"{model} model (dotted: test-mean predictor)",
        )
        for axis, x in ((r2_axis, "iteration"), (fits_axis, "fits (model updates)")):
            axis.axhline(0.0, color="k", ls="--", lw=1)
            axis.set(xlabel=x, ylabel="R² (0 = test-mean predictor)", ylim=(-0.5, 1.0))
        mse_axis.legend(fontsize=8)
    counts = sorted({len(result.seeds) for result in group})
    seeds = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    figure.suptitle(f"test MSE and R², mean ± sd over {seeds} seed(s){', ' + label if label else ''}")
    figures.save_figure(figure, path)


def _run_figures(results: list[ConfigResult], report_dir: Path) -> list[Path]:
    """The per-run figures of one run with and one without memory where the sweep varies it
    (else of one run, named after its configuration), and of the som-online and online-CAE
    runs, where the run's directory is here (an archive holds no samples)."""
    memory_axis = len({r.config.memory.mem_size > 0 for r in results}) > 1
    picks: list[tuple[str | None, Callable[[ConfigResult], bool]]] = (
        [
            ("with_memory", lambda r: r.config.memory.mem_size > 0),
            ("without_memory", lambda r: r.config.memory.mem_size == 0),
        ]
        if memory_axis
        else [(None, lambda r: True)]  # named after the configuration the run is of
    )
    picks += [
        ("som_online", lambda r: r.config.goals.strategy == "som-online"),
        ("online_cae", lambda r: r.config.cae.online),
    ]
    written = []
    for tag, wanted in picks:
        found = [
            (r.name, d) for r in results if wanted(r) for d in r.run_dirs if (d / run_files.METRICS).is_file()
        ]
        if found:
            name, run_dir = found[0]
            written += figures.run_figures(run_dir, report_dir, f"{tag or name}_")
    return written


def write_report(
    out_dir: Path,
    report_dir: Path,
    with_figures: bool = True,
    exploratory: Mapping[str, float | None] | None = None,
    seeds: Sequence[int] | None = None,
) -> dict:
    """Every table and (unless ``with_figures`` is False) figure of the sweep (or archive folder) in
    ``out_dir``; returns what was written. ``exploratory``: metrics (and their TOST margins) the
    curiosity section tests beside its pre-registered ones
    (agent.results.curiosity_section.curiosity_rows). ``seeds``: report only these of the
    sweep's seeds (e.g. a pilot's, while later seeds run); the summary names them."""
    spec: SweepSpec = load_sweep_record(out_dir)
    if seeds is not None and set(seeds) - set(spec.seeds):
        raise ValueError(
            f"--seeds {', '.join(map(str, sorted(set(seeds) - set(spec.seeds))))}: not a seed of the sweep "
            f"({', '.join(map(str, spec.seeds))})"
        )
    results = collect(Path(out_dir), seeds)
    report_dir = Path(report_dir)
    report_dir.mkdir(parents=True, exist_ok=True)
    families = spec.analysis.families if spec.analysis else {}
    rows, tests, per_modality = (
        summary_rows(results),
        comparison_rows(results, families),
        modality_rows(results),
    )
    curiosity = curiosity_rows(results, spec.analysis, exploratory) if spec.analysis else None
    claims = claims_rows(results)
    table = {
        "configurations": rows,
        "comparisons": tests,
        "modalities": per_modality,
        "curiosity": curiosity,
        "claims": claims,
    }
    markdown = (
        _markdown(rows, tests)
        + modality_markdown(per_modality)
        + retention_markdown(results)
        + blocked_markdown(results)
        + claims_markdown(claims)
    )
    if seeds is not None:
        chosen, every = (", ".join(map(str, sorted(group))) for group in (seeds, spec.seeds))
        markdown = f"Runs of seeds {chosen} of {every}.\n\n" + markdown
    if curiosity is not None:
        markdown += curiosity_markdown(curiosity)
    atomic_write(report_dir / "summary.md", lambda f: f.write(markdown.encode()))
    atomic_write(report_dir / "summary.csv", lambda f: f.write(_csv(rows).encode()))
    if tests:
        atomic_write(report_dir / "comparisons.csv", lambda f: f.write(_csv(tests).encode()))
    atomic_write(report_dir / "summary.json", lambda f: f.write(json.dumps(table, indent=2).encode()))
    written = pivot_figures(results, report_dir) if with_figures else []
    for result in results if with_figures else []:
        written.append(report_dir / f"goal_choices_{result.name}.png")
        goal_choice_figure(result.name, result.records, written[-1])
    written += _run_figures(results, report_dir) if with_figures else []
    return {
        "rows": rows,
        "comparisons": tests,
        "modalities": per_modality,
        "curiosity": curiosity,
        "claims": claims,
        "figures": [str(p) for p in written],
    }
