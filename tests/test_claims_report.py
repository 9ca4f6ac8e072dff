"""The report's "The paper's direct comparisons" section (agent.results.claims_section) on
synthetic sweeps whose numbers are known by construction (tests/test_report.py's runs)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from test_report import synthetic_sweep, truth

from agent.results.report import write_report

MEMORY_GRID = """
[grid]
"memory.mem_size" = [10, 20]
"memory.p_em" = [0.1, 0.01]
"""
DISTINCT = {0.1: [8, 9, 11], 0.01: [14, 14, 15]}  # of 16 samples in memory, per seed


def _rewrite(run_dir, change) -> None:
    path = run_dir / "metrics.npz"
    metrics = dict(np.load(path))
    change(metrics)
    np.savez(path, **metrics)


@pytest.fixture(scope="module")
def memory_report(tmp_path_factory):
    root = tmp_path_factory.mktemp("claims")
    out = synthetic_sweep(root, MEMORY_GRID, analysis="")
    for run_dir in sorted(out.glob("*/seed-*")):
        seed = int(run_dir.name.split("-")[1])
        p_em = 0.01 if "p_em-0.01" in run_dir.parent.name else 0.1

        def change(metrics, seed=seed, p_em=p_em):
            if p_em == 0.01:  # slower early: the learnable images' error 1.2 + 0.02 seed at iterations 10, 20
                metrics["eval_forward_sq_error"][1:3, :4] = 1.2 + 0.02 * seed
            metrics["eval_memory_fill"] = np.full(11, 16)
            metrics["eval_memory_distinct"] = np.full(11, DISTINCT[p_em][seed])
            metrics["eval_memory_code_variance"] = np.full(11, 2.0 if p_em == 0.01 else 1.0 + 0.1 * seed)

        _rewrite(run_dir, change)
    written = write_report(out, root / "report", with_figures=False)
    return written, (root / "report" / "summary.md").read_text()


def _row(rows, family_start, condition, metric):
    found = [r for r in rows if r["family"].startswith(family_start) and r["condition"] == condition]
    return next(r for r in found if r["metric"] == metric)


def test_mem_20_is_compared_with_mem_10_at_each_p_em(memory_report):
    rows = memory_report[0]["claims"]
    bigger = [r for r in rows if r["family"].startswith("a bigger memory")]
    assert {r["condition"] for r in bigger} == {"memory.p_em = 0.1", "memory.p_em = 0.01"}
    assert {r["metric"] for r in bigger} == {"late_forward_r2", "late_inverse_r2", "learnable_goal_error_mm"}
    row = _row(rows, "a bigger memory", "memory.p_em = 0.1", "late_forward_r2")
    assert (row["config"], row["versus"]) == ("mem_size-20_p_em-0.1", "mem_size-10_p_em-0.1")
    # a fifth of the 100 iterations: late = the evaluations at 90 and 100, whose learnable
    # forward error is the run's forward_sq_error over a mean predictor's 2
    late = {
        m: [1 - truth({"memory.mem_size": m}, s)["forward_sq_error"] / 2 for s in range(3)] for m in (10, 20)
    }
    assert row["difference"] == pytest.approx(np.mean(np.subtract(late[20], late[10])))
    assert row["p"] == pytest.approx(stats.ttest_rel(late[20], late[10]).pvalue)
    assert row["test"].startswith("paired t, 3 seeds") and row["margin"] == 0.05


def test_p_em_is_compared_early_and_late_on_both_models(memory_report):
    rows = memory_report[0]["claims"]
    row = _row(rows, "plasticity against stability", "memory.mem_size = 20", "early_forward_r2")
    assert (row["config"], row["versus"]) == ("mem_size-20_p_em-0.01", "mem_size-20_p_em-0.1")
    # early R²: 1 - (1.2 + 0.02 seed) / 2 against 1 - 1 / 2: differences -0.1, -0.11, -0.12
    assert row["difference"] == pytest.approx(-0.11)
    assert row["mine"]["mean"] == pytest.approx(0.39) and row["theirs"]["mean"] == pytest.approx(0.5)
    assert row["verdict"] == "worse"
    same = _row(rows, "plasticity against stability", "memory.mem_size = 20", "late_inverse_r2")
    assert same["difference"] == pytest.approx(0.0)  # the late evaluations are the same runs' numbers
    metrics = {r["metric"] for r in rows if r["family"].startswith("plasticity")}
    assert metrics == {"early_forward_r2", "late_forward_r2", "early_inverse_r2", "late_inverse_r2"}


def test_q_values_are_benjamini_hochberg_within_each_question(memory_report):
    from agent.results.stats import benjamini_hochberg

    rows = memory_report[0]["claims"]
    for family in {r["family"] for r in rows}:
        mine = [r for r in rows if r["family"] == family and r["p"] is not None]
        expected = benjamini_hochberg([r["p"] for r in mine])
        np.testing.assert_allclose([r["q"] for r in mine], expected)
        assert all(r["q"] is None for r in rows if r["family"] == family and r["p"] is None)


def test_the_memory_s_duplicates_are_compared_between_p_em(memory_report):
    rows = memory_report[0]["claims"]
    row = _row(rows, "duplicates", "memory.mem_size = 10", "memory_duplicate_share")
    assert (row["config"], row["versus"]) == ("mem_size-10_p_em-0.1", "mem_size-10_p_em-0.01")
    # 1 - distinct / 16: 0.5, 0.4375, 0.3125 against 0.125, 0.125, 0.0625
    assert row["difference"] == pytest.approx(np.mean([0.375, 0.3125, 0.25]))
    variance = _row(rows, "duplicates", "memory.mem_size = 10", "memory_code_variance")
    assert variance["difference"] == pytest.approx(np.mean([-1.0, -0.9, -0.8]))
    assert variance["margin"] is None and variance["tost_p"] is None


def test_the_markdown_has_a_table_per_question_and_no_forgetting_table_without_a_blocked_schedule(
    memory_report,
):
    written, markdown = memory_report
    assert "## The paper's direct comparisons" in markdown
    assert "### a bigger memory: mem 20 against mem 10" in markdown
    assert "### plasticity against stability: p_em 0.01 against 0.1, early and late" in markdown
    assert "forgetting under a blocked schedule" not in markdown
    line = next(
        x for x in markdown.splitlines() if "| early_forward_r2 |" in x and "mem_size-20_p_em-0.01" in x
    )
    assert "| worse |" in line


def test_forgetting_under_a_blocked_schedule_is_compared_with_and_without_memory(tmp_path):
    grid, blocked = '[grid]\n"memory.mem_size" = [0, 2]\n', '"goals.schedule" = "blocked"\n'  # in [set]
    out = synthetic_sweep(tmp_path, grid, analysis=blocked, seeds=(0, 1, 2))
    # the synthetic runs' 4 goals: block 0 = goals 0 and 2, block 1 = goals 1 and 3, phases of 50
    # iterations; block 0's error at iteration 50 (evaluation 5) is 20 mm, at the end 20 + rise
    rises = {0: [30.0, 40.0, 35.0], 2: [10.0, 12.0, 20.0]}
    for run_dir in sorted(out.glob("*/seed-*")):
        seed, mem = int(run_dir.name.split("-")[1]), int(run_dir.parent.name.split("-")[1])
        setup = dict(np.load(run_dir / "setup.npz"))
        setup["goal_block"], setup["block_phase_end"] = np.array([0, 1, 0, 1]), np.array([50, 100])
        np.savez(run_dir / "setup.npz", **setup)

        def change(metrics, seed=seed, mem=mem, goals=setup["goal_position_mm"]):
            error = np.full((11, 4), 20.0)
            error[-1, [0, 2]] += rises[mem][seed]
            metrics["eval_goal_prediction"] = (goals[None] + np.stack([error, 0 * error], axis=2)) / 750.0

        _rewrite(run_dir, change)
    rows = write_report(out, tmp_path / "report", with_figures=False)["claims"]
    markdown = (tmp_path / "report" / "summary.md").read_text()
    # block 0 (goals 0 and 2): 20 mm at the end of its phase, 20 + rise at the end of the run
    lines = {tuple(x.split(" | ")[:3]): x for x in markdown.splitlines() if x.startswith("| mem_size-")}
    assert lines[("| mem_size-0", "1", "50")].endswith("| 55 ± 5 [42.6, 67.4] | 35 ± 5 [22.6, 47.4] |")
    assert "| 20 ± " in lines[("| mem_size-0", "1", "50")]
    assert lines[("| mem_size-2", "2", "100")].endswith("| 20 ± 0 [20, 20] | 0 ± 0 [0, 0] |")
    row = next(r for r in rows if r["metric"] == "block_forgetting_mm")
    assert row["family"] == "forgetting under a blocked schedule: memory against none"
    assert (row["config"], row["versus"]) == ("mem_size-2", "mem_size-0")
    assert row["mine"]["mean"] == pytest.approx(14.0) and row["theirs"]["mean"] == pytest.approx(35.0)
    assert row["difference"] == pytest.approx(-21.0)
    assert row["p"] == pytest.approx(stats.ttest_rel(rises[2], rises[0]).pvalue)
    assert row["margin"] == 10.0


def test_the_claims_sweeps_plan_the_runs_their_headers_count(tmp_path):
    from agent.cli.sweep import sweep_spec
    from agent.runs.sweep import plan

    runs = plan(sweep_spec("paper-claims"), tmp_path / "claims")
    assert len(runs) == 50 and "Runs: 2 fits x 5 memory arms x 5 seeds = 50 runs." in _header("paper-claims")
    fits = {(r.config.memory.replacement, r.config.models.optimizer, r.config.models.lr) for r in runs}
    assert fits == {("paper", "sgd", 0.0014), ("one-slot", "adam", 0.001)}
    memory = {(r.config.memory.mem_size, r.config.memory.p_em) for r in runs}
    assert memory == {(0, 0.1), (10, 0.1), (10, 0.01), (20, 0.1), (20, 0.01)}
    assert {r.config.data.test_from for r in runs} == {"auto"} and {r.config.cae.epochs for r in runs} == {10}
    blocked = plan(sweep_spec("paper-claims-blocked"), tmp_path / "blocked")
    assert len(blocked) == 20 and "= 20 runs" in _header("paper-claims-blocked")
    assert {(r.config.goals.schedule, r.config.memory.mem_size) for r in blocked} == {
        (s, m) for s in ("blocked", "blocked-region") for m in (0, 20)
    }
    assert {r.config.goals.blocks for r in blocked} == {3}
    assert {r.config.models.optimizer for r in blocked} == {"adam"}


def _header(name: str) -> str:
    from agent.cli.sweep import SHIPPED_SWEEPS

    return " ".join((SHIPPED_SWEEPS / f"{name}.toml").read_text().split())
