"""Shared fixtures: small real scenes and gantries (real MuJoCo, real offscreen rendering)."""

import pytest

from lettuce_mj.gantry import Gantry, GantryConfig
from lettuce_mj.scene import Marker, marker_scene


@pytest.fixture(scope="session")
def one_marker_scene():
    return marker_scene([Marker(x_mm=300.0, y_mm=400.0, radius_mm=20.0, height_mm=10.0)])


@pytest.fixture
def make_gantry(one_marker_scene):
    gantries = []

    def make(**config):
        gantry = Gantry(one_marker_scene, GantryConfig(**config))
        gantries.append(gantry)
        return gantry

    yield make
    for gantry in gantries:
        gantry.close()
