"""Gantry motion: positions, sample order along moves, the three sample modes, bad commands."""

import math

import numpy as np
import pytest

from lettuce_mj.sim.gantry import Gantry, GantryConfig


def test_physics_move_ends_within_half_mm_of_target(make_gantry):
    gantry = make_gantry(mode="physics")
    for target in [(300.0, 0.0), (120.0, 640.0), (750.0, 750.0)]:
        samples = gantry.move_to(*target)
        assert np.abs(gantry.position() - target).max() <= 0.5
        np.testing.assert_allclose(samples.positions_mm[-1], gantry.position())


def test_physics_samples_are_ordered_along_the_path(make_gantry):
    gantry = make_gantry(mode="physics", sample_interval_s=0.02)
    samples = gantry.move_to(400.0, 300.0)
    assert len(samples) > 5
    direction = np.array([400.0, 300.0]) / 500.0
    progress = samples.positions_mm @ direction
    assert np.all(np.diff(progress) >= -0.5)  # critically damped: no overshoot beyond tolerance
    assert progress[0] < 100.0  # the first sample is taken early in the move
    assert np.all(np.diff(samples.times_s) > 0)


def test_kinematic_samples_lie_on_the_line_at_the_spacing(make_gantry):
    gantry = make_gantry(mode="kinematic", spacing_mm=40.0)
    gantry.teleport(100.0, 100.0)
    samples = gantry.move_to(400.0, 500.0)  # 500 mm long
    start, end = np.array([100.0, 100.0]), np.array([400.0, 500.0])
    distances = np.linalg.norm(samples.positions_mm - start, axis=1)
    np.testing.assert_allclose(distances[:-1], 40.0 * np.arange(1, 13))
    np.testing.assert_allclose(samples.positions_mm[-1], end)
    offset, direction = samples.positions_mm - start, end - start
    cross = offset[:, 0] * direction[1] - offset[:, 1] * direction[0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-6)
    assert len(samples) == math.floor(500 / 40) + 1
    assert samples.gray.shape == (len(samples), 64, 64)


def test_endpoint_mode_returns_only_the_target(make_gantry):
    gantry = make_gantry(mode="endpoint")
    samples = gantry.move_to(700.0, 20.0)
    assert len(samples) == 1
    np.testing.assert_allclose(samples.positions_mm, [[700.0, 20.0]])


def test_images_change_along_a_move(make_gantry):
    gantry = make_gantry(spacing_mm=50.0)
    gantry.teleport(300.0, 250.0)
    gray = gantry.move_to(300.0, 550.0).gray  # passes over the marker at (300, 400)
    assert len({image.tobytes() for image in gray}) == len(gray)


def test_teleport_and_position(make_gantry):
    gantry = make_gantry()
    np.testing.assert_allclose(gantry.teleport(123.0, 456.0), [123.0, 456.0])
    np.testing.assert_allclose(gantry.position(), [123.0, 456.0])
    np.testing.assert_allclose(gantry.teleport((5.0, 6.0)), [5.0, 6.0])


@pytest.mark.parametrize(
    "target, message",
    [
        ((751.0, 10.0), "outside the workspace"),
        ((10.0, -0.5), "outside the workspace"),
        ((float("nan"), 10.0), "not finite"),
        ((10.0, float("inf")), "not finite"),
        (((1.0, 2.0, 3.0),), "shape"),
        ((np.zeros((2, 2)),), "shape"),
        (("a", "b"), "holds text"),
        ((object(), 1.0), "not numeric"),
    ],
)
def test_bad_commands_raise_clear_errors(make_gantry, target, message):
    gantry = make_gantry()
    before = gantry.position().copy()
    for method in (gantry.move_to, gantry.render_at, gantry.teleport):
        with pytest.raises(ValueError, match=message):
            method(*target)
    np.testing.assert_array_equal(gantry.position(), before)


def test_clip_clamps_and_reports_it(make_gantry):
    gantry = make_gantry(mode="endpoint")
    samples = gantry.move_to(800.0, -20.0, clip=True)
    assert samples.clipped
    np.testing.assert_allclose(samples.target_mm, [750.0, 0.0])
    assert not gantry.move_to(10.0, 10.0, clip=True).clipped
    with pytest.raises(ValueError, match="not finite"):
        gantry.move_to(float("nan"), 0.0, clip=True)


@pytest.mark.parametrize(
    "config, field",
    [
        ({"mode": "teleport"}, "mode"),
        ({"spacing_mm": 0.0}, "spacing_mm"),
        ({"channels": ("ir",)}, "channels"),
        ({"gray_size": (0, 0)}, r"gray_size=\(0, 0\): give \(height, width\)"),
        ({"rgb_size": (64.5, 64)}, "rgb_size"),
        ({"gray_size": (64, 100_000)}, "from 1 to 4096"),
    ],
)
def test_bad_gantry_config_is_rejected(config, field):
    with pytest.raises(ValueError, match=field):
        GantryConfig(**config)


def test_view_culling_draws_the_same_pixels():
    from lettuce_mj.beds.bed import load_scene

    scene = load_scene()
    groups_before = scene.model.geom_group.copy()
    channels = ("gray", "rgb", "depth", "segmentation")
    culled = Gantry(scene, GantryConfig(channels=channels, rgb_size=(64, 96)))
    full = Gantry(scene, GantryConfig(channels=channels, rgb_size=(64, 96), cull=False))
    rng = np.random.default_rng(1)
    for position in [(0.0, 0.0), (750.0, 750.0), *rng.uniform(0, 750, (20, 2))]:
        a, b = culled.render_at(*position), full.render_at(*position)
        for channel in channels:
            np.testing.assert_array_equal(
                a.images[channel], b.images[channel], err_msg=f"{channel} at {position}"
            )
    np.testing.assert_array_equal(scene.model.geom_group, groups_before)  # restored after each render
    culled.close()
    full.close()


def test_text_commands_are_refused(make_gantry):
    gantry = make_gantry(mode="endpoint")
    with pytest.raises(ValueError, match="holds text; give x and y in mm as numbers"):
        gantry.move_to("100", "200")
    with pytest.raises(ValueError, match="holds text"):
        gantry.move_to(["100", 200.0])


def test_a_closed_gantry_does_not_reopen_its_camera(make_gantry):
    gantry = make_gantry(mode="endpoint")
    gantry.render_at(100.0, 100.0)
    gantry.close()
    with pytest.raises(RuntimeError, match="the camera was closed"):
        gantry.render_at(200.0, 200.0)
