"""The grid that recorded photos' positions form: its spacing and extent, inferred and checked.

A scan store holds a complete grid (:class:`~lettuce_mj.datasets.grid.Grid`: one spacing
on x and y, an extent on each, every point present), which is what the replay and the agent
assume. :func:`photo_grid` infers that grid from the positions of a set of photos and says
in one line what keeps them from forming one: two photos at one position, a photo off the
grid, different spacings on x and y, a grid point without a photo.
Positions count as on the grid within ``tolerance_mm`` (robots log positions rounded or
slightly off); the store records the grid's exact positions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lettuce_mj.datasets.grid import Grid


class PhotoGridError(ValueError):
    """Photo positions that do not form a complete grid."""


def photo_grid(
    positions_mm: np.ndarray, labels: Sequence[str], tolerance_mm: float
) -> tuple[Grid, np.ndarray]:
    """The grid ``positions_mm`` (N, 2) form, and for each grid point (y-major) its photo's index.

    ``labels`` name the photos in the errors (a file name, or a CSV row). Raises
    :class:`PhotoGridError` naming the photo (or the grid point) at fault and the fix.
    """
    positions_mm = np.asarray(positions_mm, dtype=np.float64).reshape(-1, 2)
    if not (math.isfinite(tolerance_mm) and tolerance_mm >= 0):
        raise PhotoGridError(f"tolerance {tolerance_mm} mm: give a distance >= 0 in mm")
    _check_distinct(positions_mm, labels)
    x_axis, y_axis = _axis(positions_mm, 0, tolerance_mm), _axis(positions_mm, 1, tolerance_mm)
    grid = _grid(x_axis, y_axis, tolerance_mm)
    # nothing the size of the grid is made before it is known to hold one photo per point: a
    # stray position (x = 1e9 mm) spans a grid of millions of points
    low = np.array([grid.x_extent_mm[0], grid.y_extent_mm[0]])
    counts = np.array([x_axis[2], y_axis[2]])
    index = np.rint((positions_mm - low) / grid.spacing_mm).astype(np.int64)
    off = np.abs(positions_mm - (low + index * grid.spacing_mm)).max(axis=1) > tolerance_mm
    off |= ((index < 0) | (index >= counts)).any(axis=1)
    if off.any():
        photo = int(np.flatnonzero(off)[0])
        nearest = low + np.clip(index[photo], 0, counts - 1) * grid.spacing_mm
        raise PhotoGridError(
            f"{labels[photo]} at {_mm(positions_mm[photo])} mm is off the {_described(grid)} that the other "
            f"photos form (nearest point {_mm(nearest)} mm, more than {tolerance_mm:g} mm away); fix its "
            "position or remove it"
        )
    flat = index[:, 1] * counts[0] + index[:, 0]
    order = np.argsort(flat, kind="stable")
    points = flat[order]
    shared = np.flatnonzero(points[1:] == points[:-1])
    if len(shared):
        first, second = order[shared[0]], order[shared[0] + 1]
        raise PhotoGridError(
            f"{labels[first]} and {labels[second]} are both at the grid point "
            f"{_mm(_point_mm(grid, counts, points[shared[0]]))} mm (within {tolerance_mm:g} mm); keep one "
            "of them"
        )
    _check_complete(grid, counts, points, positions_mm, labels)
    return grid, order  # the photos by point: one at each, in the grid's y-major order


def _check_complete(
    grid: Grid, counts: np.ndarray, points: np.ndarray, positions_mm: np.ndarray, labels: Sequence[str]
) -> None:
    """Refuse a grid with a point that has no photo (``points``: the photos' grid points, sorted)."""
    size = int(counts[0] * counts[1])
    if size == len(points):
        return
    missing = size - len(points)
    if missing > len(points):  # mostly empty: the positions that span it are the likelier fault
        far = int(np.argmax(np.abs(positions_mm - np.median(positions_mm, axis=0)).max(axis=1)))
        raise PhotoGridError(
            f"the {_described(grid)} that the photos span has {missing:,} of its {size:,} points without a "
            f"photo: {labels[far]} at {_mm(positions_mm[far])} mm is the farthest from the others; fix its "
            "position or remove it"
        )
    gaps = np.flatnonzero(points != np.arange(len(points)))
    first_missing = int(gaps[0]) if len(gaps) else len(points)
    raise PhotoGridError(
        f"the {_described(grid)} has no photo at {_mm(_point_mm(grid, counts, first_missing))} mm "
        f"({missing} of the {size} points have none); add the photos taken there: replay "
        "needs every grid point"
    )


def _point_mm(grid: Grid, counts: np.ndarray, point: int) -> np.ndarray:
    """The position of the grid point ``point`` (y-major index)."""
    column, row = int(point) % int(counts[0]), int(point) // int(counts[0])
    return np.array(
        [grid.x_extent_mm[0] + column * grid.spacing_mm, grid.y_extent_mm[0] + row * grid.spacing_mm]
    )


def _check_distinct(positions_mm: np.ndarray, labels: Sequence[str]) -> None:
    first: dict[tuple[float, float], int] = {}
    for photo, position in enumerate(map(tuple, positions_mm.tolist())):
        if position in first:
            raise PhotoGridError(
                f"{labels[first[position]]} and {labels[photo]} both give the position "
                f"{_mm(position)} mm; keep one of them"
            )
        first[position] = photo


def _axis(positions_mm: np.ndarray, axis: int, tolerance_mm: float) -> tuple[float, float, int]:
    """(low, spacing, count) of the grid along ``axis`` (0: x, 1: y).

    Values within the tolerance of each other are one grid coordinate. The spacing is the
    median step between neighbouring photos of a row (of a column, for y), and the origin
    the coordinate that puts the most photos on the grid: a stray photo is then named as
    off the grid instead of halving the spacing or shifting the grid.
    """
    name = "xy"[axis]
    coordinates, cluster = _clusters(positions_mm[:, axis], tolerance_mm)
    if len(coordinates) < 2:
        raise PhotoGridError(
            f"every photo is at {name} = {coordinates[0]:g} mm; a grid needs at least 2 positions "
            "on x and on y"
        )
    _, line = _clusters(positions_mm[:, 1 - axis], tolerance_mm)
    order = np.lexsort((cluster, line))  # by line, then along it
    steps = np.diff(coordinates[cluster[order]])[line[order][1:] == line[order][:-1]]
    steps = steps[steps > 0]
    spacing = float(np.median(steps if len(steps) else np.diff(coordinates)))
    if spacing <= 2 * tolerance_mm:
        raise PhotoGridError(
            f"the positions on {name} are {spacing:g} mm apart, within twice the tolerance of "
            f"{tolerance_mm:g} mm; give a smaller --tolerance-mm"
        )
    photos = np.bincount(cluster, minlength=len(coordinates))
    members = coordinates[_on_the_fullest_grid(coordinates, photos, spacing, tolerance_mm)]
    decimals = max(0, math.ceil(-math.log10(tolerance_mm))) if tolerance_mm > 0 else 12
    low, spacing = round(float(members[0]), decimals), round(spacing, decimals)
    return low, spacing, int(round((members[-1] - low) / spacing)) + 1


def _on_the_fullest_grid(
    coordinates: np.ndarray, photos: np.ndarray, spacing: float, tolerance_mm: float
) -> np.ndarray:
    """Which ``coordinates`` are on the grid of ``spacing`` through one of them that holds the
    most photos (``photos`` at each; the lowest such origin on a tie), within the tolerance.

    Two coordinates are on one grid when their phases (coordinate modulo spacing) are within
    the tolerance around the circle of the spacing: the photos near each phase are counted
    from the phases sorted, not by comparing all pairs, which noisy positions (each its own
    coordinate) would make millions of.
    """
    phase = np.mod(coordinates, spacing)
    within = tolerance_mm + 8 * np.spacing(max(float(np.abs(coordinates).max()), spacing))  # + rounding
    order = np.argsort(phase)
    ring = np.concatenate([phase[order] - spacing, phase[order], phase[order] + spacing])  # once around
    photos_to = np.concatenate([[0], np.cumsum(np.tile(photos[order], 3))])
    near = photos_to[np.searchsorted(ring, phase + within, side="right")]
    near -= photos_to[np.searchsorted(ring, phase - within, side="left")]
    apart = np.abs(phase - phase[int(np.argmax(near))])
    return np.minimum(apart, spacing - apart) <= within  # a window < spacing: each counted once


def _clusters(values: np.ndarray, tolerance_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """The coordinates ``values`` take (ascending: means of runs of values less than the
    tolerance apart) and each value's coordinate index."""
    order = np.argsort(values, kind="stable")
    ordered = values[order]
    sorted_cluster = np.cumsum(np.concatenate([[True], np.diff(ordered) > tolerance_mm])) - 1
    cluster = np.empty(len(values), dtype=np.int64)
    cluster[order] = sorted_cluster
    coordinates = np.bincount(sorted_cluster, weights=ordered) / np.bincount(sorted_cluster)
    return coordinates, cluster


def _grid(x_axis: tuple[float, float, int], y_axis: tuple[float, float, int], tolerance_mm: float) -> Grid:
    (x_low, x_spacing, nx), (y_low, y_spacing, ny) = x_axis, y_axis
    if abs(x_spacing - y_spacing) > tolerance_mm:
        raise PhotoGridError(
            f"the photos are {x_spacing:g} mm apart on x and {y_spacing:g} mm on y; a scan store's grid "
            "has one spacing on both axes: import every other row or column to make them equal"
        )
    # both ends from the one spacing, so that each axis keeps its count of points
    return Grid(x_spacing, x_low, x_low + x_spacing * (nx - 1), y_low, y_low + x_spacing * (ny - 1))


def _described(grid: Grid) -> str:
    (x_low, x_high), (y_low, y_high) = grid.x_extent_mm, grid.y_extent_mm
    return f"{grid.spacing_mm:g} mm grid over x {x_low:g}..{x_high:g} mm and y {y_low:g}..{y_high:g} mm"


def _mm(position: Sequence[float] | np.ndarray) -> str:
    return "(" + ", ".join(f"{float(v):g}" for v in position) + ")"
