"""The agent's rerun recordings: live runs, views of finished runs, run identity."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader
from rrd_reading import blueprint_views, read_recording
from typer.testing import CliRunner


def _agent(*args: str):
    from agent.cli.main import app as agent_app

    return CliRunner().invoke(agent_app, list(args))


@pytest.fixture(scope="module")
def live_run(assets):
    run_dir, path = assets / "run", assets / "live.rrd"
    result = _agent(
        "run",
        "-o",
        str(run_dir),
        "-q",
        "--iterations",
        "30",
        "--images",
        str(assets / "images.npz"),
        "--cae",
        str(assets / "cae" / "cae.pt"),
        "--set",
        "loop.metrics_every=10",
        "--set",
        "simulator.kind=live",
        "--set",
        "simulator.spacing_mm=100",
        "--rerun",
        f"save:{path}",
        "--rerun-image-every",
        "10",
    )
    assert result.exit_code == 0, result.output
    return run_dir, read_recording(path), path


@pytest.fixture(scope="module")
def replay_run(assets, tmp_path_factory):
    """A run on the replay of a 200 mm scan of the default bed, recorded live."""
    from lettuce_mj.datasets.grid import Grid
    from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan

    root = tmp_path_factory.mktemp("replay-run")
    scan(root / "bed.zarr", SceneSource.from_file(), ScanConfig(grid=Grid(spacing_mm=200.0)), progress=False)
    run_dir, path = root / "run", root / "live.rrd"
    result = _agent(
        "run",
        *("-o", str(run_dir), "-q", "--iterations", "10", "--rerun", f"save:{path}"),
        *("--images", str(assets / "images.npz"), "--cae", str(assets / "cae" / "cae.pt")),
        *("--set", f"simulator.dataset={root / 'bed.zarr'}", "--set", "loop.metrics_every=10"),
    )
    assert result.exit_code == 0, result.output
    return run_dir, path


def test_a_replay_recording_shows_the_plants_of_the_scanned_layout(replay_run, tmp_path):
    from lettuce_mj.datasets.dataset import open_dataset

    run_dir, live = replay_run
    plants = len(open_dataset(run_dir.parent / "bed.zarr").metadata["scene"]["plants"])
    viewed = tmp_path / "view.rrd"
    assert _agent("view", str(run_dir), "-q", "--rerun", f"save:{viewed}").exit_code == 0
    for path in (live, viewed):
        entities = read_recording(path)
        meshes = {
            name.split("/")[2]
            for name, entity in entities.items()
            if name.startswith("world/plants/") and "Mesh3D" in entity.static
        }
        assert len(meshes) == plants > 0, path


def test_the_blueprint_shows_the_online_cae_panel_only_for_online_runs(replay_run, tmp_path):
    from agent.recording import run_dir_blueprint
    from agent.runs.config import load_config, to_toml, with_overrides
    from lettuce_mj.viewing.rerun_sink import open_recording, parse_sink

    run_dir, live = replay_run
    assert "series/cae_loss" not in blueprint_views(live).values()
    assert "forward test MSE (latent)" in blueprint_views(live)
    config = with_overrides(load_config(run_dir / "config.toml"), {"cae.online": True})
    (run_dir / "config.toml").write_text(to_toml(config))
    online = tmp_path / "online.rrd"
    with open_recording(parse_sink(f"save:{online}"), "test", run_dir_blueprint(run_dir)):
        pass
    assert blueprint_views(online)["online CAE reconstruction MSE"] == "series/cae_loss"


def recording_identity(path: Path) -> tuple[str, dict[str, str], str]:
    """A recording's id, its ``run`` properties and its name."""
    (entry,) = RrdReader(path).recordings()
    properties, name = {}, None
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/__properties/run":
            (row,) = chunk.to_record_batch().to_pylist()
            properties = {key: values[0] for key, values in row.items() if key != "rerun.controls.RowId"}
        elif chunk.entity_path == "/__properties":
            (row,) = chunk.to_record_batch().to_pylist()
            name = row["RecordingInfo:name"][0] if "RecordingInfo:name" in row else name
    return entry.recording_id, properties, name


def test_a_live_run_records_world_agent_and_series(live_run):
    run_dir, entities, _ = live_run
    with np.load(run_dir / "metrics.npz") as metrics:
        samples = len(metrics["sample_iteration"])
        goals = metrics["it_lp"].shape[1]
    iterations, evaluations, images = set(range(30)), {0, 10, 20, 30}, {0, 10, 20}
    for name in ("pe", "lp", "selected_goal"):
        assert entities[f"series/{name}"].rows["Scalars"] == 30
        assert entities[f"series/{name}"].times["iteration"] == iterations
    for name in ("mse/forward", "mse/inverse", "memory_fill"):
        assert entities[f"series/{name}"].times["iteration"] == evaluations
    assert entities["motor/inverse_predictions"].rows["Points2D"] == len(evaluations)
    assert entities["motor/explored"].times["iteration"] == iterations
    assert entities["world/camera"].rows["Transform3D"] == samples
    for path in ("world/camera/image/gray", "agent/decoded/observation", "agent/decoded/prediction"):
        assert entities[path].times["iteration"] == images
    assert entities["motor/hull"].times["iteration"] <= {9, 19, 29}
    (labels,) = entities["motor/goals"].columns["Points2D:labels"]
    assert labels == [f"g{i}" for i in range(goals)]
    assert "Image" in entities["agent/goals"].static
    assert "Mesh3D" in entities["world/plants/plant_0/plant_0"].static


def test_a_run_without_an_online_cae_records_no_cae_loss_entities(live_run, tmp_path):
    """``series/cae_loss/*`` would stay empty: only ``cae.online`` runs train their CAE."""
    run_dir, live, _ = live_run
    viewed = tmp_path / "view.rrd"
    assert _agent("view", str(run_dir), "-q", "--rerun", f"save:{viewed}").exit_code == 0
    for entities in (live, read_recording(viewed)):
        assert "series/mse/forward" in entities
        assert not [name for name in entities if name.startswith("series/cae_loss")]


def test_view_of_a_finished_run_gives_the_same_entities(live_run, tmp_path):
    run_dir, live, live_path = live_run
    path = tmp_path / "view.rrd"
    result = _agent("view", str(run_dir), "-q", "--rerun", f"save:{path}")
    assert result.exit_code == 0, result.output
    viewed = read_recording(path)
    # The forward model of each iteration is not in the run directory, so neither is its decoding.
    assert set(viewed) == set(live) - {"agent/decoded/prediction"}
    for name, entity in viewed.items():
        assert entity.archetypes == live[name].archetypes, name
        assert entity.rows == live[name].rows, name
    # The simulator is deterministic: images re-rendered at the logged positions are the live ones.
    gray = "world/camera/image/gray"
    assert viewed[gray].columns["Image:buffer"] == live[gray].columns["Image:buffer"]
    # Both recordings carry the run's identity: one recording id, its config, seed and versions.
    assert recording_identity(path) == recording_identity(live_path)


def test_a_run_recording_carries_the_run_as_properties(live_run):
    from importlib.metadata import version

    run_dir, _, path = live_run
    recording_id, properties, name = recording_identity(path)
    assert name == f"{run_dir.name} (seed 0)" and len(recording_id) == 36
    assert properties["config_toml"] == (run_dir / "config.toml").read_text()
    assert properties["seed"] == "0" and properties["layout"] == "the default bed"
    assert f"mujoco={version('mujoco')}" in properties["versions"]
    assert properties["run_dir"] == str(run_dir.resolve())


def test_runs_refuse_a_bad_sink_and_view_a_directory_without_logs(assets, tmp_path):
    result = _agent("run", "-o", str(tmp_path / "run"), "--rerun", f"save:{tmp_path}/missing/x.rrd")
    assert result.exit_code != 0 and "does not exist" in str(result.exception)
    assert not (tmp_path / "run").exists()
    (tmp_path / "empty").mkdir()
    result = _agent("view", str(tmp_path / "empty"), "--rerun", f"save:{tmp_path}/x.rrd")
    assert isinstance(result.exception, FileNotFoundError)
    assert "missing config.toml, setup.npz, metrics.npz" in str(result.exception)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]
