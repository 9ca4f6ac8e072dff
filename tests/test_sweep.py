"""Sweeps and their report: pool vs Ray identity, resume after a kill, table = metrics, bad input."""

from __future__ import annotations

import ipaddress
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from agent.results.report import area_under_curve, write_report
from agent.runs.planned_runs import input_key
from agent.runs.sweep import load_sweep, plan, run_sweep


def write_sweep(path, assets, iterations=100, extra=""):
    path.write_text(
        f"""
base = "paper"
seeds = [0, 1]
[grid]
"memory.mem_size" = [0, 2]
[set]
iterations = {iterations}
"simulator.kind" = "live"
"simulator.spacing_mm" = 100.0
"data.images" = "{assets / "images.npz"}"
"cae.checkpoint" = "{assets / "cae" / "cae.pt"}"
"loop.metrics_every" = 25
"loop.checkpoint_every" = 25
{extra}
"""
    )
    return path


def run_dirs(out):
    return sorted(p.parent for p in out.glob("*/seed-*/config.toml"))


def metrics(run_dir):
    with np.load(run_dir / "metrics.npz") as data:
        return {key: data[key] for key in data.files}


@pytest.fixture(scope="module")
def pool_sweep(assets, tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    spec = load_sweep(write_sweep(root / "tiny.toml", assets))
    outcomes = run_sweep(spec, root / "pool", workers=2, progress=False)
    assert sorted(outcomes.values()) == ["ran"] * 4
    return root


def test_pool_and_ray_sweeps_write_identical_runs(pool_sweep):
    spec = load_sweep(pool_sweep / "tiny.toml")
    run_sweep(spec, pool_sweep / "ray", use_ray=True, progress=False)
    pool_runs, ray_runs = run_dirs(pool_sweep / "pool"), run_dirs(pool_sweep / "ray")
    assert [p.relative_to(pool_sweep / "pool") for p in pool_runs] == [
        p.relative_to(pool_sweep / "ray") for p in ray_runs
    ]
    assert len(pool_runs) == 4
    for pool_run, ray_run in zip(pool_runs, ray_runs, strict=True):
        assert (pool_run / "config.toml").read_text() == (ray_run / "config.toml").read_text()
        a, b = metrics(pool_run), metrics(ray_run)
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{pool_run.name}: {key}")


def test_seeds_differ_and_memory_changes_the_result(pool_sweep):
    out = pool_sweep / "pool"
    seed0, seed1 = metrics(out / "mem_size-2" / "seed-0"), metrics(out / "mem_size-2" / "seed-1")
    assert not np.array_equal(seed0["eval_forward_mse"], seed1["eval_forward_mse"])
    no_memory = metrics(out / "mem_size-0" / "seed-0")
    assert not np.array_equal(seed0["eval_forward_mse"], no_memory["eval_forward_mse"])


def test_report_writes_figures_and_a_table_equal_to_the_metrics(pool_sweep, tmp_path):
    written = write_report(pool_sweep / "pool", tmp_path / "report")
    for name in written["figures"]:
        assert os.path.getsize(name) > 5000
    assert (tmp_path / "report" / "mse_by_mem_size.png").is_file()
    assert {p.rsplit("/", 1)[-1] for p in written["figures"]} >= {
        "with_memory_explored.png",
        "without_memory_goal_predictions.png",
        "with_memory_learning_progress.png",
    }
    table = json.loads((tmp_path / "report" / "summary.json").read_text())
    rows, tests = table["configurations"], table["comparisons"]
    assert len(rows) == 4  # 2 configurations x forward/inverse
    for row in rows:
        runs = [metrics(pool_sweep / "pool" / row["config"] / f"seed-{s}") for s in (0, 1)]
        finals = [m[f"eval_{row['model']}_mse"][-1] for m in runs]
        assert row["final_mse"]["mean"] == pytest.approx(np.mean(finals))
        assert row["final_mse"]["sd"] == pytest.approx(np.std(finals, ddof=1))
        r2 = [m[f"eval_{row['model']}_r2"] for m in runs]  # as the runs logged them
        assert row["final_r2"]["mean"] == pytest.approx(np.mean([c[-1] for c in r2]))
        mean_r2 = [area_under_curve(m["eval_iteration"], c) for m, c in zip(runs, r2, strict=True)]
        assert row["mean_r2"]["mean"] == pytest.approx(np.mean(mean_r2))
        assert row["roughness"]["mean"] == pytest.approx(np.mean([np.abs(np.diff(c)).mean() for c in r2]))
        finals = [c[-1] for c in r2]  # 2 seeds: the t interval, mean +- t(0.975, 1) * sd / sqrt(2)
        half = 12.7062047 * np.std(finals, ddof=1) / np.sqrt(2)
        assert row["final_r2"]["ci95"] == pytest.approx((np.mean(finals) - half, np.mean(finals) + half))
        summaries = [
            json.loads((pool_sweep / "pool" / row["config"] / f"seed-{s}" / "summary.json").read_text())
            for s in (0, 1)
        ]
        assert row["samples"]["mean"] == pytest.approx(np.mean([s["samples"] for s in summaries]))
        assert row["fits"]["mean"] == pytest.approx(np.mean([s["fits"] for s in summaries]))
        assert (row["goal_error_mm"] is None) == (row["model"] == "forward")
        loop = [
            sum(
                json.loads((pool_sweep / "pool" / row["config"] / f"seed-{s}" / "summary.json").read_text())[
                    "seconds_by_part_all_sessions"
                ].values()
            )
            for s in (0, 1)
        ]
        assert (row["loop_seconds_min"], row["loop_seconds_max"]) == (min(loop), max(loop))
        spreads = []  # the entropy of the samples' 50 mm cells over its most, counted by hand
        for m in runs:
            cells = [(int(x // 50), int(y // 50)) for x, y in np.minimum(m["sample_position_mm"], 749.9)]
            shares = np.array([cells.count(c) for c in set(cells)]) / len(cells)
            spreads.append(-(shares * np.log(shares)).sum() / np.log(225))
        assert row["spread"]["mean"] == pytest.approx(np.mean(spreads)) and 0 < min(spreads) < 1
    # mem_size 2 against mem_size 0: 2 models x 3 statistics and the goal error, paired over
    # the seeds both ran, each with p and BH q >= p in the memory family.
    assert len(tests) == 7
    assert {(t["config"], t["versus"], t["family"]) for t in tests} == {
        ("mem_size-2", "mem_size-0", "memory")
    }
    for t in tests:
        assert t["test"] == "paired t, 2 seeds, t interval"
        assert 0.0 <= t["p"] <= t["q"] <= 1.0 and t["margin"] > 0 and 0.0 <= t["tost_p"] <= 1.0
    goal = next(t for t in tests if t["statistic"] == "final_goal_error_mm")
    errors = {
        c: [metrics(pool_sweep / "pool" / c / f"seed-{s}")["eval_goal_error_mm"][-1] for s in (0, 1)]
        for c in ("mem_size-0", "mem_size-2")
    }
    from scipy import stats

    assert goal["p"] == pytest.approx(stats.ttest_rel(errors["mem_size-2"], errors["mem_size-0"]).pvalue)
    assert (tmp_path / "report" / "goal_choices_mem_size-2.png").stat().st_size > 5000
    assert "mem_size-2 | forward" in (tmp_path / "report" / "summary.md").read_text()


def test_a_sweep_archives_its_runs_and_skips_them_where_their_folders_are_gone(
    pool_sweep, tmp_path, monkeypatch
):
    import shutil

    spec = load_sweep(pool_sweep / "tiny.toml")
    out, archive = tmp_path / "runs", tmp_path / "archive"
    shutil.copytree(pool_sweep / "pool", out)
    outcomes = run_sweep(spec, out, workers=1, progress=False, archive=archive)
    assert sorted(outcomes.values()) == ["skipped"] * 4  # finished: archived as they are
    records = sorted(p.parent for p in archive.glob("*/seed-*/evaluation.npz"))
    assert [p.relative_to(archive) for p in records] == [p.relative_to(out) for p in run_dirs(out)]
    for record in records:
        assert sum(f.stat().st_size for f in record.iterdir()) < 300_000
    prepared = []
    monkeypatch.setattr("agent.runs.sweep.prepare_shared_inputs", prepared.append)
    elsewhere = tmp_path / "new-machine"
    outcomes = run_sweep(spec, elsewhere, workers=1, progress=False, archive=archive)
    assert sorted(outcomes.values()) == ["archived"] * 4 and prepared == [[]]
    assert not list(elsewhere.glob("*/seed-*"))  # nothing was run again
    from_runs = write_report(out, tmp_path / "report-runs", with_figures=False)
    from_archive = write_report(archive, tmp_path / "report-archive", with_figures=False)
    for key in ("rows", "comparisons", "modalities"):
        assert json.dumps(from_archive[key]) == json.dumps(from_runs[key]), key


def test_a_fits_budget_sweep_with_an_analysis_reports_on_the_nominal_fits_grid(assets, tmp_path):
    path = write_sweep(tmp_path / "fair.toml", assets, iterations=400)
    text = path.read_text().replace('"memory.mem_size" = [0, 2]', '"interest.mode" = ["lp", "random-goal"]')
    path.write_text(
        text.replace('"loop.metrics_every" = 25', '"loop.metrics_every" = 20\n"memory.mem_size" = 2')
        + """
"loop.budget" = "fits"
"loop.budget_amount" = 50
[analysis]
primary = ["learnable_goal_error_mm", "learnable_inverse_r2"]
secondary = ["travel_mm"]
arms = ["interest.mode"]
reference = { "interest.mode" = "lp" }
baseline = { "interest.mode" = "random-goal" }
[analysis.margins]
learnable_goal_error_mm = 20.0
learnable_inverse_r2 = 0.05
"""
    )
    out = tmp_path / "runs"
    assert sorted(run_sweep(load_sweep(path), out, workers=2, progress=False).values()) == ["ran"] * 4
    from agent.results.report import collect

    for result in collect(out):
        assert result.fits.tolist() == [0, 20, 40, 50] and result.curve_axis in ("iteration", "fits")
        finals = [m["eval_fits"][-1] for m in map(metrics, result.run_dirs)]
        assert min(finals) >= 50
    written = write_report(out, tmp_path / "report", with_figures=False)
    tests = written["curiosity"]["tests"]
    # two arms: the baseline against the reference is the only question
    assert {(t["arm"], t["versus"]) for t in tests} == {("interest.mode = random-goal", "interest.mode = lp")}
    assert all(t["test"].startswith("paired t, 2 seeds") for t in tests)
    inverse = next(t for t in tests if t["metric"] == "learnable_inverse_r2")
    r2 = {  # every test image is learnable here: the logged R² over the last 20 % (the last) evaluation
        mode: [metrics(out / f"mode-{mode}" / f"seed-{s}")["eval_inverse_r2"][-1] for s in (0, 1)]
        for mode in ("lp", "random-goal")
    }
    assert inverse["difference"] == pytest.approx(np.mean(r2["random-goal"]) - np.mean(r2["lp"]), abs=1e-9)


def test_killed_sweep_resumes_without_redoing_finished_runs(assets, pool_sweep, tmp_path):
    sweep_file = write_sweep(tmp_path / "tiny.toml", assets)
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-c",
        "from agent.cli.main import main; main()",
        "sweep",
        str(sweep_file),
        "-o",
        str(out),
        "-j",
        "1",
        "-q",
    ]
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.monotonic() + 240
    while not list(out.glob("*/seed-*/summary.json")) and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    finished = {p.parent: p.stat().st_mtime_ns for p in out.glob("*/seed-*/summary.json")}
    assert 1 <= len(finished) < 4
    outcomes = run_sweep(load_sweep(sweep_file), out, workers=1, progress=False)
    assert sorted(outcomes.values()).count("skipped") == len(finished)
    for run_dir, mtime in finished.items():
        assert (run_dir / "summary.json").stat().st_mtime_ns == mtime
    for run_dir in run_dirs(out):
        reference = metrics(pool_sweep / "pool" / run_dir.relative_to(out))
        for key, values in metrics(run_dir).items():
            np.testing.assert_array_equal(values, reference[key])


def test_sweep_workers_die_with_their_parent(assets, tmp_path):
    import psutil

    sweep_file = write_sweep(tmp_path / "tiny.toml", assets, iterations=2000)
    out = tmp_path / "out"
    command = [sys.executable, "-c", "from agent.cli.main import main; main()", "sweep", str(sweep_file)]
    parent = subprocess.Popen(
        [*command, "-o", str(out), "-j", "1", "-q"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 240
    while not list(out.glob("*/seed-*/config.toml")) and time.monotonic() < deadline:
        time.sleep(0.2)
    workers = psutil.Process(parent.pid).children(recursive=True)
    assert workers, "a worker process runs the first run"
    parent.kill()  # SIGKILL: the parent cannot tell its workers
    parent.wait()
    gone, alive = psutil.wait_procs(workers, timeout=15)
    alive = [p for p in alive if p.status() != psutil.STATUS_ZOMBIE]
    for process in alive:
        process.kill()
    assert not alive, "workers outlived their parent"


@pytest.mark.parametrize(
    "extra, message",
    [('colour = "red"', "unknown config key 'colour'"), ('"memory.p_em" = 2.0', "memory.p_em")],
)
def test_bad_sweep_values_are_rejected(assets, tmp_path, extra, message):
    with pytest.raises(ValueError, match=message):
        load_sweep(write_sweep(tmp_path / "bad.toml", assets, extra=extra))


def test_unknown_top_level_key_is_rejected(tmp_path):
    (tmp_path / "bad.toml").write_text('base = "paper"\nsedes = [1]\n')
    with pytest.raises(ValueError, match="unknown key.*sedes"):
        load_sweep(tmp_path / "bad.toml")


def test_incompatible_sweep_folder_is_refused(assets, pool_sweep, tmp_path):
    out = tmp_path / "old"
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps({"format": "lettuce-agent-sweep/0", "sweep": {}}))
    with pytest.raises(ValueError, match="format 'lettuce-agent-sweep/0'"):
        run_sweep(load_sweep(pool_sweep / "tiny.toml"), out, progress=False)
    other = write_sweep(tmp_path / "other.toml", assets, iterations=50)
    with pytest.raises(ValueError, match="different sweep"):
        run_sweep(load_sweep(other), pool_sweep / "pool", progress=False)


def test_unreachable_ray_address_is_a_clear_error(pool_sweep, tmp_path):
    with pytest.raises(RuntimeError, match="cannot reach a Ray cluster at '127.0.0.1:1'"):
        run_sweep(
            load_sweep(pool_sweep / "tiny.toml"), tmp_path / "r", ray_address="127.0.0.1:1", use_ray=True
        )


def test_plan_runs_seed_by_seed_so_a_partial_sweep_covers_every_configuration(assets, tmp_path):
    spec = load_sweep(write_sweep(tmp_path / "tiny.toml", assets))
    order = [(run.seed, run.config_name) for run in plan(spec, tmp_path)]
    assert order == [(0, "mem_size-0"), (0, "mem_size-2"), (1, "mem_size-0"), (1, "mem_size-2")]


def test_grid_values_that_are_paths_stay_inside_the_sweep_folder(assets, tmp_path):
    layouts = '"simulator.layout" = ["../../escape/bed.json", "beds/a.json", "beds_a.json"]'
    path = write_sweep(tmp_path / "paths.toml", assets)
    path.write_text(
        path.read_text().replace('"memory.mem_size" = [0, 2]', f'"memory.mem_size" = [0, 2]\n{layouts}')
    )
    spec = load_sweep(path)
    out = tmp_path / "out"
    dirs = [run.run_dir for run in plan(spec, out)]
    assert len(set(dirs)) == len(dirs) == 2 * 2 * 3
    for run_dir in dirs:
        assert run_dir.resolve().parent.parent == out.resolve() and ".." not in run_dir.parent.name
        assert "/" not in run_dir.parent.name


def test_a_diverging_configuration_fails_alone_and_is_reported(assets, tmp_path):
    path = write_sweep(tmp_path / "lr.toml", assets, iterations=400)
    text = path.read_text().replace("seeds = [0, 1]", "seeds = [0]")
    path.write_text(
        text.replace('"memory.mem_size" = [0, 2]', '"memory.mem_size" = [2]\n"models.lr" = [0.0014, 10.0]')
    )
    outcomes = run_sweep(load_sweep(path), tmp_path / "out", workers=2, progress=False)
    by_config = {Path(run).parent.name: outcome for run, outcome in outcomes.items()}
    assert by_config["mem_size-2_lr-0.0014"] == "ran"
    assert by_config["mem_size-2_lr-10.0"].startswith("failed: the models diverged by iteration")


def test_a_sweep_whose_base_config_changed_is_refused_naming_the_key(assets, tmp_path):
    base = tmp_path / "base.toml"
    base.write_text("[models]\nlr = 0.002\n")
    path = write_sweep(tmp_path / "based.toml", assets, iterations=10)
    text = (
        path.read_text()
        .replace('base = "paper"', f'base = "{base}"')
        .replace("seeds = [0, 1]", "seeds = [0]")
    )
    path.write_text(text.replace('"memory.mem_size" = [0, 2]', '"memory.mem_size" = [2]'))
    out = tmp_path / "out"
    assert run_sweep(load_sweep(path), out, workers=1, progress=False) == {
        str(out / "mem_size-2" / "seed-0"): "ran"
    }
    base.write_text("[models]\nlr = 0.003\n")
    record = (out / "sweep.json").read_bytes()
    with pytest.raises(ValueError, match=r"models\.lr \(was 0\.002, now 0\.003\)") as error:
        run_sweep(load_sweep(path), out, workers=1, progress=False)
    assert str(base) in str(error.value) and "another -o" in str(error.value)
    assert (out / "sweep.json").read_bytes() == record


def test_local_ray_listens_on_loopback_only():
    import psutil

    from lettuce_mj.workers import ray_session

    with ray_session(None):
        pids = {os.getpid(), *(p.pid for p in psutil.Process().children(recursive=True))}
        listening = [
            c for c in psutil.net_connections("inet") if c.status == psutil.CONN_LISTEN and c.pid in pids
        ]
    assert len(listening) >= 2  # at least the GCS and the raylet
    for address in (ipaddress.ip_address(c.laddr.ip) for c in listening):
        assert (getattr(address, "ipv4_mapped", None) or address).is_loopback, listening


def test_report_writes_only_under_its_output_folder(pool_sweep, tmp_path):
    import shutil

    sweep = tmp_path / "sweep"
    shutil.copytree(pool_sweep / "pool", sweep, ignore=shutil.ignore_patterns("figures"))
    before = sorted((str(p), p.stat().st_mtime_ns) for p in sweep.rglob("*"))
    folders = [sweep, *(p for p in sweep.rglob("*") if p.is_dir())]
    for folder in folders:
        folder.chmod(0o555)  # read-only (for a user other than root)
    try:
        written = write_report(sweep, tmp_path / "report")
    finally:
        for folder in folders:
            folder.chmod(0o755)
    assert sorted((str(p), p.stat().st_mtime_ns) for p in sweep.rglob("*")) == before
    assert all(Path(p).parent == tmp_path / "report" for p in written["figures"])
    assert (tmp_path / "report" / "with_memory_explored.png").stat().st_size > 5000


def test_ray_is_reached_before_any_input_is_prepared(pool_sweep, tmp_path, monkeypatch):
    prepared = []
    monkeypatch.setattr("agent.runs.sweep.prepare_shared_inputs", prepared.append)
    with pytest.raises(RuntimeError, match="cannot reach a Ray cluster"):
        run_sweep(
            load_sweep(pool_sweep / "tiny.toml"), tmp_path / "r", ray_address="127.0.0.1:1", use_ray=True
        )
    assert prepared == []


@pytest.fixture(scope="module")
def cluster():
    from ray_cluster import two_node_cluster

    with two_node_cluster() as found:
        yield found


def sweep_on(address: str, sweep_file: Path, out: Path, driver_home: Path) -> subprocess.CompletedProcess:
    """``lettuce-agent sweep --ray-address`` from a driver with a HOME and cache of its own."""
    env = os.environ | {"HOME": str(driver_home), "LETTUCE_MJ_CACHE": str(driver_home / "cache")}
    command = [sys.executable, "-c", "from agent.cli.main import main; main()", "sweep", str(sweep_file)]
    return subprocess.run(
        [*command, "-o", str(out), "--ray-address", address, "-q"],
        env=env,
        cwd=driver_home,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_a_cluster_refusing_the_client_s_token_is_named_an_authentication_error(assets, cluster, tmp_path):
    from ray_cluster import home

    address, _, _ = cluster
    sweep_file = write_sweep(tmp_path / "tiny.toml", assets)
    result = sweep_on(address, sweep_file, tmp_path / "out", home(tmp_path, "driver", token=None))
    assert result.returncode == 3, result.stderr[-3000:]
    last = result.stderr.strip().splitlines()[-1]  # after Ray's own log line of connecting
    assert last.startswith(f"error: the Ray cluster at '{address}' refused this client's authentication")
    assert "auth_token" in last and "ray start --head" not in result.stderr


def test_a_sweep_on_nodes_sharing_no_files_lands_whole_in_the_driver_s_folder(
    assets, pool_sweep, cluster, tmp_path
):
    import hashlib

    from ray_cluster import home

    address, root, token = cluster
    out = tmp_path / "out"
    result = sweep_on(address, pool_sweep / "tiny.toml", out, home(tmp_path, "driver", token))
    assert result.returncode == 0, result.stderr[-3000:]
    runs = run_dirs(out)
    assert [p.relative_to(out) for p in runs] == [
        p.relative_to(pool_sweep / "pool") for p in run_dirs(pool_sweep / "pool")
    ]
    shipped = root / "node" / "cache" / "agent" / "shipped"
    cae_sha256 = hashlib.sha256((assets / "cae" / "cae.pt").read_bytes()).hexdigest()
    for run_dir in runs:
        cae = json.loads((run_dir / "summary.json").read_text())["provenance"]["cae_checkpoint"]
        assert Path(cae["path"]).is_relative_to(shipped) and cae["sha256"] == cae_sha256  # read on the node
        reference = metrics(pool_sweep / "pool" / run_dir.relative_to(out))
        for key, values in metrics(run_dir).items():
            np.testing.assert_array_equal(values, reference[key], err_msg=key)
    assert not list((root / "node").rglob("config.toml"))  # no run stays behind on the node
    written = write_report(out, tmp_path / "report")
    assert (tmp_path / "report" / "summary.md").is_file() and len(written["figures"]) >= 3


def test_runs_in_different_worlds_or_growth_schedules_do_not_share_inputs(tmp_path):
    """The inputs a Ray sweep ships once per key (the replayed scan, the image set, the CAE,
    the stages' scans) differ with the world and the growth schedule: the curiosity-worlds
    sweep's six conditions need six sets, its five arms in one condition share one."""
    spec = load_sweep(Path(__file__).parents[1] / "agent" / "sweeps" / "curiosity-worlds.toml")
    runs = [run for run in plan(spec, tmp_path) if run.seed == 0]
    keys = {input_key(run) for run in runs}
    assert len(runs) == 30 and len(keys) == 6
    for key in keys:
        assert sum(input_key(run) == key for run in runs) == 5


@pytest.mark.parametrize("use_ray", [False, True], ids=["pool", "ray"])
def test_a_second_sweep_into_the_same_folder_is_refused_at_once(pool_sweep, tmp_path, use_ray, monkeypatch):
    from lettuce_mj.files import LockedError, exclusive_lock

    prepared = []
    monkeypatch.setattr("agent.runs.sweep.prepare_shared_inputs", prepared.append)
    out = tmp_path / "out"
    with (
        exclusive_lock(out, "sweep folder"),
        pytest.raises(LockedError, match=f"sweep folder {out} is in use"),
    ):
        run_sweep(load_sweep(pool_sweep / "tiny.toml"), out, workers=1, progress=False, use_ray=use_ray)
    assert prepared == [] and not out.exists()  # nothing run, nothing written


def test_a_finished_or_started_run_of_another_config_in_a_run_s_folder_is_not_taken_for_it(
    pool_sweep, tmp_path
):
    import shutil

    from agent.runs.planned_runs import execute

    planned = {
        (run.config_name, run.seed): run for run in plan(load_sweep(pool_sweep / "tiny.toml"), tmp_path)
    }
    run = planned["mem_size-2", 0]
    shutil.copytree(pool_sweep / "pool" / "mem_size-0" / "seed-0", run.run_dir)
    before = sorted((p.name, p.stat().st_mtime_ns) for p in run.run_dir.iterdir())
    outcome = execute(run)
    assert outcome.startswith(f"failed: {run.run_dir / 'config.toml'} holds another run") and (
        "memory.mem_size (there 0, planned 2)" in outcome
    ), outcome
    (run.run_dir / "summary.json").unlink()  # an interrupted one is not resumed either
    assert "memory.mem_size (there 0, planned 2)" in execute(run)
    assert sorted((p.name, p.stat().st_mtime_ns) for p in run.run_dir.iterdir()) == [
        entry for entry in before if entry[0] != "summary.json"
    ]


@pytest.mark.parametrize("name", ["../../../escaped.txt", "{tmp}/escaped-absolute.txt", "sub/file", "..", ""])
def test_file_names_from_a_ray_worker_outside_the_run_folder_are_refused(tmp_path, name):
    from agent.runs.ray_runs import write_files

    name = name.format(tmp=tmp_path)  # {tmp}: an absolute name inside this test's folder
    run_dir = tmp_path / "a" / "b" / "c" / "run"
    with pytest.raises(ValueError, match=f"file name {re.escape(repr(name))} .* not a plain name"):
        write_files(run_dir, {"metrics.npz": b"kept out too", name: b"escaped"})
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file()) == []


def test_a_ray_task_that_fails_with_another_error_fails_alone(pool_sweep, tmp_path):
    """An error no run expects (here an IndexError: the task names inputs the sweep has not
    shipped) is that run's failure; the other runs in flight still come back."""
    from agent.runs.ray_runs import ShippedRun, execute_shipped
    from lettuce_mj.workers import ray_map

    runs = plan(load_sweep(pool_sweep / "tiny.toml"), pool_sweep / "pool")
    finished = {p.name: p.read_bytes() for p in runs[0].run_dir.iterdir() if p.is_file()}
    shipped = [ShippedRun(runs[1], 7, {"config.toml": b"seed = 1\n"}), ShippedRun(runs[0], 0, finished)]
    outcomes = {
        item.run.run_dir: outcome for item, (outcome, _) in ray_map(execute_shipped, shipped, None, (None,))
    }
    assert outcomes[runs[0].run_dir] == "skipped"
    assert outcomes[runs[1].run_dir].startswith("failed: IndexError: tuple index out of range")
