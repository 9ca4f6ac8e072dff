"""A bed that grows at scheduled iterations (``[growth]``): the aged layout, the live and replayed
stages (real MuJoCo rendering, real scans), the loop's part across a change and a kill, the
config's checks through the CLI, and the recovery time."""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest
from killed_runs import assert_a_killed_run_resumes_identically, run_arrays
from small_runs import small_run_config

from agent.cli.main import main
from agent.learner.growth import Growth
from agent.learner.growth_config import REACHABLE_MM, GrowthConfig
from agent.learner.loop import new_state, run_iterations
from agent.learner.motor import MotorSpace
from agent.learner.part_table import build_parts
from agent.learner.parts import PartInputs
from agent.learner.targets import Targets
from agent.networks.cae import load_cae
from agent.results.recovery import goal_error_mm_of, recovery_time, recovery_times
from agent.runs import run_inputs
from agent.runs.config import RunConfig, load_config, to_toml, with_overrides
from agent.runs.data import load_images
from agent.runs.run import configure_torch, load_run_checkpoint, make_targets, start_run
from agent.runs.run_inputs import make_simulator, with_growth
from lettuce_mj.beds.bed import build_scene
from lettuce_mj.beds.growth import GrowthRegion, grown_layout
from lettuce_mj.beds.layout import save_layout
from lettuce_mj.beds.layout_generators import grid_layout
from lettuce_mj.sim.workspace import WORKSPACE_MM

MOTOR = MotorSpace(*WORKSPACE_MM)
# A 3 x 3 bed 200 mm apart; the region (300 mm square) holds the whole canopy of the corner
# plant at (175, 175) mm only, which 30 days make grow to the region's edge.
CORNER_GROWTH = {
    "growth.dose": 0.16,
    "growth.center_x_mm": 175.0,
    "growth.center_y_mm": 175.0,
    "growth.days": 30.0,
}
# On the default bed: the region around the oakleaf at (337, 342) mm, its only plant.
DEFAULT_BED_GROWTH = {
    "growth.dose": 0.08,
    "growth.center_x_mm": 340.0,
    "growth.center_y_mm": 340.0,
    "growth.days": 30.0,
}


@pytest.fixture(scope="module")
def small_bed(tmp_path_factory):
    """The 3 x 3 bed's layout file, with a cache of this module's own (its meshes and scans)."""
    folder = tmp_path_factory.mktemp("small-bed")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("LETTUCE_MJ_CACHE", str(folder / "cache"))
        yield save_layout(grid_layout(3, columns=3, rows=3, spacing_mm=200.0), folder / "bed.json")


def bed_config(layout, kind: str = "live", **overrides) -> RunConfig:
    values = {"simulator.kind": kind, "simulator.layout": str(layout), "growth.at": [5]}
    return with_overrides(RunConfig(), values | CORNER_GROWTH | overrides)


def growing(config: RunConfig, channels=("gray", "depth", "segmentation")):
    sim = make_simulator(config.simulator, progress=False, channels=channels)
    return with_growth(sim, config.simulator, config.growth, progress=False, channels=channels)


def positions(spacing_mm: float) -> np.ndarray:
    axis = np.arange(0.0, 750.0 + 1e-9, spacing_mm)
    return np.array([(x, y) for y in axis for x in axis])


def rendered(sim, points) -> list[dict[str, np.ndarray]]:
    return [dict(sim.render_at(*point).images) for point in points]


def same(first: dict, second: dict) -> bool:
    return all(np.array_equal(first[c], second[c]) for c in first)


def part_seeing(config: RunConfig, sim, points) -> Growth:
    """A growth part over goals (and tests) at ``points``, given ``sim`` as the loop gives it."""
    codes = np.zeros((len(points), 32), np.float32)
    targets = Targets(codes, MOTOR.to_motor(points), codes, MOTOR.to_motor(points), MOTOR)
    part = Growth(config.growth, targets, [], (), aims=True, bed_goals=len(points))
    part.encoder(lambda samples: np.zeros((len(samples), 32)), sim, None)
    return part


def test_only_plants_whose_canopy_lies_in_the_region_grow_and_each_stops_at_its_edge():
    layout = grid_layout(3, columns=3, rows=3, spacing_mm=200.0)
    region = GrowthRegion((175.0, 175.0), 300.0)
    assert [region.holds(plant) for plant in layout.plants] == [True] + [False] * 8
    for days in (1.0, 5.0, 30.0, 200.0):
        grown = grown_layout(layout, region, days)
        assert grown.plants[1:] == layout.plants[1:]
        corner, before = grown.plants[0], layout.plants[0]
        assert before.age_days < corner.age_days <= min(before.age_days + days, 120.0)
        assert region.holds(corner) and corner.radius_mm > before.radius_mm
    assert grown_layout(layout, region, 1.0).plants[0].age_days == layout.plants[0].age_days + 1.0
    assert grown_layout(layout, region, 200.0).plants[0].age_days == 120.0  # the oldest age
    stopped = grown_layout(layout, GrowthRegion((175.0, 175.0), 260.0), 200.0).plants[0]
    assert stopped.radius_mm == pytest.approx(130.0, abs=1e-6) and stopped.age_days < 120.0  # the edge
    assert grown_layout(layout, region, 0.0) == layout
    with pytest.raises(ValueError, match="days = -1"):
        grown_layout(layout, region, -1.0)


def test_the_grown_stage_changes_images_inside_the_region_and_nowhere_else(small_bed):
    config = bed_config(small_bed)
    sim = growing(config)
    try:
        points = positions(75.0)
        part = part_seeing(config, sim, points)
        before = rendered(sim, points)
        sim.render_at(123.0, 456.0)
        sim.set_stage(1)
        assert np.allclose(sim.position(), (123.0, 456.0))  # the camera stays where it was
        after = rendered(sim, points)
    finally:
        sim.close()
    differ = np.array([not same(a, b) for a, b in zip(before, after, strict=True)])
    reaches = part.changed(points)
    assert not (differ & ~reaches).any(), points[differ & ~reaches]  # bit-identical away from it
    assert differ[np.all(points == (150.0, 150.0), axis=1)].all()  # over the grown plant
    assert differ.sum() >= 20 and (~reaches).sum() >= 40
    # the footprint (331 mm at 0.4 m) reaches the 300 mm square within 316 mm of its centre
    assert np.array_equal(reaches, np.all(np.abs(points - 175.0) <= 165.685 + 150.0, axis=1))


def test_the_same_config_compiles_and_renders_the_same_grown_bed(small_bed):
    config = bed_config(small_bed)
    region = GrowthRegion((175.0, 175.0), config.growth.side_mm)
    first, second = (build_scene(grown_layout(layout_of(small_bed), region, 30.0)) for _ in range(2))
    assert first.fingerprint() == second.fingerprint()
    images = []
    for _ in range(2):
        run_inputs._grown_scene.cache_clear()
        sim = growing(config)
        try:
            sim.set_stage(1)
            assert sim.world_scene().fingerprint() == first.fingerprint()
            images.append(rendered(sim, [(175.0, 175.0), (600.0, 300.0)]))
        finally:
            sim.close()
    assert all(same(a, b) for a, b in zip(*images, strict=True))


def layout_of(path):
    from lettuce_mj.beds.layout import load_layout

    return load_layout(path)


def test_the_replay_of_a_grown_stage_s_scan_equals_live_rendering_of_that_stage(small_bed):
    replay_config = bed_config(small_bed, "replay", **{"simulator.scan_spacing_mm": 150.0})
    channels = ("gray", "depth")
    replay, live = growing(replay_config, channels), growing(bed_config(small_bed), channels)
    try:
        points = replay.recorded.positions_mm[np.all(replay.recorded.positions_mm <= 750.0, axis=1)]
        first = rendered(replay, points)
        for sim in (replay, live):
            sim.set_stage(1)
        replayed, live_images = rendered(replay, points), rendered(live, points)
        assert replay.stage == live.stage == 1
        assert replay.view_half_extent_mm == pytest.approx(live.view_half_extent_mm)
    finally:
        replay.close()
        live.close()
    assert all(same(a, b) for a, b in zip(replayed, live_images, strict=True))
    assert not all(same(a, b) for a, b in zip(first, replayed, strict=True))  # the stage's own scan
    scans = sorted(p.name for p in (small_bed.parent / "cache" / "agent" / "scans").glob("*.zarr"))
    assert len(scans) == 2  # one cached scan per stage


def default_bed_run(assets, **overrides) -> RunConfig:
    """A short live run on the default bed (the ``assets`` grid and CAE), growing at 30."""
    values = {"loop.metrics_every": 10, "loop.checkpoint_every": 40, "growth.at": [30], "iterations": 40}
    return small_run_config(assets, **(values | DEFAULT_BED_GROWTH | overrides))


def test_goals_and_test_images_are_imaged_again_on_the_grown_bed(assets):
    config = default_bed_run(assets, **{"data.test_from": "all"})
    configure_torch(config)
    sim = growing(config, ("gray",))
    cae = load_cae(assets / "cae" / "cae.pt")
    state = new_state(config)
    images = load_images(assets / "images.npz")
    targets, saved = make_targets(config, images, cae, state.rngs["setup"], MOTOR)
    test_gray = images.gray[saved["test_index"]]
    inputs = PartInputs(cae, [cae], targets, saved["goal_gray"], test_gray, state.pairs)
    state.parts = build_parts(config, inputs)
    growth = state.part("growth")
    assert isinstance(growth, Growth)
    try:
        run_iterations(state, config, sim, cae, targets)
        goal_mm = saved["goal_position_mm"]
        now = [sim.render_at(*position).gray for position in goal_mm]
    finally:
        sim.close()
    pairs = zip(now, saved["goal_gray"], strict=True)
    differ = np.array([not np.array_equal(image[0], old) for image, old in pairs])
    assert differ.any() and not differ.all()
    new_codes = np.concatenate([cae.encode(image) for image in now])
    np.testing.assert_array_equal(growth.goal_codes[differ], new_codes[differ])  # rendered, then the CAE
    np.testing.assert_array_equal(growth.goal_codes[~differ], targets.goal_codes[~differ])
    assert not np.isclose(growth.goal_codes[differ], targets.goal_codes[differ]).all(axis=1).any()
    np.testing.assert_array_equal(state.goal_codes(targets), growth.goal_codes)
    assert (growth.test_codes != targets.test_codes).any()
    arrays = state.arrays()
    assert arrays["growth_iteration"].tolist() == [30]
    assert np.array_equal(arrays["growth_goal_changed"][0], growth.changed(goal_mm))
    assert not (differ & ~arrays["growth_goal_changed"][0]).any()
    assert arrays["growth_test_changed"].shape == (1, config.data.test_size)
    evaluated = growth.evaluation_targets(targets)  # what the evaluations score from the change on
    assert evaluated.goal_codes is growth.goal_codes and evaluated.test_codes is growth.test_codes


def test_a_run_killed_and_resumed_across_the_changes_gives_the_uninterrupted_metrics(assets, tmp_path):
    """Checkpoints every 20 iterations: the resume restores the first change's bed and crosses
    the second (unless the kill came after the checkpoint at 40). Off-grid test images, and
    two goals of another bed, which stay as they are."""
    overrides = {"growth.at": [15, 35], "iterations": 45, "loop.checkpoint_every": 20, "goals.unreachable": 2}
    config = default_bed_run(assets, **overrides)
    start_run(config, tmp_path / "reference", progress=False)
    reference = run_arrays(tmp_path / "reference" / "metrics.npz")
    assert reference["growth_iteration"].tolist() == [15, 35]
    assert reference["growth_goal_changed"][:, :9].any() and not reference["growth_goal_changed"][:, 9:].any()
    setup = run_arrays(tmp_path / "reference" / "setup.npz")
    grown = load_run_checkpoint(tmp_path / "reference" / "checkpoint.pt")["state"]["growth"]
    np.testing.assert_array_equal(grown["goal_codes"][9:], setup["goal_code"][9:])
    assert (grown["test_codes"] != setup["test_code"]).any()
    config_path = tmp_path / "config.toml"
    config_path.write_text(to_toml(config))
    assert_a_killed_run_resumes_identically(tmp_path / "killed", reference, "--config", str(config_path))


def test_growth_round_trips_through_toml(tmp_path):
    config = with_overrides(RunConfig(), {"growth.at": [100, 2500]} | DEFAULT_BED_GROWTH)
    path = tmp_path / "config.toml"
    path.write_text(to_toml(config))
    assert load_config(path) == config and load_config(path).growth.at == [100, 2500]
    assert REACHABLE_MM == WORKSPACE_MM
    assert GrowthConfig(dose=1.0).region_mm == ((0.0, 0.0), (750.0, 750.0))


@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("growth.at=[200, 100]", r"growth.at = \[200, 100\] is not strictly increasing"),
        ("growth.at=[100, 100]", r"growth.at = \[100, 100\] is not strictly increasing"),
        ("growth.at=[0, 100]", r"growth.at\[0\] = 0"),
        ("growth.at=[1.5]", r"growth.at\[0\] = 1.5"),
        ("growth.at=100", "growth.at = 100 is an integer; it must be a list"),
        ("growth.dose=0", r"growth.dose = 0.0 is out of range; it must be in \(0, 1\]"),
        ("growth.dose=1.5", r"growth.dose = 1.5 is out of range"),
        ("growth.days=0", "growth.days = 0.0 is out of range; it must be > 0"),
        ("growth.center_x_mm=40", r"growth.center_x_mm = 40.0: the region .* reaches outside the bed"),
        ("growth.center_y_mm=800", r"growth.center_y_mm = 800.0: the region"),
        ("growth.center_x_mm=-5", r"growth.center_x_mm = -5.0"),
    ],
)
def test_bad_growth_input_exits_2_naming_the_field_and_writes_nothing(
    monkeypatch, capsys, tmp_path, assignment, message
):
    out = tmp_path / "run"
    argv = ["lettuce-agent", "run", "-o", str(out), "-q", "--set", "growth.at=[10]", "--set", assignment]
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit) as exit_info:
        main()
    error = capsys.readouterr().err
    assert exit_info.value.code == 2
    assert error.startswith("error: ") and len(error.strip().splitlines()) == 1, error
    assert re.search(message, error), error
    assert not out.exists()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"cae.online": True}, "growth.at with cae.online = true"),
        ({"simulator.dataset": "scan.zarr"}, "growth.at on the replay of simulator.dataset = 'scan.zarr'"),
    ],
)
def test_growth_with_what_cannot_follow_it_is_refused(overrides, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        with_overrides(RunConfig(), {"growth.at": [10]} | overrides)


def test_recovery_time_counts_the_iterations_back_to_the_error_before_the_change():
    iterations = np.array([0, 10, 20, 30, 40, 50, 60])
    error = np.array([90.0, 50.0, 40.0, 80.0, 60.0, 43.0, 41.0])
    assert recovery_time(iterations, error, 25) == 25  # 43 is within 10 % of 40, at 50
    assert recovery_time(iterations, error, 25, within_percent=5.0) == 35  # 41 at 60
    assert recovery_time(iterations, error, 25, within_percent=5.0, until=60) is None
    assert recovery_time(iterations, error, 20, within_percent=0.0) == 0  # 40 at 20: after it, below 50
    with pytest.raises(ValueError, match="no evaluation before the change at iteration 0"):
        recovery_time(iterations, error, 0)


def test_recovery_times_follow_the_changed_goals_of_each_change():
    goal_mm = np.array([[0.0, 0.0], [750.0, 750.0]])
    offsets_mm = np.array([[10.0, 20.0], [12.0, 80.0], [12.0, 21.0], [60.0, 11.0], [11.0, 50.0]])
    # goal 0 is off by the first column's mm along x, goal 1 by the second's along y
    prediction = np.zeros((5, 2, 2))
    prediction[:, 0, 0] = offsets_mm[:, 0] / 750.0
    prediction[:, 1] = 1.0
    prediction[:, 1, 1] -= offsets_mm[:, 1] / 750.0
    metrics = {
        "eval_iteration": np.array([0, 10, 20, 30, 40]),
        "eval_goal_prediction": prediction,
        "growth_iteration": np.array([5, 25]),
        "growth_goal_changed": np.array([[False, True], [True, False]]),
    }
    setup = {"goal_position_mm": goal_mm, "workspace_mm": np.array([0.0, 750.0])}
    error = goal_error_mm_of(prediction, MOTOR.to_motor(goal_mm), 750.0, np.array([True, True]))
    np.testing.assert_allclose(error, offsets_mm.mean(axis=1))
    # change 1 at 5 (goal 1): 20 mm before, 80 at 10, 21 (within 10 %) at 20; change 2 at 25
    # (goal 0): 12 mm before, 60 at 30, 11 at 40
    assert recovery_times(metrics, setup) == [15, 15]
    assert np.isnan(goal_error_mm_of(prediction, MOTOR.to_motor(goal_mm), 750.0, np.zeros(2, bool))).all()


def test_a_shipped_run_replays_its_growth_stages_from_the_driver_s_scans(small_bed, tmp_path, monkeypatch):
    """A Ray node gets every stage's scan from the driver: it scans nothing itself, and its
    replay of the grown stage is the driver's."""
    from agent.runs.shipped_inputs import gather_inputs

    config = bed_config(small_bed, "replay", **{"simulator.scan_spacing_mm": 150.0, "cae.start": "random"})
    driver = growing(config, ("gray",))
    shipped = gather_inputs(config)  # on the driver, from its cache
    points = driver.recorded.positions_mm[np.all(driver.recorded.positions_mm <= 750.0, axis=1)]
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "node"))  # a node's own, empty cache
    node = shipped.simulator(config, progress=False)
    try:
        for sim in (driver, node):
            sim.set_stage(1)
        assert all(same(a, b) for a, b in zip(rendered(driver, points), rendered(node, points), strict=True))
    finally:
        driver.close()
        node.close()
    assert not list((tmp_path / "node").rglob("scans"))  # every stage came shipped
