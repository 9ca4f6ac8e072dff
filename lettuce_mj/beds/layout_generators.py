"""Seeded layout generators: a grid, crop rows, and Poisson-disk random placement.

Each returns a validated :class:`~lettuce_mj.beds.layout.Layout`; plants too big for the
spacing are shrunk (see :class:`PlantMix`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from lettuce_mj.beds.layout import Bed, Layout, LayoutError, Lighting, Plant, Soil, validate
from lettuce_mj.beds.plants import AGE_DAYS_RANGE, SIZE_RANGE
from lettuce_mj.beds.species import SPECIES
from lettuce_mj.sim.workspace import WORKSPACE_MM


@dataclass(frozen=True)
class PlantMix:
    """How generators draw each plant: species (uniformly), age range, size range."""

    species: tuple[str, ...] = ("butterhead", "romaine", "oakleaf", "brassica")
    age_days: tuple[float, float] = (24.0, 34.0)
    size: tuple[float, float] = (0.85, 1.1)

    def __post_init__(self) -> None:
        unknown = [s for s in self.species if s not in SPECIES]
        if unknown or not self.species:
            raise LayoutError(f"species {unknown or '[]'}: choose from {', '.join(SPECIES)}")
        ranges = (("age_days", self.age_days, AGE_DAYS_RANGE), ("size", self.size, SIZE_RANGE))
        for name, (low, high), bounds in ranges:
            if not bounds[0] <= low <= high <= bounds[1]:
                raise LayoutError(f"{name} range ({low}, {high}) must be increasing and within {bounds}")

    def draw(self, rng: np.random.Generator, x_mm: float, y_mm: float, max_radius_mm: float | None) -> Plant:
        plant = Plant(
            species=str(rng.choice(self.species)),
            x_mm=round(float(x_mm), 1),
            y_mm=round(float(y_mm), 1),
            seed=int(rng.integers(0, 2**31)),
            rotation_deg=round(float(rng.uniform(0, 360)), 1),
            age_days=round(float(rng.uniform(*self.age_days)), 1),
            size=round(float(rng.uniform(*self.size)), 3),
        )
        if max_radius_mm is not None and plant.radius_mm > max_radius_mm:
            # Shrink rather than fail, so a generator's spacing is always honoured.
            shrunk = math.floor(plant.size * max_radius_mm / plant.radius_mm * 1000) / 1000
            if shrunk < SIZE_RANGE[0]:
                raise LayoutError(
                    f"a {plant.species} of {plant.age_days:g} days does not fit in "
                    f"{2 * max_radius_mm:.0f} mm even at the smallest size; increase the spacing, "
                    "decrease the jitter, or use younger plants"
                )
            plant = replace(plant, size=shrunk)
        return plant


def _check_generator(**values: float) -> None:
    """Generator arguments: spacings and counts > 0, a jitter >= 0, all finite."""
    for name, value in values.items():
        least = 0 if name == "jitter_mm" else None
        if not (isinstance(value, int | float) and math.isfinite(value)) or (
            value < least if least is not None else value <= 0
        ):
            bound = ">= 0" if least is not None else "> 0"
            raise LayoutError(f"{name}={value}: must be a finite number {bound}")


def _layout(plants: list[Plant], name: str, bed: Bed | None, soil_seed: int, allow_overlap: bool) -> Layout:
    layout = Layout(tuple(plants), bed or Bed(), Soil(seed=soil_seed), Lighting(), allow_overlap, name)
    return validate(layout)


def grid_layout(
    seed: int,
    columns: int = 5,
    rows: int = 5,
    spacing_mm: float = 150.0,
    mix: PlantMix | None = None,
    origin_mm: tuple[float, float] | None = None,
    bed: Bed | None = None,
) -> Layout:
    """A ``columns`` x ``rows`` grid at ``spacing_mm``, centred on the workspace by default."""
    _check_generator(columns=columns, rows=rows, spacing_mm=spacing_mm)
    mix = mix or PlantMix()
    rng = np.random.default_rng(seed)
    centre = sum(WORKSPACE_MM) / 2
    x0, y0 = origin_mm or (centre - spacing_mm * (columns - 1) / 2, centre - spacing_mm * (rows - 1) / 2)
    plants = [
        mix.draw(rng, x0 + c * spacing_mm, y0 + r * spacing_mm, spacing_mm / 2)
        for r in range(rows)
        for c in range(columns)
    ]
    return _layout(plants, f"grid seed {seed}", bed, seed, False)


def rows_layout(
    seed: int,
    rows: int = 4,
    row_spacing_mm: float = 180.0,
    in_row_spacing_mm: float = 150.0,
    jitter_mm: float = 10.0,
    gap_probability: float = 0.1,
    mix: PlantMix | None = None,
    extent_mm: tuple[float, float] = (40.0, 710.0),
    bed: Bed | None = None,
) -> Layout:
    """Crop rows along x: ``rows`` rows ``row_spacing_mm`` apart, centred on the workspace in y,
    plants every ``in_row_spacing_mm`` over ``extent_mm`` in x, each moved by up to
    ``jitter_mm`` and missing with ``gap_probability`` (failed germination)."""
    if not 0 <= gap_probability < 1:
        raise LayoutError(f"gap_probability={gap_probability}: must be in [0, 1)")
    _check_generator(
        rows=rows, row_spacing_mm=row_spacing_mm, in_row_spacing_mm=in_row_spacing_mm, jitter_mm=jitter_mm
    )
    mix = mix or PlantMix()
    rng = np.random.default_rng(seed)
    centre = sum(WORKSPACE_MM) / 2
    max_radius = min(row_spacing_mm, in_row_spacing_mm) / 2 - jitter_mm
    if max_radius <= 0:
        raise LayoutError(
            f"jitter_mm={jitter_mm} leaves no room between plants; use less than half the spacing"
        )
    plants = []
    for r in range(rows):
        y = centre + (r - (rows - 1) / 2) * row_spacing_mm
        for x in np.arange(extent_mm[0], extent_mm[1] + 1e-9, in_row_spacing_mm):
            dx, dy = rng.uniform(-jitter_mm, jitter_mm, 2)
            if rng.random() >= gap_probability:
                plants.append(mix.draw(rng, x + dx, y + dy, max_radius))
    return _layout(plants, f"rows seed {seed}", bed, seed, False)


def random_layout(
    seed: int,
    count: int = 25,
    min_spacing_mm: float = 120.0,
    mix: PlantMix | None = None,
    region_mm: tuple[float, float] = (30.0, 720.0),
    bed: Bed | None = None,
) -> Layout:
    """Up to ``count`` plants placed by Poisson-disk sampling (Bridson's algorithm) over the
    square ``region_mm`` on x and y, no two closer than ``min_spacing_mm``."""
    _check_generator(count=count, min_spacing_mm=min_spacing_mm)
    mix = mix or PlantMix()
    rng = np.random.default_rng(seed)
    points = _poisson_disk(rng, region_mm, min_spacing_mm, count)
    plants = [mix.draw(rng, x, y, min_spacing_mm / 2) for x, y in points]
    return _layout(plants, f"random seed {seed}", bed, seed, False)


def _poisson_disk(
    rng: np.random.Generator, region: tuple[float, float], spacing: float, count: int, tries: int = 30
) -> list[tuple[float, float]]:
    low, high = region
    cell = spacing / math.sqrt(2)
    size = max(1, math.ceil((high - low) / cell))
    grid = -np.ones((size, size), dtype=int)
    points: list[tuple[float, float]] = []

    def cell_of(p: tuple[float, float]) -> tuple[int, int]:
        return min(size - 1, int((p[0] - low) / cell)), min(size - 1, int((p[1] - low) / cell))

    def fits(p: tuple[float, float]) -> bool:
        if not (low <= p[0] <= high and low <= p[1] <= high):
            return False
        cx, cy = cell_of(p)
        near = grid[max(0, cx - 2) : cx + 3, max(0, cy - 2) : cy + 3]
        return all(math.dist(p, points[k]) >= spacing for k in near[near >= 0])

    def add(p: tuple[float, float]) -> None:
        grid[cell_of(p)] = len(points)
        points.append(p)
        active.append(len(points) - 1)

    active: list[int] = []
    add((float(rng.uniform(low, high)), float(rng.uniform(low, high))))
    while active and len(points) < count:
        k = int(rng.integers(len(active)))
        base = points[active[k]]
        for _ in range(tries):
            angle, distance = rng.uniform(0, 2 * math.pi), rng.uniform(spacing, 2 * spacing)
            candidate = (base[0] + distance * math.cos(angle), base[1] + distance * math.sin(angle))
            if fits(candidate):
                add(candidate)
                break
        else:
            active.pop(k)
    return points
