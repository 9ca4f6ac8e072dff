"""The sweep report on synthetic runs whose numbers are known by construction: per-run metrics
of a pre-registered analysis, paired comparisons and their families, Welch's test where seeds
are not shared, the archive's records and their round trip, and bad [analysis] tables."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from agent.results.comparisons import compare
from agent.results.curve_axes import shared_axis
from agent.results.report import write_report
from agent.results.run_metrics import RUN_METRICS
from agent.results.stats import benjamini_hochberg, seeds_for_power
from agent.runs.analysis_plan import METRICS
from agent.runs.archive import EVALUATION, archive_runs, compact_record
from agent.runs.config import RunConfig, to_toml
from agent.runs.planned_runs import PlannedRun
from agent.runs.sweep import load_sweep, plan, prepare_sweep_dir

ANALYSIS = """
[analysis]
primary = [
  "off_learnable_goal_share", "learnable_goal_error_mm", "learnable_inverse_r2", "learnable_forward_r2"
]
secondary = ["travel_mm"]
arms = ["interest.mode", "interest.lp_rule"]
reference = { "interest.mode" = "lp", "interest.lp_rule" = "paper" }
baseline = { "interest.mode" = "random-goal", "interest.lp_rule" = "paper" }
alpha = 0.05
[analysis.margins]
off_learnable_goal_share = 0.05
learnable_goal_error_mm = 10.0
learnable_inverse_r2 = 0.05
learnable_forward_r2 = 0.05
travel_mm = 5.0
"""
GRID = """
[grid]
"memory.mem_size" = [0, 2]
"interest.mode" = ["lp", "random-goal"]
"interest.lp_rule" = ["paper", "windowed"]
"""
# the goals' classes: two learnable, one in a distractor region, one unreachable
GOAL_CLASS = np.array([0, 0, 1, 2])
# the test images: four learnable at the workspace's corners (normalised motor (0, 0) ... (1, 1):
# mean-predictor MSE 0.5) with codes at (0, 0, 0) ... (2, 2, 0) (mean-predictor MSE 2), and two not
TEST_POSITION_MM = np.array([[0, 0], [750, 0], [0, 750], [750, 750], [300, 300], [400, 400]], float)
TEST_CODE = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [2, 2, 0], [9, 9, 9], [5, 5, 5]], float)
TEST_LEARNABLE = np.array([True, True, True, True, False, False])
ITERATIONS, EVALUATIONS = 100, 11  # evaluations every 10 iterations; the last 20 %: the last 3


def truth(point: dict, seed: int) -> dict[str, float]:
    """The metrics a synthetic run is built to have."""
    rng = np.random.default_rng([seed, point["memory.mem_size"], len(point.get("interest.mode", "lp"))])
    curious = point.get("interest.mode", "lp") == "lp"
    return {
        "off_learnable_goal_share": (0.2 if curious else 0.5) + 0.01 * rng.integers(0, 5),
        "learnable_goal_error_mm": (40.0 if curious else 60.0) + rng.normal(0, 3),
        "inverse_sq_error": 0.1 + 0.02 * rng.random(),  # learnable R² = 1 - error / 0.5
        "forward_sq_error": 0.4 + 0.1 * rng.random(),  # learnable R² = 1 - error / 2
        "travel_mm": 75.0,
        "fits_per_iteration": 1 + point["memory.mem_size"] + seed,
    }


def write_run(run: PlannedRun) -> None:
    """A finished run's files, as a run writes them, with the numbers of :func:`truth`."""
    run_dir, point, seed = run.run_dir, run.point, run.seed
    known = truth(point, seed)
    off = round(known["off_learnable_goal_share"] * ITERATIONS)
    goal_position = np.array([[100, 100], [600, 200], [200, 600], [700, 700]], float) + seed
    span = 750.0
    offset = np.zeros((EVALUATIONS, 4, 2))
    offset[:, :2, 0] = known["learnable_goal_error_mm"] / span  # learnable goals: error along x
    offset[:, 2:, 1] = 0.5  # the others far off: no part of the learnable goals' error
    sq = {m: np.full((EVALUATIONS, 6), 3.0) for m in ("forward", "inverse")}
    for model in sq:
        sq[model][-3:, :4] = known[f"{model}_sq_error"]
        sq[model][:-3, :4] = 1.0  # the earlier evaluations count for nothing
    fits = np.full(ITERATIONS, known["fits_per_iteration"])
    eval_iteration = np.arange(EVALUATIONS) * 10
    commands = np.zeros((ITERATIONS, 2))
    commands[1::2, 0] = 0.1  # back and forth 75 mm
    metrics = {
        "it_goal": np.array([2] * off + [0] * (ITERATIONS - off)),
        "it_goal_random": np.zeros(ITERATIONS, bool),
        "it_command": commands,
        "it_command_random": np.zeros(ITERATIONS, bool),
        "it_fits": fits,
        "it_pe": np.ones(ITERATIONS),
        "it_lp": np.zeros((ITERATIONS, 4)),
        "sample_iteration": np.repeat(np.arange(ITERATIONS), 3),
        "sample_position_mm": np.repeat(commands * span, 3, axis=0),
        "eval_iteration": eval_iteration,
        "eval_forward_mse": sq["forward"].mean(axis=1),
        "eval_inverse_mse": sq["inverse"].mean(axis=1),
        "eval_forward_sq_error": sq["forward"],
        "eval_inverse_sq_error": sq["inverse"],
        "eval_goal_prediction": goal_position / span + offset,
        "eval_memory_fill": np.zeros(EVALUATIONS, int),
    }
    setup = {
        "goal_position_mm": goal_position,
        "goal_class": GOAL_CLASS,
        "test_position_mm": TEST_POSITION_MM,
        "test_code": TEST_CODE,
        "test_learnable": TEST_LEARNABLE,
        "workspace_mm": np.array([0.0, span]),
    }
    run_dir.mkdir(parents=True)
    np.savez(run_dir / "metrics.npz", **metrics)
    np.savez(run_dir / "setup.npz", **setup)
    (run_dir / "config.toml").write_text(to_toml(run.config))
    summary = {
        "iterations": ITERATIONS,
        "samples": 3 * ITERATIONS,
        "fits": int(fits.sum()),
        "seconds_by_part_all_sessions": {"render": 1.0, "fit": 2.0 + seed},
    }
    (run_dir / "summary.json").write_text(json.dumps(summary))


def synthetic_sweep(root: Path, grid: str = GRID, analysis: str = ANALYSIS, seeds=(0, 1, 2), skip=()) -> Path:
    """A sweep folder of synthetic finished runs (``skip``: (config, seed) pairs left unrun)."""
    sweep = root / "sweep.toml"
    sweep.write_text(f'base = "paper"\nseeds = {list(seeds)}\n{grid}\n[set]\niterations = 100\n{analysis}')
    spec = load_sweep(sweep)
    out = root / "runs"
    prepare_sweep_dir(spec, out)
    for run in plan(spec, out):
        if (run.config_name, run.seed) not in skip:
            write_run(run)
    return out


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthetic")
    out = synthetic_sweep(root)
    return out, write_report(out, root / "report", with_figures=False), root / "report"


def test_the_report_s_metrics_are_those_the_runs_were_built_with(report):
    out, written, _ = report
    arms = {(row["condition"], row["arm"]): row for row in written["curiosity"]["arms"]}
    assert len(arms) == 8
    for (condition, arm), row in arms.items():
        mem_size = int(condition.rsplit("= ", 1)[1])
        mode, rule = (part.split(" = ")[1] for part in arm.split(", "))
        point = {"memory.mem_size": mem_size, "interest.mode": mode, "interest.lp_rule": rule}
        known = [truth(point, seed) for seed in (0, 1, 2)]
        assert row["seeds"] == 3
        assert row["off_learnable_goal_share"]["mean"] == pytest.approx(
            np.mean([k["off_learnable_goal_share"] for k in known])
        )
        assert row["learnable_goal_error_mm"]["mean"] == pytest.approx(
            np.mean([k["learnable_goal_error_mm"] for k in known])
        )
        assert row["learnable_inverse_r2"]["mean"] == pytest.approx(
            np.mean([1 - k["inverse_sq_error"] / 0.5 for k in known])
        )
        assert row["learnable_forward_r2"]["mean"] == pytest.approx(
            np.mean([1 - k["forward_sq_error"] / 2.0 for k in known])
        )
        assert row["travel_mm"]["mean"] == pytest.approx(75.0)
        assert row["random_goal_share"] == pytest.approx(0.5)  # k / G = 2 / 4
        values = [k["learnable_goal_error_mm"] for k in known]  # 3 seeds: a t interval
        half = stats.t.ppf(0.975, 2) * np.std(values, ddof=1) / np.sqrt(3)
        assert row["learnable_goal_error_mm"]["ci95"] == pytest.approx(
            (np.mean(values) - half, np.mean(values) + half)
        )


def test_every_arm_is_compared_paired_with_the_lp_and_the_random_goal_arm(report):
    _, written, report_dir = report
    tests = written["curiosity"]["tests"]
    # per condition: 3 arms against lp/paper, the 2 others against random-goal/paper, 5 metrics each
    assert len(tests) == 2 * (3 + 2) * 5
    baseline = "interest.mode = random-goal, interest.lp_rule = paper"
    assert {t["arm"] for t in tests if t["versus"] == baseline} == {
        "interest.mode = lp, interest.lp_rule = windowed",
        "interest.mode = random-goal, interest.lp_rule = windowed",
    }
    test = next(
        t
        for t in tests
        if t["condition"] == "memory.mem_size = 0"
        and t["arm"] == "interest.mode = random-goal, interest.lp_rule = paper"
        and t["versus"] == "interest.mode = lp, interest.lp_rule = paper"
        and t["metric"] == "learnable_goal_error_mm"
    )
    mine = [
        truth({"memory.mem_size": 0, "interest.mode": "random-goal"}, s)["learnable_goal_error_mm"]
        for s in range(3)
    ]
    lp = [
        truth({"memory.mem_size": 0, "interest.mode": "lp"}, s)["learnable_goal_error_mm"] for s in range(3)
    ]
    assert test["test"].startswith("paired t, 3 seeds")
    assert test["difference"] == pytest.approx(np.mean(mine) - np.mean(lp))
    assert test["p"] == pytest.approx(stats.ttest_rel(mine, lp).pvalue)
    assert test["sd_difference"] == pytest.approx(np.std(np.subtract(mine, lp), ddof=1))
    assert test["family"] == "interest, primary"
    primary = [t for t in tests if t["family"] == "interest, primary"]
    assert len(primary) == 2 * 5 * 4
    assert [t["q"] for t in primary] == pytest.approx(benjamini_hochberg([t["p"] for t in primary]))
    assert {t["family"] for t in tests if t["metric"] == "travel_mm"} == {"interest, secondary"}
    plan = seeds_for_power(test["sd_difference"], 10.0, 0.05 / len(primary))
    assert test["seeds_for_power"] == plan.seeds and test["planning_alpha"] == pytest.approx(0.05 / 40)
    # the same mode under another LP rule: the same runs here, so equal within every margin
    same = [
        t
        for t in tests
        if t["arm"] == "interest.mode = lp, interest.lp_rule = windowed"
        and t["versus"].startswith("interest.mode = lp")
    ]
    assert all(t["difference"] == pytest.approx(0) for t in same)
    assert all(t["tost_p"] == 0.0 and t["verdict"].startswith("as good") for t in same)
    markdown = (report_dir / "summary.md").read_text()
    assert "## When curiosity helps" in markdown and "### memory.mem_size = 2" in markdown
    assert "A random goal puts 0.5 of its choices off the learnable goals" in markdown
    assert "| interest, primary |" in markdown and "(± 10)" in markdown


def test_the_main_table_pairs_seeds_names_its_families_and_tests_goal_error(report):
    out, written, report_dir = report
    tests = written["comparisons"]
    memory = [
        t for t in tests if t["config"].startswith("mem_size-2") and t["versus"].startswith("mem_size-0")
    ]
    interest = [t for t in tests if "mode-random-goal" in t["config"] and "mode-lp" in t["versus"]]
    assert len(memory) == len(interest) == 4 * 7 and len(tests) == 8 * 7  # 7 statistics a comparison
    assert {t["family"] for t in memory} == {"memory"} and {t["family"] for t in interest} == {"interest"}
    assert all(t["test"].startswith("paired t, 3 seeds") for t in tests)
    for family in ("memory", "interest"):
        members = [t for t in tests if t["family"] == family]
        assert [t["q"] for t in members] == pytest.approx(
            benjamini_hochberg([t["p"] for t in members]), nan_ok=True
        )
    goal = [t for t in tests if t["statistic"] == "final_goal_error_mm"]
    assert goal and all(t["model"] == "inverse" and t["margin"] == 10.0 for t in goal)
    rows = {(row["config"], row["model"]): row for row in written["rows"]}
    row = rows[("mem_size-2_mode-lp_lp_rule-paper", "inverse")]
    fits = [ITERATIONS * (3 + seed) for seed in (0, 1, 2)]
    assert row["fits"]["mean"] == pytest.approx(np.mean(fits)) and row["samples"]["mean"] == 300
    markdown = (report_dir / "summary.md").read_text()
    assert "| samples | fits |" in markdown and "TOST p (± margin)" in markdown


def test_one_shared_seed_is_named_as_too_few_to_pair_not_as_none():
    row = compare({0: 0.8}, {0: 0.7}, margin=0.05)
    assert row["test"] == "Welch, 1 and 1 seeds (1 shared seed: too few to pair)"
    assert row["p"] is None or not np.isfinite(row["p"])
    assert compare({0: 0.8}, {1: 0.7}, margin=0.05)["test"] == "Welch, 1 and 1 seeds (no shared seeds)"


def test_configurations_that_share_no_seeds_are_compared_with_welch(tmp_path):
    grid = '[grid]\n"memory.mem_size" = [0, 2]\n'
    skip = {("mem_size-0", 2), ("mem_size-0", 3), ("mem_size-2", 0), ("mem_size-2", 1)}
    out = synthetic_sweep(tmp_path, grid, analysis="", seeds=(0, 1, 2, 3), skip=skip)
    written = write_report(out, tmp_path / "report")
    tests = written["comparisons"]
    assert tests and all(t["test"] == "Welch, 2 and 2 seeds (no shared seeds)" for t in tests)
    test = next(t for t in tests if t["statistic"] == "final_goal_error_mm")
    mine = [
        truth({"memory.mem_size": 2, "interest.mode": "lp"}, s)["learnable_goal_error_mm"] for s in (2, 3)
    ]
    theirs = [
        truth({"memory.mem_size": 0, "interest.mode": "lp"}, s)["learnable_goal_error_mm"] for s in (0, 1)
    ]
    # the main table's goal error is over all four goals: two at the learnable error, two 375 mm off
    assert test["difference"] == pytest.approx((np.mean(mine) - np.mean(theirs)) / 2)
    assert test["sd_difference"] is None and test["p"] is not None
    names = {Path(p).name for p in written["figures"]}
    assert {"mse_by_mem_size.png", "goal_choices_mem_size-0.png", "with_memory_explored.png"} <= names
    assert (tmp_path / "report" / "goal_choices_mem_size-2.png").stat().st_size > 10_000


def test_an_archive_gives_the_same_report_and_its_records_are_small(report, tmp_path):
    out, written, _ = report
    spec = load_sweep(out.parent / "sweep.toml")
    archive = tmp_path / "archive"
    prepare_sweep_dir(spec, archive)
    assert archive_runs(plan(spec, out), archive, progress=False) == {
        "archived": 24,
        "already": 0,
        "unfinished": 0,
    }
    assert archive_runs(plan(spec, out), archive, progress=False)["already"] == 24
    record = archive / "mem_size-0_mode-lp_lp_rule-paper" / "seed-1"
    assert sorted(p.name for p in record.iterdir()) == [
        "config.toml",
        "evaluation.npz",
        "slot.json",
        "summary.json",
    ]
    with np.load(record / EVALUATION) as arrays:
        assert not any(key.startswith("sample_") for key in arrays.files)
        assert {"eval_fits", "eval_samples", "goal_class", "test_learnable", "it_command"} <= set(
            arrays.files
        )
        np.testing.assert_array_equal(
            arrays["eval_fits"], np.arange(EVALUATIONS) * 10 * 2
        )  # 2 fits an iteration
    from_archive = write_report(archive, tmp_path / "report", with_figures=False)
    for key in ("rows", "comparisons", "modalities", "curiosity"):
        assert json.dumps(from_archive[key]) == json.dumps(written[key]), key
    assert from_archive["figures"] == []


def test_a_long_run_s_record_stays_small(tmp_path):
    """A 5000-iteration run with 101 evaluations, 9 goals and 50 test images: under 300 kB."""
    rng = np.random.default_rng(0)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    n, e, g, t = 5000, 101, 9, 50
    np.savez(
        run_dir / "metrics.npz",
        it_goal=rng.integers(0, g, n),
        it_goal_random=rng.random(n) < 0.1,
        it_command=rng.random((n, 2)),
        it_command_random=rng.random(n) < 0.1,
        it_fits=rng.integers(0, 5, n),
        it_lp=rng.random((n, g)),
        sample_iteration=np.repeat(np.arange(n), 50),
        sample_position_mm=rng.random((n * 50, 2)) * 750,
        eval_iteration=np.arange(e) * 50,
        eval_forward_mse=rng.random(e),
        eval_inverse_mse=rng.random(e),
        eval_forward_sq_error=rng.random((e, t)),
        eval_inverse_sq_error=rng.random((e, t)),
        eval_goal_prediction=rng.random((e, g, 2)),
        eval_som_code=rng.random((e, g, 32)),
    )
    np.savez(
        run_dir / "setup.npz",
        goal_position_mm=rng.random((g, 2)) * 750,
        goal_gray=rng.integers(0, 255, (g, 64, 64), np.uint8),
        test_position_mm=rng.random((t, 2)) * 750,
        test_code=rng.random((t, 32)),
        workspace_mm=np.array([0.0, 750.0]),
    )
    (run_dir / "config.toml").write_text("")
    (run_dir / "summary.json").write_text("{}")
    from agent.runs.archive import archive_run

    archive_run(PlannedRun({}, 0, RunConfig(), run_dir), tmp_path / "record")
    size = (tmp_path / "record" / EVALUATION).stat().st_size
    assert size < 300_000, size
    assert "eval_som_code" not in compact_record(run_dir) and "goal_gray" not in compact_record(run_dir)


def test_a_fits_budget_shares_the_nominal_grid_and_refuses_seeds_off_it():
    first, second = np.array([0, 52, 101, 150]), np.array([0, 50, 103, 151])
    axis, exact = shared_axis([first, second], step=50)
    assert exact and axis.tolist() == [0, 50, 100, 150]
    with pytest.raises(ValueError, match="other nominal points"):
        shared_axis([first, np.array([0, 50, 160, 200])], step=50)
    ended, exact = shared_axis([np.array([0, 52, 101, 163]), np.array([0, 50, 103, 161])], step=50, end=160)
    assert exact and ended.tolist() == [0, 50, 100, 160]  # the last at the budget's end, 160
    mean, exact = shared_axis([first, second])
    assert not exact and mean.tolist() == [0, 51, 102, 150.5]


def test_the_report_computes_every_metric_an_analysis_can_name():
    assert set(RUN_METRICS) == set(METRICS)


@pytest.mark.parametrize(
    "change, message",
    [
        (("alpha = 0.05", "alpha = 1.5"), r"analysis\.alpha = 1\.5"),
        (("alpha = 0.05", "alpah = 0.05"), r"unknown key\(s\) analysis\.alpah"),
        (
            ('secondary = ["travel_mm"]', 'secondary = ["speed"]'),
            "analysis.secondary: unknown metric 'speed'",
        ),
        (
            ('arms = ["interest.mode", "interest.lp_rule"]', 'arms = ["interest.gain"]'),
            "analysis.arms: 'interest.gain'",
        ),
        (
            ('"interest.mode" = "lp", "interest.lp_rule"', '"interest.mode" = "lq", "interest.lp_rule"'),
            "analysis.reference: interest.mode = 'lq'",
        ),
        (("travel_mm = 5.0", "travel_mm = -1"), r"analysis\.margins\.travel_mm = -1"),
        (("travel_mm = 5.0", "travel_mm = inf"), r"analysis\.margins\.travel_mm = inf: .*finite"),
        (("travel_mm = 5.0", "travel_mm = nan"), r"analysis\.margins\.travel_mm = nan"),
        (("travel_mm = 5.0", "travel_mm = 0"), r"analysis\.margins\.travel_mm = 0"),
        (
            ("travel_mm = 5.0", "travel_mm = 1e9"),
            r"analysis\.margins\.travel_mm = 1e\+09: .*mm, so a margin above 1000",
        ),
        (
            ("off_learnable_goal_share = 0.05", "off_learnable_goal_share = 1.5"),
            r"analysis\.margins\.off_learnable_goal_share = 1\.5: .*a share or an R², so a margin above 1 ",
        ),
        (
            ("learnable_inverse_r2 = 0.05", "learnable_inverse_r2 = 2"),
            r"learnable_inverse_r2 = 2: .*an R², so a margin above 1 ",
        ),
        (("learnable_forward_r2 = 0.05\n", ""), "analysis.margins lacks learnable_forward_r2"),
        (
            ("[analysis.margins]", '[analysis.families]\n"world.dose" = "options"\n[analysis.margins]'),
            r"analysis\.families\.world\.dose: not a grid key",
        ),
    ],
)
def test_a_bad_analysis_table_is_refused_naming_its_key(tmp_path, change, message):
    old, new = change
    assert old in ANALYSIS
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'base = "paper"\nseeds = [0]\n{GRID}\n{ANALYSIS.replace(old, new)}')
    with pytest.raises(ValueError, match=message) as error:
        load_sweep(sweep)
    assert str(sweep) in str(error.value)


def test_the_analysis_is_recorded_in_sweep_json_and_a_changed_one_is_refused(tmp_path):
    reordered = ANALYSIS.replace(
        'baseline = { "interest.mode" = "random-goal", "interest.lp_rule" = "paper" }',
        'baseline = { "interest.lp_rule" = "paper", "interest.mode" = "random-goal" }',
    )
    assert reordered != ANALYSIS
    out = synthetic_sweep(tmp_path, analysis=reordered, seeds=(0,))
    baseline = json.loads((out / "sweep.json").read_text())["sweep"]["analysis"]["baseline"]
    assert list(baseline) == ["interest.mode", "interest.lp_rule"]  # in the arms' order, as labelled
    record = json.loads((out / "sweep.json").read_text())["sweep"]["analysis"]
    assert list(record["reference"].items()) == [("interest.mode", "lp"), ("interest.lp_rule", "paper")]
    assert record["margins"]["learnable_goal_error_mm"] == 10.0
    changed = tmp_path / "changed.toml"
    changed.write_text((tmp_path / "sweep.toml").read_text().replace("travel_mm = 5.0", "travel_mm = 6.0"))
    with pytest.raises(ValueError, match=r"the \[analysis\] table differs from the one .* pre-registered"):
        prepare_sweep_dir(load_sweep(changed), out)
    changed.write_text((tmp_path / "sweep.toml").read_text().replace("iterations = 100", "iterations = 90"))
    with pytest.raises(ValueError, match="different sweep"):
        prepare_sweep_dir(load_sweep(changed), out)


def lettuce_agent(*args: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-c", "from agent.cli.main import main; main()", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=300)


def test_the_archive_command_and_a_report_of_the_archive(report, tmp_path):
    out, _, report_dir = report
    archive = tmp_path / "archive"
    done = lettuce_agent("archive", str(out), str(archive), "-q")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"{archive}: 24 archived, 0 already there, 0 not finished"
    shown = lettuce_agent("report", str(archive), "-o", str(tmp_path / "report"), "--tables-only")
    assert shown.returncode == 0, shown.stderr
    assert (tmp_path / "report" / "summary.md").read_text() == (report_dir / "summary.md").read_text()


def test_archiving_a_folder_that_is_no_sweep_is_one_line_and_writes_nothing(tmp_path):
    done = lettuce_agent("archive", str(tmp_path), str(tmp_path / "archive"))
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "holds no sweep.json" in done.stderr and not (tmp_path / "archive").exists()


def test_an_archive_folder_that_holds_something_else_is_refused_before_anything_is_written(tmp_path):
    from agent.runs.sweep import run_sweep

    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'base = "paper"\nseeds = [0]\n{GRID}\n{ANALYSIS}')
    archive = tmp_path / "archive"
    archive.mkdir()
    (archive / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match=f"{archive} is not empty and holds no sweep.json"):
        run_sweep(load_sweep(sweep), tmp_path / "runs", progress=False, archive=archive)
    assert not (tmp_path / "runs").exists() and sorted(archive.iterdir()) == [archive / "notes.txt"]


def test_the_shipped_curiosity_sweep_takes_an_analysis_of_its_arm_tables(tmp_path):
    shipped = Path(__file__).parents[1] / "agent" / "sweeps" / "curiosity-default-bed.toml"
    spec = load_sweep(shipped)
    assert spec.analysis.arms == ("interest.mode", "interest.lp_rule") and "arm" in spec.grid
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        shipped.read_text().replace(
            'baseline = { "interest.mode" = "random-goal", "interest.lp_rule" = "paper" }',
            'baseline = { "interest.mode" = "random-goal", "interest.lp_rule" = "sgd" }',
        )
    )
    with pytest.raises(ValueError, match=r"analysis\.baseline: interest\.lp_rule = 'sgd' is not in grid"):
        load_sweep(sweep)


def test_recovery_after_growth_counts_from_the_change_to_the_error_before_it():
    from agent.results.run_metrics import recovery_iterations

    iterations = np.arange(11) * 10
    error_mm = np.where(iterations < 50, 40.0, 100.0)
    error_mm[iterations >= 70] = 42.0  # within 10 % of 40 from iteration 70: 20 after the change
    prediction = np.zeros((11, 2, 2))
    prediction[:, 0, 0] = error_mm / 750.0  # goal 0 (changed) at (0, 0); goal 1 (unchanged) exact
    prediction[:, 1] = 0.5
    record = {
        "eval_iteration": iterations,
        "eval_goal_prediction": prediction,
        "goal_position_mm": np.array([[0.0, 0.0], [375.0, 375.0]]),
        "workspace_mm": np.array([0.0, 750.0]),
        "growth_iteration": np.array([50]),
        "growth_goal_changed": np.array([[True, False]]),
    }
    assert recovery_iterations(record) == 20.0
    assert recovery_iterations({k: v for k, v in record.items() if not k.startswith("growth_")}) is None
    record["eval_goal_prediction"] = np.where(iterations[:, None, None] >= 50, prediction * 3, prediction)
    assert recovery_iterations(record) is None  # never back within 10 %


def test_figures_pivot_over_the_grid_s_axes_and_take_list_values(tmp_path):
    """A grid of two table axes (a condition holding a list value, as a growth schedule does,
    and an arm): one figure per axis and value of the other, a curve per option."""
    grid = """
[grid]
world = [
  { "memory.mem_size" = 0, "growth.at" = [] },
  { "memory.mem_size" = 2, "growth.at" = [30, 60] },
]
arm = [
  { "interest.mode" = "lp", "interest.lp_rule" = "paper" },
  { "interest.mode" = "random-goal", "interest.lp_rule" = "paper" },
]
"""
    out = synthetic_sweep(tmp_path, grid, analysis="", seeds=(0, 1))
    written = write_report(out, tmp_path / "report")
    pivots = sorted(Path(p).name for p in written["figures"] if Path(p).name.startswith("mse_by_"))
    worlds = [name for name in pivots if name.startswith("mse_by_arm_at_")]
    arms = [name for name in pivots if name.startswith("mse_by_world_at_")]
    assert len(worlds) == 2 and len(arms) == 2 and len(pivots) == 4
    assert "mse_by_world_at_mode-lp_lp_rule-paper.png" in arms
    assert any(name.startswith("mse_by_arm_at_mem_size-2_at-") for name in worlds)


def test_the_share_on_changed_goals_counts_choices_from_the_bed_s_first_change():
    from agent.results.run_metrics import changed_goal_share, goal_kinds, random_changed_goal_share

    it_goal = np.array([0] * 50 + [0] * 20 + [1] * 25 + [3] * 5)  # 100 iterations of 4 goals
    record = {
        "it_goal": it_goal,
        "goal_position_mm": np.zeros((4, 2)),
        "growth_iteration": np.array([50, 80]),
        # goal 0 changed by the first change, goal 3 by the second: both count from iteration 50
        "growth_goal_changed": np.array([[True, False, False, False], [True, False, False, True]]),
    }
    assert changed_goal_share(record) == pytest.approx((20 + 5) / 50)
    assert random_changed_goal_share(record) == pytest.approx(2 / 4)
    assert goal_kinds(record).tolist() == [3, 0, 0, 3]  # the figure's marker: changed by growth
    unchanged = {key: value for key, value in record.items() if not key.startswith("growth_")}
    assert changed_goal_share(unchanged) is None and random_changed_goal_share(unchanged) is None
    assert "changed_goal_share" in METRICS and RUN_METRICS["changed_goal_share"].higher_is_better


def _add_growth(run_dir: Path, changed: np.ndarray) -> None:
    """Give a synthetic run's metrics a bed change at iteration 50 that altered ``changed`` goals."""
    metrics = dict(np.load(run_dir / "metrics.npz"))
    metrics["growth_iteration"] = np.array([50])
    metrics["growth_goal_changed"] = changed[None]
    np.savez(run_dir / "metrics.npz", **metrics)


def test_exploratory_metrics_are_tested_in_a_family_of_their_own_where_they_apply(tmp_path):
    out = synthetic_sweep(tmp_path)
    for run_dir in out.glob("mem_size-2_*/seed-*"):
        _add_growth(run_dir, np.array([True, False, False, False]))
    planned = write_report(out, tmp_path / "planned", with_figures=False)["curiosity"]
    written = write_report(
        out, tmp_path / "report", with_figures=False, exploratory={"changed_goal_share": 0.05}
    )
    section = written["curiosity"]
    added = [t for t in section["tests"] if t["metric"] == "changed_goal_share"]
    # only the condition whose runs changed; 5 questions there
    assert len(added) == 5 and {t["condition"] for t in added} == {"memory.mem_size = 2"}
    assert {t["family"] for t in added} == {"interest, exploratory"} and {t["margin"] for t in added} == {
        0.05
    }
    assert [t["q"] for t in added] == pytest.approx(benjamini_hochberg([t["p"] for t in added]), nan_ok=True)
    # the pre-registered families and their q values are untouched
    assert [t for t in section["tests"] if t["metric"] != "changed_goal_share"] == planned["tests"]
    lp = next(
        row
        for row in section["arms"]
        if row["condition"] == "memory.mem_size = 2"
        and row["arm"] == "interest.mode = lp, interest.lp_rule = paper"
    )
    # lp's runs put their first `off` choices on goal 2 and the rest on goal 0, the changed one
    known = [truth({"memory.mem_size": 2, "interest.mode": "lp"}, s) for s in (0, 1, 2)]
    expected = [
        min(1.0, (ITERATIONS - round(k["off_learnable_goal_share"] * ITERATIONS)) / 50) for k in known
    ]
    assert lp["changed_goal_share"]["mean"] == pytest.approx(np.mean(expected))
    assert lp["random_changed_goal_share"] == pytest.approx(0.25)
    markdown = (tmp_path / "report" / "summary.md").read_text()
    assert "Exploratory (named when the report was drawn, not pre-registered): changed_goal_share" in markdown


@pytest.mark.parametrize(
    "given, message",
    [
        ("speed", "not a metric; choose from .*changed_goal_share"),
        ("travel_mm=wide", "the margin = nan: give a finite margin > 0"),
        ("changed_goal_share=3", "the margin = 3: changed_goal_share is a share or an R²"),
    ],
)
def test_a_bad_exploratory_metric_is_refused_naming_it(report, tmp_path, given, message):
    out, _, _ = report
    done = lettuce_agent("report", str(out), "-o", str(tmp_path / "report"), "--exploratory", given)
    assert done.returncode == 2, done.stderr
    assert re.search(f"--exploratory {given}: {message}", done.stderr), done.stderr
    assert not (tmp_path / "report").exists()


def test_a_report_of_some_of_the_seeds_reads_only_those(report, tmp_path):
    out, written, _ = report
    some = write_report(out, tmp_path / "some", with_figures=False, seeds=(0, 2))
    assert {row["seeds"] for row in some["curiosity"]["arms"]} == {2}
    assert {t["test"] for t in some["curiosity"]["tests"]} == {"paired t, 2 seeds, t interval"}
    assert "seeds 0, 2 of 0, 1, 2" in (tmp_path / "some" / "summary.md").read_text()
    done = lettuce_agent("report", str(out), "-o", str(tmp_path / "bad"), "--seeds", "0", "--seeds", "7")
    assert done.returncode == 2 and "--seeds 7: not a seed of the sweep (0, 1, 2)" in done.stderr, done.stderr
    assert not (tmp_path / "bad").exists()


def test_an_arm_s_metric_undefined_for_some_seeds_says_how_many_it_averages(tmp_path):
    """A run where a metric is undefined (a change never recovered from, a run without the
    change) drops out of that metric's mean: the table says of how many seeds it is."""
    out = synthetic_sweep(tmp_path)
    for run_dir in out.glob("mem_size-2_*/seed-*"):
        if not ("mode-lp_lp_rule-paper" in str(run_dir) and run_dir.name == "seed-2"):
            _add_growth(run_dir, np.array([True, False, False, False]))
    written = write_report(
        out, tmp_path / "report", with_figures=False, exploratory={"changed_goal_share": 0.05}
    )
    rows = {
        row["arm"]: row for row in written["curiosity"]["arms"] if row["condition"] == "memory.mem_size = 2"
    }
    lp = rows["interest.mode = lp, interest.lp_rule = paper"]
    assert lp["seeds"] == 3 and lp["changed_goal_share"]["n"] == 2
    assert rows["interest.mode = random-goal, interest.lp_rule = paper"]["changed_goal_share"]["n"] == 3
    lines = (tmp_path / "report" / "summary.md").read_text().splitlines()
    table_rows = [
        line for line in lines if line.startswith("| interest.mode = lp, interest.lp_rule = paper | 3 |")
    ]
    assert len(table_rows) == 2  # one per condition
    assert sum("(2 of 3 seeds)" in line for line in table_rows) == 1
    assert not any(
        "of 3 seeds)" in line for line in lines if line.startswith("| interest.mode = random-goal")
    )


SHIPPED_ARCHIVES = Path(__file__).resolve().parents[1] / "docs" / "results" / "runs"


def test_a_changed_key_that_no_run_reads_does_not_block_extending_an_archive(tmp_path):
    out = synthetic_sweep(tmp_path, seeds=(0,))
    spec = load_sweep(tmp_path / "sweep.toml")
    record = json.loads((out / "sweep.json").read_text())
    # the Grbl driver's default and an online CAE's rate, neither read by these runs
    record["base_config"]["simulator"]["machine_space"] = "negative"
    record["base_config"]["cae"]["online_lr"] = 0.5
    (out / "sweep.json").write_text(json.dumps(record))
    before = (out / "sweep.json").read_bytes()
    prepare_sweep_dir(spec, out)
    assert (out / "sweep.json").read_bytes() == before  # the sweep's own record is kept as it began
    record["base_config"]["models"]["lr"] = 0.5  # this one changes what the runs compute
    (out / "sweep.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"models\.lr \(was 0\.5, now 0\.0014\)"):
        prepare_sweep_dir(spec, out)


@pytest.mark.parametrize("name", ["curiosity-default-bed", "curiosity-worlds"])
def test_the_readme_s_commands_extending_the_shipped_archives_accept_them(name, tmp_path):
    archive = SHIPPED_ARCHIVES / name
    before = (archive / "sweep.json").read_bytes()
    result = lettuce_agent("sweep", name, "-o", str(tmp_path / "out"), "--archive", str(archive), "--dry-run")
    assert result.returncode == 0, result.stderr
    assert (archive / "sweep.json").read_bytes() == before
    records = len(list(archive.glob("*/seed-*/summary.json")))
    assert f"0 to run, {records} in the archive" in result.stdout
    assert not (tmp_path / "out").exists()


ARMS_ONLY = '[grid]\n"memory.mem_size" = [2]\n"interest.mode" = ["lp", "random-goal"]\n'


@pytest.fixture
def archived(tmp_path):
    """A sweep folder of 4 synthetic runs (2 arms x seeds 0, 1) and its archive."""
    out = synthetic_sweep(tmp_path, grid=ARMS_ONLY, analysis="", seeds=(0, 1))
    spec = load_sweep(tmp_path / "sweep.toml")
    archive = tmp_path / "archive"
    prepare_sweep_dir(spec, archive)
    assert archive_runs(plan(spec, out), archive, progress=False)["archived"] == 4
    return spec, out, archive


def _replace_record(source: Path, target: Path) -> None:
    for path in source.iterdir():
        (target / path.name).write_bytes(path.read_bytes())


@pytest.mark.parametrize("legacy", [False, True], ids=["with-slot", "records-without-slot"])
@pytest.mark.parametrize(
    "source, target, message",
    [
        (
            "mem_size-2_mode-lp/seed-0",
            "mem_size-2_mode-random-goal/seed-0",
            r"interest\.mode = 'lp' \(its folder's: 'random-goal'\)",
        ),
        ("mem_size-2_mode-lp/seed-0", "mem_size-2_mode-lp/seed-1", r"seed = 0 \(its folder's: 1\)"),
    ],
)
def test_a_record_in_another_run_s_slot_is_refused_naming_it(
    archived, tmp_path, legacy, source, target, message
):
    spec, out, archive = archived
    if legacy:  # as the records archived before slots were written: checked through their config
        for slot in archive.glob("*/seed-*/slot.json"):
            slot.unlink()
    else:
        message = r"slot\.json is the record of 'mem_size-2_mode-lp' seed 0 of sweep '[0-9a-f]+', not of"
    _replace_record(archive / source, archive / target)
    with pytest.raises(ValueError, match=message) as error:
        write_report(archive, tmp_path / "report", with_figures=False)
    assert str(archive / target) in str(error.value)
    with pytest.raises(ValueError, match=message):  # nor does a sweep take it for archived
        archive_runs(plan(spec, out), archive, progress=False)
    _replace_record(out / source, out / target)  # a run folder moved in a sweep folder
    with pytest.raises(ValueError, match=r"config\.toml is the config of another run") as error:
        write_report(out, tmp_path / "report", with_figures=False)
    assert str(out / target) in str(error.value)


def _rewrite_evaluation(record: Path, change) -> None:
    with np.load(record / EVALUATION) as data:
        arrays = {key: data[key] for key in data.files}
    change(arrays)
    np.savez(record / EVALUATION, **arrays)


@pytest.mark.parametrize(
    "damage, message",
    [
        (
            lambda a: a.update(it_goal=a["it_goal"][:10]),
            r"it_goal has 10 entries for the 100 iterations .*truncated",
        ),
        (lambda a: a.pop("eval_forward_mse"), r"has no array 'eval_forward_mse'"),
        (lambda a: a["eval_inverse_mse"].__setitem__(3, np.nan), r"eval_inverse_mse holds NaN"),
        (
            lambda a: a["eval_goal_prediction"].__setitem__((2, 1, 0), np.inf),
            r"eval_goal_prediction holds NaN",
        ),
    ],
    ids=["truncated-it_goal", "missing-array", "nan", "inf"],
)
def test_a_damaged_record_is_refused_naming_its_file_and_archived_again(archived, tmp_path, damage, message):
    spec, out, archive = archived
    record = archive / "mem_size-2_mode-random-goal" / "seed-1"
    _rewrite_evaluation(record, damage)
    with pytest.raises(ValueError, match=message) as error:
        write_report(archive, tmp_path / "report", with_figures=False)
    assert str(record / EVALUATION) in str(error.value)
    # a damaged record is not archived: the sweep archives (or runs) it again
    assert archive_runs(plan(spec, out), archive, progress=False) == {
        "archived": 1,
        "already": 3,
        "unfinished": 0,
    }
    write_report(archive, tmp_path / "report", with_figures=False)


def test_truncated_record_files_are_errors_naming_them_and_are_archived_again(archived, tmp_path):
    spec, out, archive = archived
    summary = archive / "mem_size-2_mode-lp" / "seed-0" / "summary.json"
    summary.write_bytes(summary.read_bytes()[:20])
    with pytest.raises(ValueError, match=f"{summary} cannot be read"):
        write_report(archive, tmp_path / "report", with_figures=False)
    evaluation = archive / "mem_size-2_mode-lp" / "seed-1" / EVALUATION
    evaluation.write_bytes(evaluation.read_bytes()[:500])
    assert archive_runs(plan(spec, out), archive, progress=False) == {
        "archived": 2,
        "already": 2,
        "unfinished": 0,
    }
    write_report(archive, tmp_path / "report", with_figures=False)
    (out / "mem_size-2_mode-lp" / "seed-0" / "summary.json").write_text('{"samples": 3')  # and a run folder's
    with pytest.raises(
        ValueError, match=f"{out / 'mem_size-2_mode-lp' / 'seed-0' / 'summary.json'} cannot be read"
    ):
        write_report(out, tmp_path / "report", with_figures=False)


@pytest.mark.parametrize(
    "tamper, message",
    [
        (
            lambda a: a["margins"].update(learnable_goal_error_mm=1e9),
            r"analysis\.margins\.learnable_goal_error_mm = 1e\+?0?9",
        ),
        (
            lambda a: a["primary"].append("speed"),
            "analysis.primary: unknown metric 'speed'; the metrics are off_learnable",
        ),
        (
            lambda a: a["margins"].update(speed=0.1),
            r"analysis\.margins\.speed: not a primary or secondary metric",
        ),
        (lambda a: a.update(alpha=float("nan")), r"analysis\.alpha = nan"),
    ],
    ids=["huge-margin", "unknown-metric", "unknown-margin", "nan-alpha"],
)
def test_a_tampered_analysis_in_sweep_json_is_refused_naming_the_file(tmp_path, tamper, message):
    out = synthetic_sweep(tmp_path, seeds=(0,))
    record = json.loads((out / "sweep.json").read_text())
    tamper(record["sweep"]["analysis"])
    (out / "sweep.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match=message) as error:
        write_report(out, tmp_path / "report", with_figures=False)
    assert str(out / "sweep.json") in str(error.value)


def test_the_margin_ceilings_follow_the_metrics_units():
    from agent.runs.analysis_plan import margin_ceiling

    ceilings = {"share": 1.0, "R²": 1.0, "mm": 1000.0}
    for name, metric in RUN_METRICS.items():
        assert margin_ceiling(name) == ceilings.get(metric.unit, math.inf), name


def test_run_figures_of_a_sweep_without_a_memory_axis_are_named_after_their_configuration(tmp_path):
    """Every arm with the same memory: ``with_memory_`` would name no choice of the sweep."""
    grid = """
[grid]
arm = [
  { "memory.mem_size" = 2, "interest.mode" = "lp" },
  { "memory.mem_size" = 2, "interest.mode" = "random-goal" },
]
"""
    out = synthetic_sweep(tmp_path, grid, analysis="", seeds=(0,))
    names = {Path(p).name for p in write_report(out, tmp_path / "report")["figures"]}
    assert {"mem_size-2_mode-lp_explored.png", "mem_size-2_mode-lp_mse.png"} <= names
    assert not [name for name in names if "memory" in name]
