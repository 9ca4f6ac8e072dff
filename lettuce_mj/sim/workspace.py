"""The gantry's workspace and the checks every command goes through (units: mm)."""

from __future__ import annotations

import numpy as np

WORKSPACE_MM = (0.0, 750.0)  # soft limits on x and y, as Grbl enforces them


def parse_target(target: tuple) -> np.ndarray:
    """Accept ``(x, y)`` as two numbers or one array-like of shape (2,); return float64 (2,)."""
    values = target[0] if len(target) == 1 else target
    if isinstance(values, str) or any(
        isinstance(v, str | bytes) for v in np.ravel(np.asarray(values, object))
    ):
        raise ValueError(f"command {values!r} holds text; give x and y in mm as numbers")
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"command {values!r} is not numeric; give x and y in mm") from error
    if array.shape != (2,):
        raise ValueError(
            f"command has shape {array.shape}; give one (x, y) target in mm, e.g. move_to(120, 340)"
        )
    return array


def check_target(target_mm: np.ndarray, clip: bool = False) -> tuple[np.ndarray, bool]:
    """Validate a target against the workspace; return (target, whether it was clipped).

    NaN and inf are always rejected. Out-of-range targets raise unless ``clip`` is set,
    in which case they are clamped into the workspace.
    """
    low, high = WORKSPACE_MM
    if not np.all(np.isfinite(target_mm)):
        raise ValueError(f"command {target_mm.tolist()} mm is not finite; give finite x and y in mm")
    inside = np.all((target_mm >= low) & (target_mm <= high))
    if inside:
        return target_mm, False
    if not clip:
        raise ValueError(
            f"command {target_mm.tolist()} mm is outside the workspace [{low:g}, {high:g}] mm "
            "on x and y; move inside it, or pass clip=True to clamp"
        )
    return np.clip(target_mm, low, high), True


def kinematic_path(start_mm: np.ndarray, end_mm: np.ndarray, spacing_mm: float) -> np.ndarray:
    """Points on the straight segment from start (excluded) to end (included).

    Points lie every ``spacing_mm`` from the start; the end is always the last point,
    so a zero-length move gives just the end.
    """
    if not spacing_mm > 0:
        raise ValueError(f"spacing_mm={spacing_mm}; the sample spacing must be > 0 mm")
    delta = end_mm - start_mm
    distance = float(np.hypot(*delta))
    steps = np.arange(1, int(np.floor(distance / spacing_mm)) + 1) * spacing_mm
    steps = steps[steps < distance - 1e-9]
    fractions = np.append(steps / distance if distance > 0 else steps, 1.0)
    return start_mm + fractions[:, None] * delta
