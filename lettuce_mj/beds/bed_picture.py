"""A picture of a bed: the top-down overview with numbered camera footprints, and a strip of
the 64x64 views the agent sees there (RGB above grayscale, enlarged 3x). BGR uint8 arrays."""

from __future__ import annotations

import cv2
import numpy as np

from lettuce_mj.beds.bed import overview_pixel, render_overview
from lettuce_mj.sim.gantry import Gantry, GantryConfig
from lettuce_mj.sim.scene import Scene
from lettuce_mj.sim.workspace import WORKSPACE_MM

WHITE = (255, 255, 255)


def bed_picture(scene: Scene, size: int, views: int, camera_height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The overview (size x size) and the strip of ``views`` camera views, both BGR."""
    overview = np.ascontiguousarray(render_overview(scene, size)[..., ::-1])
    config = GantryConfig(channels=("rgb", "gray"), rgb_size=(64, 64), gray_size=(64, 64))
    tiles = []
    with Gantry(scene, config) as gantry:
        fovy_rad = np.radians(gantry.camera.intrinsics(64, 64).fovy_deg)
        half_footprint_mm = camera_height_m * 1000 * np.tan(fovy_rad / 2)
        for number, position in enumerate(view_positions(scene.metadata["plants"], views), 1):
            sample = gantry.render_at(position)
            tiles.append(_tile(sample.images["rgb"][0], sample.images["gray"][0], number))
            corners = overview_pixel(scene, position + half_footprint_mm * np.array([[-1, 1], [1, -1]]), size)
            p0, p1 = (tuple(int(round(v)) for v in c) for c in corners)
            cv2.rectangle(overview, p0, p1, WHITE, 1)
            cv2.putText(
                overview, str(number), (p0[0] + 4, p0[1] + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, WHITE, 1
            )
    return overview, np.concatenate(tiles, axis=1)


def stacked(overview: np.ndarray, strip: np.ndarray) -> np.ndarray:
    """The strip scaled to the overview's width, below it."""
    width = overview.shape[1]
    height = round(strip.shape[0] * width / strip.shape[1])
    return np.concatenate([overview, cv2.resize(strip, (width, height), interpolation=cv2.INTER_NEAREST)])


def view_positions(plants: list[dict], views: int) -> list[np.ndarray]:
    """Camera positions (mm): over plants spread through the layout, and one workspace corner."""
    low, high = WORKSPACE_MM
    picks: list[int] | np.ndarray = []
    if plants:
        picks = np.linspace(0, len(plants) - 1, max(1, views - 1)).round().astype(int)
    positions = [np.clip([plants[i]["x_mm"], plants[i]["y_mm"]], low, high) for i in picks]
    return [*positions, np.array([low, low])][:views]


def _tile(rgb: np.ndarray, gray: np.ndarray, number: int) -> np.ndarray:
    """One view: RGB over grayscale, 3x nearest-neighbour, numbered, with a white gap on the right."""
    pair = np.concatenate([rgb[..., ::-1], cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)])
    tile = cv2.resize(pair, (192, 384), interpolation=cv2.INTER_NEAREST)
    cv2.putText(tile, str(number), (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, WHITE, 2)
    return np.pad(tile, ((0, 0), (0, 4), (0, 0)), constant_values=255)
