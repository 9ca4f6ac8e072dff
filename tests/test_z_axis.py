"""The z axis through the gantry API, scans and the Gymnasium environment (z = 0 is home)."""

from __future__ import annotations

import numpy as np
import pytest

from lettuce_mj.beds.layout import save_layout
from lettuce_mj.beds.layout_generators import grid_layout
from lettuce_mj.datasets.grid import Grid
from lettuce_mj.datasets.scan import ScanConfig, ScanError, SceneSource, scan
from lettuce_mj.envs.gym import GantryGymEnv
from lettuce_mj.sim.gantry import Gantry
from lettuce_mj.sim.sampling import GantryConfig


def marker_pixels(gantry: Gantry) -> int:
    return int((gantry.render_at(300.0, 400.0).images["segmentation"][0] == 0).sum())


def test_a_lowered_camera_sees_the_marker_larger_and_stays_lowered_through_moves(one_marker_scene):
    config = GantryConfig(channels=("gray", "segmentation"))
    with Gantry(one_marker_scene, config) as home, Gantry(one_marker_scene, config) as gantry:
        at_home = home.render_at(300.0, 400.0).gray
        gantry.set_z(-50.0)
        assert gantry.z_mm == pytest.approx(-50.0)
        assert marker_pixels(gantry) > 1.1 * marker_pixels(home)  # closer: the marker fills more
        samples = gantry.move_to(100.0, 200.0)
        assert gantry.z_mm == pytest.approx(-50.0) and samples.positions_mm.shape[1] == 2
        gantry.set_z(0.0)
        np.testing.assert_array_equal(gantry.render_at(300.0, 400.0).gray, at_home)
        with pytest.raises(ValueError, match=r"z -80.0 mm is outside the z travel \[-65, 0\] mm"):
            gantry.set_z(-80.0)
    lowered = GantryConfig(channels=("segmentation",), z_mm=-50.0)
    with Gantry(one_marker_scene, lowered) as gantry:
        assert gantry.z_mm == pytest.approx(-50.0)
        gantry.reset()
        assert gantry.z_mm == pytest.approx(-50.0)
    with pytest.raises(ValueError, match="z_mm=5.0: z runs down from home"):
        GantryConfig(z_mm=5.0)


def test_a_scan_at_a_lowered_z_records_it_and_sees_closer(tmp_path):
    source = SceneSource.from_file(
        save_layout(grid_layout(3, columns=2, rows=2, spacing_mm=150.0), tmp_path / "bed.json")
    )
    grid = Grid(75.0, 300.0, 375.0)  # 2 x 2 positions
    home = scan(tmp_path / "home.zarr", source, ScanConfig(grid=grid), progress=False)
    low = scan(tmp_path / "low.zarr", source, ScanConfig(grid=grid, z_mm=-40.0), progress=False)
    assert "z_mm" not in home.metadata["camera"]  # a scan at home reads as scans always did
    assert low.metadata["camera"]["z_mm"] == -40.0
    assert low.metadata["camera"]["height_m"] == pytest.approx(home.metadata["camera"]["height_m"] - 0.04)
    assert not np.array_equal(home.read("gray", slice(None)), low.read("gray", slice(None)))
    with pytest.raises(ScanError, match="z 10.0 mm: z runs down from home"):
        ScanConfig(z_mm=10.0)


def test_the_gym_environment_holds_z_for_the_episode():
    home = GantryGymEnv(observations=("gray",), random_start=False)
    low = GantryGymEnv(observations=("gray",), random_start=False, z_mm=-50.0)
    try:
        action = np.array([0.0, 0.2], np.float32)
        home.reset(seed=0)
        low.reset(seed=0)
        assert not np.array_equal(home.step(action)[0]["gray"], low.step(action)[0]["gray"])
    finally:
        home.close()
        low.close()
    with pytest.raises(ValueError, match="z_mm applies to live beds"):
        GantryGymEnv(dataset="any.zarr", z_mm=-10.0)
