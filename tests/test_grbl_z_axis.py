"""The z axis: at home every render is bit-identical to the gantry without it; Grbl moves it."""

import urllib.request

import cv2
import numpy as np
import pytest
from grbl_client import unlocked_emulator

from lettuce_mj.grbl.server import ServerConfig
from lettuce_mj.sim.gantry import Gantry, GantryConfig
from lettuce_mj.sim.scene import (
    PLACEHOLDER_MARKERS,
    add_marker,
    compile_scene,
    gantry_spec,
    placeholder_scene,
)

CHANNELS = ("gray", "rgb", "depth", "segmentation")


def scene_without_z_axis():
    """The placeholder scene as it was before the z joint: the plate fixed under the carriage."""
    spec = gantry_spec()
    spec.delete(spec.actuator("z"))
    spec.delete(spec.joint("z"))
    home = spec.key("home")
    home.qpos, home.ctrl = [0.0, 0.0], [0.0, 0.0]
    plate = spec.body("z_plate")
    plate.gravcomp, plate.mass, plate.inertia = 0.0, 0.0, [0.0, 0.0, 0.0]
    spec.body("x_carriage").mass = 0.8
    names = [f"marker_{i}" for i in range(len(PLACEHOLDER_MARKERS))]
    for name, marker in zip(names, PLACEHOLDER_MARKERS, strict=True):
        add_marker(spec, name, marker)
    return compile_scene(spec, names, 0.4)


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_renders_with_z_at_home_are_bit_identical_to_the_gantry_without_z(mode):
    config = GantryConfig(mode=mode, channels=CHANNELS, rgb_size=(64, 64))
    with Gantry(placeholder_scene(), config) as with_z, Gantry(scene_without_z_axis(), config) as without:
        assert with_z.model.nq == 3 and without.model.nq == 2
        for target in [(0.0, 0.0), (200.0, 300.0), (550.0, 600.0), (750.0, 12.5)]:
            new, old = (
                g.move_to(*target) if mode == "physics" else g.render_at(*target) for g in (with_z, without)
            )
            np.testing.assert_array_equal(new.positions_mm, old.positions_mm)
            np.testing.assert_array_equal(new.times_s, old.times_s)
            for channel in CHANNELS:
                np.testing.assert_array_equal(new.images[channel], old.images[channel])


@pytest.fixture(scope="module")
def grbl():
    config = ServerConfig(realtime_factor=20.0, camera=("127.0.0.1", 0), image_size=(48, 64))
    with unlocked_emulator(config) as pair:
        yield pair


def test_grbl_moves_z_within_its_travel_and_the_view_narrows(grbl):
    client, server = grbl
    settings = dict(line.split("=") for line in client.send("$$")[:-1])
    assert settings["$132"] == "65.000"
    host, port = server.camera.address

    def image():
        png = urllib.request.urlopen(f"http://{host}:{port}/image.png", timeout=10).read()
        return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)

    client.send("G0 X200 Y300")
    assert client.wait_idle() == (200.0, 300.0, 0.0)
    high = image()
    client.send("G1 Z-60 F500")
    assert client.wait_idle() == (200.0, 300.0, -60.002)  # whole steps: 188.976 steps/mm, as Grbl counts
    low = image()
    green = [(view[..., 1].astype(int) - view[..., 2] > 40).sum() for view in (high, low)]
    assert green[1] > green[0] * 1.2  # the marker under the camera fills more of a lower view
    assert client.send("G0 Z-70") == ["ALARM:2"]
    client.reset()
    client.send("$X")
    assert client.send("$H") == ["ok"]
    assert client.state_and_position() == ("Idle", (0.0, 0.0, 0.0))
