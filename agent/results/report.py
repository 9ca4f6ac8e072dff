"""A sweep's report: MSE and R² curves mean +- sd across seeds, per-run figures, tables.

R² is measured against predicting the test set's mean (each seed against its own test
set); the comparison table tests every configuration against its reference (no memory,
the LP interest model, p_em 0.1) with Welch's t-test, Benjamini-Hochberg q values over
the whole table, and bootstrap 95 % intervals.

Everything is recomputed from the run directories' files (``config.toml``,
``metrics.npz``, ``setup.npz``), so a report can be redrawn at any time.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes

from agent.checkpoint import atomic_write, load_npz
from agent.learner.metrics import mean_predictor_mse, r_squared, sample_spread
from agent.learner.motor import MotorSpace
from agent.results import figures
from agent.results.modality_report import modality_markdown, modality_rows
from agent.results.stats import benjamini_hochberg, bootstrap_ci, welch_p
from agent.results.table_cells import cell, interval, mean_sd_ci, number
from agent.runs import run_files
from agent.runs.config import RunConfig
from agent.runs.planned_runs import PlannedRun
from agent.runs.run_files import run_status
from agent.runs.sweep import config_name, grid_points, load_sweep_record, plan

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


@dataclass
class ConfigResult:
    """The finished runs of one grid point."""

    name: str
    point: dict
    seeds: list[int]
    iterations: np.ndarray  # (E,) evaluation iterations, shared by the seeds
    mse: dict[str, np.ndarray]  # model -> (seeds, E) test MSE
    baseline: dict[str, np.ndarray]  # model -> (seeds, E) MSE of predicting the test-set mean
    goal_error_mm: np.ndarray  # (seeds, E) mean distance of the goal predictions to the goals
    run_dirs: list[Path]
    loop_seconds: np.ndarray  # (seeds,) each run's own loop time over all its sessions
    config: RunConfig  # of the first seed (the others differ only in their seed)
    spread: np.ndarray  # (seeds,) how evenly the run's samples cover the workspace (0..1)
    cae_test_loss: np.ndarray | None  # (seeds, 2) an online CAE's test reconstruction MSE, first and last

    def r2(self, model: str) -> np.ndarray:
        """(seeds, E) R² = 1 - MSE / mean-predictor MSE, each seed against its own test set."""
        return r_squared(self.mse[model], self.baseline[model])

    def per_seed(self, model: str, statistic: str) -> np.ndarray:
        """(seeds,) one number per run: ``final_r2``, ``mean_r2`` (over the run) or ``roughness``."""
        r2 = self.r2(model)
        if statistic == "final_r2":
            return r2[:, -1]
        if statistic == "mean_r2":
            return area_under_curve(self.iterations, r2)
        return roughness(r2)


def area_under_curve(iterations: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Mean value over the run: the trapezoid area divided by the iteration span (last axis)."""
    span = iterations[-1] - iterations[0]
    if span <= 0:
        return values[..., -1]
    return np.trapezoid(values, iterations, axis=-1) / span


def roughness(values: np.ndarray) -> np.ndarray:
    """Mean absolute change between consecutive evaluations (last axis): low means a smooth descent."""
    return np.abs(np.diff(values, axis=-1)).mean(axis=-1)


def collect(out_dir: Path) -> list[ConfigResult]:
    """The finished runs of the sweep in ``out_dir``, grouped by grid point in grid order."""
    spec = load_sweep_record(out_dir)
    runs = plan(spec, out_dir)
    results = []
    for point in grid_points(spec):
        name = config_name(point)
        mine = [run for run in runs if run.config_name == name and run_status(run.run_dir) == "done"]
        if not mine:
            continue
        loaded = [_load_run(run) for run in mine]
        iterations = loaded[0]["eval_iteration"]
        for run, values in zip(mine, loaded, strict=True):
            if not np.array_equal(values["eval_iteration"], iterations):
                raise ValueError(f"{run.run_dir} was evaluated at other iterations than {mine[0].run_dir}")
        results.append(
            ConfigResult(
                name,
                point,
                [r.seed for r in mine],
                iterations,
                {m: np.stack([v[f"eval_{m}_mse"] for v in loaded]) for m in MODELS},
                {m: np.stack([v[f"{m}_baseline"] for v in loaded]) for m in MODELS},
                np.stack([v["goal_error_mm"] for v in loaded]),
                [r.run_dir for r in mine],
                np.array([_loop_seconds(r.run_dir) for r in mine]),
                mine[0].config,
                np.array([v["spread"] for v in loaded]),
                np.array([v["eval_cae_test_loss"][[0, -1]] for v in loaded])
                if mine[0].config.cae.online
                else None,
            )
        )
    if not results:
        raise ValueError(f"{out_dir} holds no finished runs yet; run `lettuce-agent sweep` first")
    return results


def _loop_seconds(run_dir: Path) -> float:
    """A finished run's loop time (its summary.json's time by part, summed over sessions)."""
    summary = json.loads((run_dir / run_files.SUMMARY).read_text())
    return float(sum(summary["seconds_by_part_all_sessions"].values()))


def _load_run(run: PlannedRun) -> dict[str, np.ndarray]:
    """The evaluation series of a run and its mean-predictor baselines (from its test set)."""
    values = {}
    for name, *keys in (
        (
            run_files.METRICS,
            (
                "eval_iteration",
                "eval_forward_mse",
                "eval_inverse_mse",
                "eval_goal_prediction",
                "sample_position_mm",
            ),
            ("eval_forward_mean_predictor_mse", "eval_cae_test_loss"),
        ),
        (run_files.SETUP, ("test_code", "test_position_mm", "goal_position_mm"), ("workspace_mm",)),
    ):
        values |= load_npz(run.run_dir / name, "resume or rerun that run", *keys)
    motor = MotorSpace.of_setup(values)
    evaluations = len(values["eval_iteration"])
    # an online CAE's test codes change during the run, and with them the forward baseline
    values["forward_baseline"] = values.pop(
        "eval_forward_mean_predictor_mse", np.full(evaluations, mean_predictor_mse(values["test_code"]))
    )
    values["inverse_baseline"] = np.full(
        evaluations, mean_predictor_mse(motor.to_motor(values["test_position_mm"]))
    )
    offset = motor.to_mm(values["eval_goal_prediction"]) - values["goal_position_mm"]
    values["goal_error_mm"] = np.linalg.norm(offset, axis=2).mean(axis=1)
    values["spread"] = sample_spread(values.pop("sample_position_mm"), motor.low_mm, motor.high_mm)
    return values


def summary_rows(results: list[ConfigResult]) -> list[dict]:
    """Per configuration and model: final MSE and its mean-predictor baseline, final and
    mean-over-run R², roughness, (inverse) the final mean goal error in mm, and how evenly the
    samples cover the workspace (:func:`agent.learner.metrics.sample_spread`); each as
    mean, sd (ddof 1) and a bootstrap 95 % interval over the seeds."""
    rows = []
    for result in results:
        for model in MODELS:
            row = {
                "config": result.name,
                "model": model,
                "seeds": len(result.seeds),
                "final_mse": mean_sd_ci(result.mse[model][:, -1]),
                "mean_predictor_mse": mean_sd_ci(result.baseline[model][:, -1]),
            }
            row |= {statistic: mean_sd_ci(result.per_seed(model, statistic)) for statistic in TESTED}
            row["goal_error_mm"] = mean_sd_ci(result.goal_error_mm[:, -1]) if model == "inverse" else None
            row["spread"] = mean_sd_ci(result.spread)
            online = result.cae_test_loss is not None and model == "forward"
            row["cae_test_loss_first"] = mean_sd_ci(result.cae_test_loss[:, 0]) if online else None
            row["cae_test_loss"] = mean_sd_ci(result.cae_test_loss[:, 1]) if online else None
            row["loop_seconds_min"] = float(result.loop_seconds.min())
            row["loop_seconds_max"] = float(result.loop_seconds.max())
            rows.append(row)
    return rows


def _reference(
    result: ConfigResult, key: str, value: object, results: list[ConfigResult]
) -> ConfigResult | None:
    """The configuration equal to ``result`` but for ``key`` = ``value``, if the sweep has it."""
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


def comparison_rows(results: list[ConfigResult]) -> list[dict]:
    """Each configuration against its reference on every grid key of :data:`REFERENCES`
    (no memory, the LP interest model, p_em 0.1, the dataset goals): per model and statistic, the difference
    of means with its bootstrap 95 % interval, Welch's p and the Benjamini-Hochberg q over
    every test of the table."""
    rows = []
    for result in results:
        for key, value in REFERENCES:
            reference = _reference(result, key, value, results)
            if reference is None:
                continue
            for model in MODELS:
                for statistic in TESTED:
                    mine, theirs = result.per_seed(model, statistic), reference.per_seed(model, statistic)
                    rows.append(
                        {
                            "config": result.name,
                            "versus": reference.name,
                            "model": model,
                            "statistic": statistic,
                            "difference": float(mine.mean() - theirs.mean()),
                            "difference_ci95": bootstrap_ci(mine, theirs),
                            "p": welch_p(mine, theirs),
                        }
                    )
    for row, q in zip(rows, benjamini_hochberg([row["p"] for row in rows]), strict=True):
        row["q"] = q
    return rows


def _first_to_last(first: dict | None, last: dict | None) -> str:
    return "–" if first is None else f"{cell(first, 2)} → {cell(last, 2)}"


def _markdown(rows: list[dict], tests: list[dict]) -> str:
    lines = [
        "| config | model | seeds | final MSE | mean predictor MSE | final R² | mean R² over run "
        "| roughness of R² | final goal error (mm) | spread of samples "
        "| online CAE test reconstruction MSE, first → final "
        "| loop time per run (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['config']} | {row['model']} | {row['seeds']} | {cell(row['final_mse'], 4)} "
            f"| {cell(row['mean_predictor_mse'], 4)} | {cell(row['final_r2'], 2)} "
            f"| {cell(row['mean_r2'], 2)} | {cell(row['roughness'], 2)} | {cell(row['goal_error_mm'])} "
            f"| {cell(row['spread'], 2)} "
            f"| {_first_to_last(row['cae_test_loss_first'], row['cae_test_loss'])} "
            f"| {row['loop_seconds_min']:.0f}–{row['loop_seconds_max']:.0f} |"
        )
    if tests:
        lines += [
            "",
            "| config | versus | model | statistic | difference [95 % CI] | p (Welch) | q (BH) |",
            "|---|---|---|---|---|---|---|",
        ]
        for t in tests:
            lines.append(
                f"| {t['config']} | {t['versus']} | {t['model']} | {t['statistic']} "
                f"| {t['difference']:.3g} {interval(t['difference_ci95'])} | {number(t['p'])} "
                f"| {number(t['q'])} |"
            )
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
    """For each pair of grid keys (A, B): one figure per value of B with a curve per value of A."""
    keys = list(results[0].point)
    written = []
    for varied in keys:
        if len({repr(r.point[varied]) for r in results}) < 2:
            continue  # nothing to compare along this key
        fixed_keys = [k for k in keys if k != varied]
        fixed_values = sorted({tuple(r.point[k] for k in fixed_keys) for r in results}, key=repr)
        for fixed in fixed_values:
            group = [r for r in results if tuple(r.point[k] for k in fixed_keys) == fixed]
            label = "_".join(f"{k.rsplit('.', 1)[-1]}-{v}" for k, v in zip(fixed_keys, fixed, strict=True))
            path = report_dir / f"mse_by_{varied.rsplit('.', 1)[-1]}{'_at_' + label if label else ''}.png"
            _mse_figure(group, varied, label, path)
            written.append(path)
    return written


def _band(axis: Axes, iterations: np.ndarray, curves: np.ndarray, label: str) -> str:
    """Mean ± sd (ddof 1) over seeds on a linear axis; returns the line's colour."""
    mean = curves.mean(axis=0)
    sd = curves.std(axis=0, ddof=1) if len(curves) > 1 else np.zeros_like(mean)
    line = axis.plot(iterations, mean, label=label)[0]
    axis.fill_between(iterations, mean - sd, mean + sd, color=line.get_color(), alpha=0.2)
    return line.get_color()


def _mse_figure(group: list[ConfigResult], varied: str, label: str, path: Path) -> None:
    figure, axes = figures.new_figure(2, 2, (11, 7.2))
    short = varied.rsplit(".", 1)[-1]
    for column, model in enumerate(MODELS):
        mse_axis, r2_axis = axes[0, column], axes[1, column]
        for result in group:
            colour = _band(
                mse_axis, result.iterations, result.mse[model], f"{short} = {result.point[varied]}"
            )
            mse_axis.plot(result.iterations, result.baseline[model].mean(0), color=colour, ls=":", lw=1)
            _band(r2_axis, result.iterations, result.r2(model), f"{short} = {result.point[varied]}")
        mse_axis.set(
            xlabel="iteration",
            ylabel=f"test MSE ({UNITS[model]})",
            title=f"{model} model (dotted: test-mean predictor)",
        )
        r2_axis.axhline(0.0, color="k", ls="--", lw=1)
        r2_axis.set(xlabel="iteration", ylabel="R² (0 = test-mean predictor)", ylim=(-0.5, 1.0))
        mse_axis.legend(fontsize=8)
    counts = sorted({len(result.seeds) for result in group})
    seeds = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    figure.suptitle(f"test MSE and R², mean ± sd over {seeds} seed(s){', ' + label if label else ''}")
    figures.save_figure(figure, path)


def write_report(out_dir: Path, report_dir: Path) -> dict:
    """Every figure and the summary table of the sweep in ``out_dir``; returns what was written."""
    results = collect(Path(out_dir))
    report_dir = Path(report_dir)
    report_dir.mkdir(parents=True, exist_ok=True)
    rows, tests, per_modality = summary_rows(results), comparison_rows(results), modality_rows(results)
    table = {"configurations": rows, "comparisons": tests, "modalities": per_modality}
    markdown = _markdown(rows, tests) + modality_markdown(per_modality)
    atomic_write(report_dir / "summary.md", lambda f: f.write(markdown.encode()))
    atomic_write(report_dir / "summary.csv", lambda f: f.write(_csv(rows).encode()))
    if tests:
        atomic_write(report_dir / "comparisons.csv", lambda f: f.write(_csv(tests).encode()))
    atomic_write(report_dir / "summary.json", lambda f: f.write(json.dumps(table, indent=2).encode()))
    written = pivot_figures(results, report_dir)
    with_memory = [r for r in results if r.config.memory.mem_size > 0]
    without = [r for r in results if r.config.memory.mem_size == 0]
    moving_goals = [r for r in results if r.config.goals.strategy == "som-online"]
    online_cae = [r for r in results if r.config.cae.online]
    for tag, chosen in (
        ("with_memory", with_memory),
        ("without_memory", without),
        ("som_online", moving_goals),
        ("online_cae", online_cae),
    ):
        if chosen:
            written += figures.run_figures(chosen[0].run_dirs[0], report_dir, f"{tag}_")
    figures_written = [str(p) for p in written]
    return {"rows": rows, "comparisons": tests, "modalities": per_modality, "figures": figures_written}
