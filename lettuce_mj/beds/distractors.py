"""A layout's distractors built into its scene, and described for the simulator that redraws them.

:func:`add_distractors` adds what each distractor needs to the scene's spec (a noisy TV's
tiles, a flicker's spotlight; wind moves plants the layout already has) and returns one plain
entry per distractor for ``Scene.metadata["distractors"]``: its kind, its region, the names
of the geoms, bodies or light it changes, its parameters, and ``reach_mm``, the rectangle
outside which it changes no pixel. lettuce_mj.sim.distractor_draws reads these entries;
the simulator layer never sees a layout.

Reach: the noisy TV changes its tiles only, so its reach is its region. Wind moves whole
plants, so its reach also holds the canopy of every plant it moves, grown by the shift.
MuJoCo lights per vertex and draws the soil in quads of about 100 mm, so a spotlight's light
spreads up to a quad's diagonal past its cone; a flicker's reach is its lit circle grown by
that diagonal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from lettuce_mj.beds.layout import Distractor, Layout
from lettuce_mj.sim._gl import import_mujoco

mujoco = import_mujoco()

PREFIX = "distractor_"
TILE_LIFT_M = 0.0005  # tiles float this far above the soil, well within depth precision
TILE_BASE_RGBA = (0.5, 0.5, 0.5, 1.0)  # their colour between samples (overviews, exports)
SOIL_LIGHT_SPILL_MM = 100.0 * math.sqrt(2)  # the diagonal of the soil's lighting quads (measured)

Rect = tuple[float, float, float, float]


def add_distractors(spec: mujoco.MjSpec, layout: Layout, plant_bodies: Sequence[str]) -> list[dict[str, Any]]:
    """Add ``layout``'s distractors to ``spec`` (``plant_bodies[i]`` is plant i's body) and
    return their entries for ``Scene.metadata["distractors"]``, in layout order."""
    entries = []
    for index, distractor in enumerate(layout.distractors):
        name = f"{PREFIX}{index}"
        entry: dict[str, Any] = {"kind": distractor.kind, "region_mm": list(distractor.region_mm)}
        if distractor.kind == "noisy-tv":
            entry |= {"geoms": _add_tiles(spec, name, distractor), "reach_mm": list(distractor.region_mm)}
        elif distractor.kind == "wind":
            moved = [i for i, p in enumerate(layout.plants) if _inside(distractor.region_mm, p.x_mm, p.y_mm)]
            entry |= {
                "bodies": [plant_bodies[i] for i in moved],
                "shift_mm": distractor.shift_mm,
                "turn_deg": distractor.turn_deg,
                "reach_mm": list(_wind_reach(distractor, layout, moved)),
            }
        else:
            entry |= {
                "light": _add_spotlight(spec, name, distractor),
                "intensity": list(distractor.intensity),
                "reach_mm": list(_grown(_lit_square(distractor.region_mm), SOIL_LIGHT_SPILL_MM)),
            }
        entries.append(entry)
    return entries


def _inside(region: Rect, x_mm: float, y_mm: float) -> bool:
    x0, y0, x1, y1 = region
    return x0 <= x_mm <= x1 and y0 <= y_mm <= y1


def _grown(rect: Rect, margin_mm: float) -> Rect:
    x0, y0, x1, y1 = rect
    return x0 - margin_mm, y0 - margin_mm, x1 + margin_mm, y1 + margin_mm


def _add_tiles(spec: mujoco.MjSpec, name: str, distractor: Distractor) -> list[str]:
    """``tiles`` x ``tiles`` flat tiles covering the region (planes: two triangles each)."""
    x0, y0, x1, y1 = distractor.region_mm
    n = distractor.tiles
    width, height = (x1 - x0) / n, (y1 - y0) / n
    names = []
    for row in range(n):
        for column in range(n):
            tile = f"{name}_tile_{row * n + column}"
            spec.worldbody.add_geom(
                name=tile,
                type=mujoco.mjtGeom.mjGEOM_PLANE,
                # the third size is the plane's rendering grid: one quad for the whole tile
                size=[width / 2000, height / 2000, max(width, height) / 1000],
                pos=[(x0 + width * (column + 0.5)) / 1000, (y0 + height * (row + 0.5)) / 1000, TILE_LIFT_M],
                rgba=list(TILE_BASE_RGBA),
                contype=0,
                conaffinity=0,
                group=0,
            )
            names.append(tile)
    return names


def _lit_square(region: Rect) -> Rect:
    """The bounding square of the spotlight's circle: the largest circle inside the region."""
    x0, y0, x1, y1 = region
    radius = min(x1 - x0, y1 - y0) / 2
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return cx - radius, cy - radius, cx + radius, cy + radius


def _add_spotlight(spec: mujoco.MjSpec, name: str, distractor: Distractor) -> str:
    """A spotlight straight down over the region, lighting the largest circle inside it."""
    x0, y0, x1, y1 = _lit_square(distractor.region_mm)
    height = distractor.height_mm
    low, high = distractor.intensity
    light = spec.worldbody.add_light(
        name=f"{name}_light", pos=[(x0 + x1) / 2000, (y0 + y1) / 2000, height / 1000], dir=[0, 0, -1]
    )
    light.type = mujoco.mjtLightType.mjLIGHT_SPOT
    light.cutoff = math.degrees(math.atan((x1 - x0) / 2 / height))
    light.exponent = 0  # even light to the cone's edge
    light.diffuse = [min(max(0.0, low), high)] * 3  # between samples: off, if the range allows it
    light.ambient = [0, 0, 0]
    light.specular = [0, 0, 0]
    light.castshadow = False
    return f"{name}_light"


def _wind_reach(distractor: Distractor, layout: Layout, moved: list[int]) -> Rect:
    """The region and the canopy of every plant the wind moves, shifted as far as it may go."""
    reach = distractor.region_mm
    for index in moved:
        plant = layout.plants[index]
        radius = plant.radius_mm + distractor.shift_mm * math.sqrt(2)
        x0, y0, x1, y1 = reach
        reach = (
            min(x0, plant.x_mm - radius),
            min(y0, plant.y_mm - radius),
            max(x1, plant.x_mm + radius),
            max(y1, plant.y_mm + radius),
        )
    return reach
