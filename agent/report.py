"""A sweep's report: MSE curves mean +- std across seeds, per-run figures, a summary table.

Everything is recomputed from the run directories' files (``config.toml``,
``metrics.npz``, ``setup.npz``), so a report can be redrawn at any time.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from agent import figures
from agent.checkpoint import atomic_write
from agent.sweep import PlannedRun, config_name, grid_points, load_sweep_record, plan, run_status

MEASURES = {"forward": "eval_forward_mse", "inverse": "eval_inverse_mse"}
UNITS = {"forward": "latent units²", "inverse": "normalised motor units²"}
MEMORY_KEY = "memory.mem_size"


@dataclass
class ConfigResult:
    """The finished runs of one grid point."""

    name: str
    point: dict
    seeds: list[int]
    iterations: np.ndarray  # (E,) evaluation iterations, shared by the seeds
    curves: dict[str, np.ndarray]  # measure -> (seeds, E)
    run_dirs: list[Path]


def area_under_curve(iterations: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Mean MSE over the run: the trapezoid area divided by the iteration span (last axis)."""
    span = iterations[-1] - iterations[0]
    if span <= 0:
        return values[..., -1]
    return np.trapezoid(values, iterations, axis=-1) / span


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
        metrics = [_load_metrics(run) for run in mine]
        iterations = metrics[0]["eval_iteration"]
        for run, values in zip(mine, metrics, strict=True):
            if not np.array_equal(values["eval_iteration"], iterations):
                raise ValueError(f"{run.run_dir} was evaluated at other iterations than {mine[0].run_dir}")
        curves = {m: np.stack([values[key] for values in metrics]) for m, key in MEASURES.items()}
        results.append(
            ConfigResult(name, point, [r.seed for r in mine], iterations, curves, [r.run_dir for r in mine])
        )
    if not results:
        raise ValueError(f"{out_dir} holds no finished runs yet; run `lettuce-agent sweep` first")
    return results


def roughness(values: np.ndarray) -> np.ndarray:
    """Mean absolute change between consecutive evaluations (last axis): low means a smooth descent."""
    return np.abs(np.diff(values, axis=-1)).mean(axis=-1)


def _load_metrics(run: PlannedRun) -> dict[str, np.ndarray]:
    path = run.run_dir / "metrics.npz"
    try:
        with np.load(path) as stored:
            return {key: stored[key] for key in ("eval_iteration", *MEASURES.values())}
    except (OSError, KeyError, ValueError) as error:
        raise ValueError(f"{path} is missing or unreadable ({error}); resume or rerun that run") from error


def _baseline(result: ConfigResult, results: list[ConfigResult]) -> ConfigResult | None:
    """The no-memory configuration matching ``result`` on every other grid key."""
    if result.point.get(MEMORY_KEY, 0) == 0:
        return None
    for other in results:
        if other.point.get(MEMORY_KEY) == 0 and all(
            other.point[k] == v for k, v in result.point.items() if k != MEMORY_KEY
        ):
            return other
    return None


def summary_rows(results: list[ConfigResult]) -> list[dict]:
    """Per configuration and measure: final MSE, AUC and roughness (mean, std over seeds); Welch t-tests."""
    rows = []
    for result in results:
        baseline = _baseline(result, results)
        for measure, curves in result.curves.items():
            final, auc = curves[:, -1], area_under_curve(result.iterations, curves)
            rough = roughness(curves)
            row = {
                "config": result.name,
                "measure": measure,
                "seeds": len(result.seeds),
                "final_mean": float(final.mean()),
                "final_std": float(final.std(ddof=1)) if len(final) > 1 else 0.0,
                "auc_mean": float(auc.mean()),
                "auc_std": float(auc.std(ddof=1)) if len(auc) > 1 else 0.0,
                "roughness_mean": float(rough.mean()),
                "roughness_std": float(rough.std(ddof=1)) if len(rough) > 1 else 0.0,
                "final_p_vs_no_memory": None,
                "auc_p_vs_no_memory": None,
            }
            if baseline is not None and len(final) > 1 and len(baseline.seeds) > 1:
                base = baseline.curves[measure]
                row["final_p_vs_no_memory"] = float(
                    stats.ttest_ind(final, base[:, -1], equal_var=False).pvalue
                )
                base_auc = area_under_curve(baseline.iterations, base)
                row["auc_p_vs_no_memory"] = float(stats.ttest_ind(auc, base_auc, equal_var=False).pvalue)
            rows.append(row)
    return rows


def _markdown(rows: list[dict]) -> str:
    def p(value: float | None) -> str:
        return "–" if value is None else f"{value:.3g}"

    lines = [
        "| config | measure | seeds | final MSE | mean MSE over run (AUC) | roughness "
        "| p final vs mem 0 | p AUC vs mem 0 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['config']} | {row['measure']} | {row['seeds']} "
            f"| {row['final_mean']:.4g} ± {row['final_std']:.2g} "
            f"| {row['auc_mean']:.4g} ± {row['auc_std']:.2g} "
            f"| {row['roughness_mean']:.3g} ± {row['roughness_std']:.2g} "
            f"| {p(row['final_p_vs_no_memory'])} | {p(row['auc_p_vs_no_memory'])} |"
        )
    return "\n".join(lines) + "\n"


def _csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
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


def _mse_figure(group: list[ConfigResult], varied: str, label: str, path: Path) -> None:
    figure, axes = figures.new_figure(1, 2, (11, 3.8))
    for axis, measure in zip(axes, MEASURES, strict=True):
        for result in group:
            curves = result.curves[measure]
            mean, std = curves.mean(axis=0), curves.std(axis=0)
            line = axis.plot(
                result.iterations, mean, label=f"{varied.rsplit('.', 1)[-1]} = {result.point[varied]}"
            )
            axis.fill_between(result.iterations, mean - std, mean + std, color=line[0].get_color(), alpha=0.2)
        axis.set(xlabel="iteration", ylabel=f"{measure} MSE ({UNITS[measure]})", title=f"{measure} model")
        axis.set_yscale("log")
        axis.legend(fontsize=8)
    seeds = len(group[0].seeds)
    figure.suptitle(f"test MSE, mean ± std over {seeds} seed(s){', ' + label if label else ''}")
    figures.save_figure(figure, path)


def write_report(out_dir: Path, report_dir: Path) -> dict:
    """Every figure and the summary table of the sweep in ``out_dir``; returns what was written."""
    results = collect(Path(out_dir))
    report_dir = Path(report_dir)
    report_dir.mkdir(parents=True, exist_ok=True)
    rows = summary_rows(results)
    atomic_write(report_dir / "summary.md", lambda f: f.write(_markdown(rows).encode()))
    atomic_write(report_dir / "summary.csv", lambda f: f.write(_csv(rows).encode()))
    atomic_write(report_dir / "summary.json", lambda f: f.write(json.dumps(rows, indent=2).encode()))
    written = pivot_figures(results, report_dir)
    with_memory = [r for r in results if r.point.get(MEMORY_KEY, 0) > 0]
    without = [r for r in results if r.point.get(MEMORY_KEY, 0) == 0]
    for tag, chosen in (("with_memory", with_memory), ("without_memory", without)):
        if chosen:
            for drawn in figures.run_figures(chosen[0].run_dirs[0]):
                written.append(report_dir / f"{tag}_{drawn.name}")
                shutil.copyfile(drawn, written[-1])
    return {"rows": rows, "figures": [str(p) for p in written]}
