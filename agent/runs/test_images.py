"""The held-out test set: images rendered at positions off the replayed grid, inside the
reachable workspace, so that no test image is ever a sample the agent saw (``data.test_from
= "off-grid"``, the default).

The positions are the centres of the cells of the image set's grid (grid + half a
spacing), drawn without replacement from the setup stream, or from ``data.test_seed`` to
keep one test set across seeds; the images are rendered once and cached by the scene's
fingerprint, the positions and the channels.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from contextlib import AbstractContextManager

import numpy as np

from agent.cache import cache_dir
from agent.config_checks import lower_to
from agent.runs.config import RunConfig
from agent.runs.data import ImageSet, load_images, save_images

Render = Callable[[float, float], object]
"""``render(x_mm, y_mm)`` -> one sample (agent.learner.simulator.Samples) taken there."""


def _cell_axis(workspace_mm: tuple[float, float], spacing_mm: float) -> np.ndarray:
    low, high = workspace_mm
    return np.arange(low + spacing_mm / 2, high, spacing_mm)


def check_cell_count(
    workspace_mm: tuple[float, float], spacing_mm: float, count: int, key: str = "data.test_size"
) -> None:
    """Whether the ``spacing_mm`` grid over the workspace has ``count`` cell centres (the
    setting ``key``) to take images at."""
    cells = len(_cell_axis(workspace_mm, spacing_mm)) ** 2
    if cells < count:
        raise ValueError(
            f"{key} = {count} exceeds the {cells} cell centres of a {spacing_mm:g} mm grid "
            f"over {workspace_mm[0]:g}..{workspace_mm[1]:g} mm; {lower_to(key, cells)}"
        )


def off_grid_positions(
    workspace_mm: tuple[float, float],
    spacing_mm: float,
    count: int,
    rng: np.random.Generator,
    key: str = "data.test_size",
) -> np.ndarray:
    """(count, 2) distinct cell centres of the ``spacing_mm`` grid from the workspace's low
    corner, all inside the workspace ``(low, high)``; ``key``: the setting ``count`` is."""
    check_cell_count(workspace_mm, spacing_mm, count, key)
    axis = _cell_axis(workspace_mm, spacing_mm)
    cells = np.array([(x, y) for y in axis for x in axis])
    return cells[np.sort(rng.choice(len(cells), count, replace=False))]


def test_positions(
    config: RunConfig, workspace_mm: tuple[float, float], spacing_mm: float, setup_rng: np.random.Generator
) -> np.ndarray:
    """The run's off-grid test positions: from the setup stream, or from ``data.test_seed``."""
    seed = config.data.test_seed
    rng = setup_rng if seed < 0 else np.random.default_rng(seed)
    return off_grid_positions(workspace_mm, spacing_mm, config.data.test_size, rng)


def unreachable_goal_positions(
    config: RunConfig, workspace_mm: tuple[float, float], spacing_mm: float
) -> np.ndarray:
    """Where the ``goals.unreachable`` images of the other bed are taken: cell centres drawn
    from a stream of their own, so the bed's goals and test set are those of a run without them."""
    rng = np.random.default_rng([config.seed, config.goals.unreachable_bed_seed, 2])
    return off_grid_positions(workspace_mm, spacing_mm, config.goals.unreachable, rng, "goals.unreachable")


def noise_goal_images(config: RunConfig, positions_mm: np.ndarray, size: int) -> ImageSet:
    """``goals.unreachable_kind = "noise"``: one image of uniformly random gray pixels per
    position, from a stream of the run's seed of their own. No view of any bed looks like
    them, so no command brings the camera closer to one: a goal that cannot be learned."""
    rng = np.random.default_rng([config.seed, config.goals.unreachable_bed_seed, 3])
    return ImageSet(positions_mm, rng.integers(0, 256, (len(positions_mm), size, size), dtype=np.uint8))


def grid_spacing(positions_mm: np.ndarray) -> float:
    """The spacing of the grid an image set was taken on (one spacing on x and y, each axis its
    own extent): its smallest step along either axis, every coordinate a whole number of steps
    from the lowest on its axis."""
    coordinates = [np.unique(np.round(positions_mm[:, axis], 6)) for axis in (0, 1)]
    steps = np.concatenate([np.diff(values) for values in coordinates])
    spacing = float(steps.min()) if len(steps) else 0.0
    lowest = np.array([values[0] for values in coordinates])
    offsets = (positions_mm - lowest) / spacing if spacing else np.ones(1) / 2
    if not np.allclose(offsets, np.round(offsets), atol=1e-3):
        raise ValueError(
            "data.test_from = 'off-grid' renders test images between the points of the image set's "
            "grid, but its positions form no grid of one spacing: set data.test_from = 'all' or "
            "'cae-held-out'"
        )
    return spacing


def rendered_images(
    positions_mm: np.ndarray,
    renderer: Callable[[], AbstractContextManager[Render]],
    scene_key: str,
    channels: tuple[str, ...],
) -> ImageSet:
    """The images taken at ``positions_mm`` by the render function that ``renderer()`` opens
    (only on a cache miss)."""
    digest = hashlib.sha256(np.ascontiguousarray(positions_mm, np.float64).tobytes())
    digest.update("-".join(channels).encode())
    path = cache_dir() / "test-sets" / f"{scene_key}-{digest.hexdigest()[:16]}.npz"
    if path.exists():
        return load_images(path)
    with renderer() as render:
        samples = [render(x, y) for x, y in positions_mm]
    gray = np.stack([sample.gray[0] for sample in samples])  # type: ignore[attr-defined]
    depth = (
        np.stack([sample.images["depth"][0] for sample in samples])  # type: ignore[attr-defined]
        if "depth" in channels
        else None
    )
    images = ImageSet(np.asarray(positions_mm, np.float64), gray, depth)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_images(path, images)
    return images
