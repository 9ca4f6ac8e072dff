"""Recorded-grid replay: the live gantry's paths, answered with the nearest stored images."""

import warnings

import numpy as np
import pytest

from lettuce_mj.beds.layout_generators import grid_layout
from lettuce_mj.datasets.dataset import open_dataset
from lettuce_mj.datasets.export import export_folder, load_image_folder
from lettuce_mj.datasets.grid import Grid
from lettuce_mj.datasets.replay import ReplaySimulator
from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan
from lettuce_mj.sim.gantry import Gantry, GantryConfig


@pytest.fixture(scope="module")
def source():
    return SceneSource(grid_layout(7, columns=2, rows=2, spacing_mm=150.0).to_dict())


@pytest.fixture(scope="module")
def store(tmp_path_factory, source):
    path = tmp_path_factory.mktemp("replay") / "scan.zarr"
    scan(path, source, ScanConfig(grid=Grid(10.0, 250.0, 400.0), channels=("gray", "depth")), progress=False)
    return path  # 16 x 16 positions


def nearest_by_brute_force(grid_mm, points_mm):
    distances = np.linalg.norm(points_mm[:, None, :] - grid_mm[None, :, :], axis=2)
    return distances.argmin(axis=1)


@pytest.mark.parametrize("mode", ["kinematic", "physics", "endpoint"])
def test_moves_follow_the_live_path_with_the_nearest_recorded_images(store, source, mode):
    dataset = open_dataset(store)
    gray = dataset.read("gray", slice(None))
    live_config = GantryConfig(mode=mode, spacing_mm=7.0)
    with (
        ReplaySimulator(store, mode=mode, spacing_mm=7.0) as replay,
        Gantry(source.build(), live_config) as live,
    ):
        for simulator in (replay, live):
            simulator.teleport(260.0, 270.0)
        for target in [(390.0, 300.0), (252.0, 398.0), (333.3, 333.3)]:
            samples = replay.move_to(*target)
            expected_path = live.move_to(*target).positions_mm
            np.testing.assert_allclose(samples.positions_mm, expected_path, atol=1e-9)
            nearest = nearest_by_brute_force(dataset.positions_mm, samples.positions_mm)
            np.testing.assert_array_equal(samples.gray, gray[nearest])
            np.testing.assert_array_equal(replay.position(), live.position())
    assert len(samples) == 1 if mode == "endpoint" else len(samples) > 3


def test_replay_checks_the_workspace_and_renders_at_a_point(store):
    dataset = open_dataset(store)
    with ReplaySimulator(store, channels=("gray", "depth")) as replay:
        sample = replay.render_at(301.0, 349.0)
        index = nearest_by_brute_force(dataset.positions_mm, np.array([[301.0, 349.0]]))[0]
        np.testing.assert_array_equal(dataset.positions_mm[index], [300.0, 350.0])
        np.testing.assert_array_equal(
            sample.images["depth"][0], dataset.read("depth", slice(index, index + 1))[0]
        )
        with pytest.raises(ValueError, match="outside the workspace"):
            replay.move_to(800.0, 10.0)
        with pytest.raises(ValueError, match="not finite"):
            replay.move_to(float("nan"), 10.0)
        with pytest.warns(UserWarning, match="from the nearest recorded image"):
            clipped = replay.move_to(900.0, 300.0, clip=True)
        assert clipped.clipped and np.allclose(replay.position(), [750.0, 300.0])
        beyond_the_grid = dataset.read("gray", np.array([5 * 16 + 15]))[0]  # nearest point: (400, 300)
        np.testing.assert_array_equal(clipped.gray[-1], beyond_the_grid)
    with pytest.raises(ValueError, match="no rgb images"):
        ReplaySimulator(store, channels=("rgb",))


def test_replay_runs_on_an_image_folder(store, tmp_path):
    folder = export_folder(store, tmp_path / "images", quality=100, progress=False)
    recorded = load_image_folder(folder)
    with ReplaySimulator(recorded, spacing_mm=20.0) as replay:
        samples = replay.move_to(300.0, 320.0)
    nearest = nearest_by_brute_force(recorded.positions_mm, samples.positions_mm)
    np.testing.assert_array_equal(samples.gray, recorded.gray[nearest])


def test_replay_far_outside_its_recording_warns_once_and_reports_distances(store):
    """The store covers 250..400 mm every 10 mm; samples out to 750 mm get the edge images."""
    with ReplaySimulator(store, spacing_mm=10.0) as replay, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        replay.render_at(300.0, 300.0)
        replay.move_to(400.0, 300.0)  # inside: no warning
        assert not caught and replay.sampling_report()["worst_nearest_mm"] == 0.0
        samples = replay.move_to(750.0, 300.0)
        replay.move_to(750.0, 750.0)  # outside again: counted, not warned again
        report = replay.sampling_report()
    assert len(caught) == 1
    assert "sample at [750.0, 300.0] mm is 350 mm from the nearest recorded image" in str(caught[0].message)
    assert report["grid_spacing_mm"] == 10.0
    assert report["worst_nearest_mm"] == pytest.approx(np.hypot(350.0, 350.0))
    assert len(samples) == 35 and report["samples"] == 1 + 10 + 35 + 45
    assert report["outside_recording"] == 34 + 45  # past 410 mm on the way out, then all of the last move
    assert 0 < report["mean_nearest_mm"] < report["worst_nearest_mm"]
