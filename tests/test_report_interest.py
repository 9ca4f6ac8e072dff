"""The report's interest-signal table: each arm's diagnostics per goal class, the seeds' means
of what their summary.json holds (agent.learner.interest_diagnostics)."""

from __future__ import annotations

import json

import pytest
from test_report import synthetic_sweep

from agent.results.report import write_report
from agent.runs.sweep import load_sweep_record, plan


def _diagnostics(seed: int) -> dict:
    return {
        "by_class": {
            "learnable": {"goals": 2, "choice_share": 0.8, "lp_positive": 0.5 + 0.1 * seed, "mean_lp": 0.3,
                          "change_mean": 0.01, "change_snr": 2.0 + seed},
            "unreachable": {"goals": 1, "choice_share": 0.2, "lp_positive": 0.1, "mean_lp": 0.05,
                            "change_mean": None, "change_snr": None},
        },
        "uniform_fallback_share": 0.25,
        "random_choice_share": 0.4,
    }  # fmt: skip


def test_the_report_prints_each_arm_s_interest_diagnostics_per_goal_class(tmp_path):
    out = synthetic_sweep(tmp_path, seeds=(0, 1))
    for run in plan(load_sweep_record(out), out):
        path = run.run_dir / "summary.json"
        path.write_text(
            json.dumps(json.loads(path.read_text()) | {"interest_diagnostics": _diagnostics(run.seed)})
        )
    written = write_report(out, tmp_path / "report", with_figures=False)
    row = written["curiosity"]["arms"][0]
    assert row["interest"]["seeds"] == 2
    learnable = row["interest"]["by_class"]["learnable"]
    assert learnable["lp_positive"] == pytest.approx(0.55) and learnable["change_snr"] == pytest.approx(2.5)
    assert row["interest"]["by_class"]["unreachable"]["change_snr"] is None
    markdown = (tmp_path / "report" / "summary.md").read_text()
    assert "| arm | goal class | choices | P(LP > 0) | mean LP | change SNR | uniform fallbacks |" in markdown
    assert f"| {row['arm']} | learnable | 0.8 | 0.55 | 0.3 | 2.5 | 0.25 |" in markdown
    assert f"| {row['arm']} | unreachable | 0.2 | 0.1 | 0.05 | – | 0.25 |" in markdown


def test_runs_without_diagnostics_print_no_interest_table(tmp_path):
    out = synthetic_sweep(tmp_path, seeds=(0,))
    written = write_report(out, tmp_path / "report", with_figures=False)
    assert written["curiosity"]["arms"][0]["interest"] is None
    assert "goal class" not in (tmp_path / "report" / "summary.md").read_text()


def test_the_report_counts_the_changes_that_raised_the_changed_goals_error_beyond_its_noise(tmp_path):
    import numpy as np
    from test_report import _add_growth

    out = synthetic_sweep(tmp_path, seeds=(0, 1, 2))
    runs = sorted(out.glob("mem_size-2_mode-lp_lp_rule-paper/seed-*"))
    for run_dir in runs:
        _add_growth(run_dir, np.array([True, False, False, False]))
    metrics = dict(np.load(runs[0] / "metrics.npz"))
    metrics["eval_goal_prediction"][6:8, 0, 0] += 0.2  # goal 0 missed by 150 mm more at iterations 60-70
    np.savez(runs[0] / "metrics.npz", **metrics)
    written = write_report(out, tmp_path / "report", with_figures=False)
    rows = [row for row in written["curiosity"]["arms"] if row["changes_beyond_noise"] is not None]
    assert [row["changes_beyond_noise"] for row in rows] == [(1, 3)]
    markdown = (tmp_path / "report" / "summary.md").read_text()
    assert f"counts only these): {rows[0]['arm']}: 1 of 3." in markdown
