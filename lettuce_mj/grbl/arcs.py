"""G2/G3 arcs cut into straight segments as Grbl v1.1 does, within ``$12`` (arc tolerance).

The number of segments keeps each chord within the tolerance of the circle; the points step
round the centre by a small-angle rotation, recomputed exactly every
:data:`EXACT_EVERY` segments so that rounding does not build up, and the last segment ends at
the programmed target. A helix spreads its linear axis evenly over the segments.
"""

from __future__ import annotations

import math

import numpy as np

EXACT_EVERY = 12  # segments between two exact recomputations of the point on the circle
FULL_TURN_EPSILON = 5e-7  # radians: an arc ending where it starts is a full turn


def arc_points(
    start: np.ndarray,
    target: np.ndarray,
    offset: tuple[float, float],
    axes: tuple[int, int, int],
    clockwise: bool,
    tolerance_mm: float,
) -> list[np.ndarray]:
    """The segments' end points (machine mm) from ``start`` to ``target`` round the centre at
    ``offset`` from ``start`` in the plane of ``axes`` (first, second, linear axis)."""
    first, second, linear = axes
    center = (start[first] + offset[0], start[second] + offset[1])
    radius = math.hypot(*offset)
    r0, r1 = -offset[0], -offset[1]  # the start, from the centre
    t0, t1 = target[first] - center[0], target[second] - center[1]
    travel = math.atan2(r0 * t1 - r1 * t0, r0 * t0 + r1 * t1)
    if clockwise and travel >= -FULL_TURN_EPSILON:
        travel -= 2 * math.pi
    elif not clockwise and travel <= FULL_TURN_EPSILON:
        travel += 2 * math.pi
    chord = math.sqrt(tolerance_mm * (2 * radius - tolerance_mm)) if 2 * radius > tolerance_mm else 0.0
    segments = int(math.floor(abs(0.5 * travel * radius) / chord)) if chord > 0 else 0
    points: list[np.ndarray] = []
    if segments:
        theta = travel / segments
        rise = (target[linear] - start[linear]) / segments
        cos_t = 2.0 - theta * theta  # the rotation by theta, to third order
        sin_t = theta * 0.16666667 * (cos_t + 4.0)
        cos_t *= 0.5
        point, since_exact = start.astype(float).copy(), 0
        for index in range(1, segments):
            if since_exact < EXACT_EVERY:
                r0, r1 = r0 * cos_t - r1 * sin_t, r0 * sin_t + r1 * cos_t
                since_exact += 1
            else:
                cos_i, sin_i = math.cos(index * theta), math.sin(index * theta)
                r0 = -offset[0] * cos_i + offset[1] * sin_i
                r1 = -offset[0] * sin_i - offset[1] * cos_i
                since_exact = 0
            point = point.copy()
            point[first], point[second] = center[0] + r0, center[1] + r1
            point[linear] += rise
            points.append(point)
    points.append(target.astype(float).copy())
    return points


def arc_length(start: np.ndarray, points: list[np.ndarray]) -> float:
    """The path's length along the segments."""
    path = np.vstack([start, *points])
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
