"""Recorded-grid replay: the gantry's interface, answering each sample with a stored image.

This is the simulator the paper's agent ran on: a move's path is sampled exactly as the
live :class:`~lettuce_mj.sim.gantry.Gantry` samples it (kinematic, physics or endpoint mode,
the same workspace checks), and each sample gets the stored image of the grid point
nearest to its position instead of a render. Kinematic and endpoint moves are computed for
the whole path at once (positions exactly as the joints would report them); physics mode
steps the MuJoCo gantry model. Nothing is rendered and no GL context is created. Every
sample carries ``grid_index``, the index of its recorded image, so a learner can look up
what it computed once per recorded image (the agent's latent codes) instead of per sample.

The replayed channels are held in memory (a default scan's gray images take 102 MB).
A sample farther than one grid spacing from every recorded image (a move beyond the scanned
area) still gets the nearest image, with one warning; :meth:`ReplaySimulator.sampling_report`
counts them and gives the mean and worst distance, for a run's summary.

A store scanned in K variants (a bed with distractors, lettuce_mj.datasets.scan) answers a
sample whose grid point sees a distractor with one of its K variants, drawn from a stream
seeded by ``seed`` (one draw per sample, the simulator's state: :meth:`ReplaySimulator.state_dict`).
``recorded`` then holds the grid's images followed by every variant 1..K-1, so ``grid_index``
points at the very image a sample got.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from lettuce_mj.datasets.dataset import Dataset, open_dataset
from lettuce_mj.datasets.grid import GridImages
from lettuce_mj.sim.sampling import Channel, GantryConfig, MoveSamples, SampleMode
from lettuce_mj.sim.workspace import WORKSPACE_MM, check_target, kinematic_path, parse_target

if TYPE_CHECKING:
    from lettuce_mj.sim.gantry import Gantry


class ReplaySimulator:
    """The gantry's interface, answered with the nearest recorded image (no rendering).

    ``source`` is a scan store (a path or an open :class:`Dataset`) or images already in
    memory (:class:`GridImages`, e.g. from :func:`lettuce_mj.datasets.export.load_image_folder`).
    ``mode`` and ``spacing_mm`` sample moves as :class:`GantryConfig` does; further
    ``GantryConfig`` fields may be given as keywords. Positions in the returned samples are
    the gantry's positions along the path; the images are those of the nearest grid points
    (see :meth:`nearest_index`). Only ``mode="physics"`` builds a MuJoCo model: the bare
    gantry, whose actuators drive the moves.
    """

    workspace_mm = WORKSPACE_MM

    def __init__(
        self,
        source: Dataset | GridImages | str | Path,
        mode: SampleMode = "kinematic",
        spacing_mm: float = GantryConfig.spacing_mm,
        channels: tuple[Channel, ...] = ("gray",),
        seed: int = 0,
        **config: object,
    ) -> None:
        camera_height_m = None  # the scene's default
        self.layout: dict | None = None  # the layout a scan store records, for the world view
        self.camera: dict = {}  # the camera a scan store records (height, intrinsics)
        variants = None
        if isinstance(source, str | Path):
            source = open_dataset(source)
        if isinstance(source, Dataset):
            self.camera = source.metadata["camera"]
            camera_height_m = self.camera["height_m"]
            self.layout = source.metadata.get("layout", {}).get("json")
            if source.variant_count > 1 and not set(channels) - set(source.channels):
                variants = source.load_variants(channels)
            source = source.load(channels)
        missing = set(channels) - set(source.images)
        if missing:
            raise ValueError(
                f"replay source has no {', '.join(sorted(missing))} images; "
                f"replay one of {', '.join(source.images)}"
            )
        self._tree = cKDTree(source.positions_mm)  # of the grid points, not of their variants
        self.recorded, self._first_variant, self.variant_count = _with_variants(source, variants)
        self._variant_stream = np.random.default_rng(seed)
        self.grid_spacing_mm = _grid_spacing(self._tree)  # of the recording (config: of the sampling)
        self._distances = {"samples": 0, "sum_mm": 0.0, "worst_mm": 0.0, "outside": 0}
        sizes = {c: tuple(source.images[c].shape[1:3]) for c in channels}
        gray_size = next(
            (sizes[c] for c in ("gray", "depth", "segmentation") if c in sizes), GantryConfig.gray_size
        )
        gantry_config = GantryConfig(
            mode=mode,
            spacing_mm=spacing_mm,
            channels=channels,
            gray_size=gray_size,
            rgb_size=sizes.get("rgb", GantryConfig.rgb_size),
            **config,
        )
        self.config = gantry_config
        self.camera_height_m = camera_height_m
        self._position_mm = np.zeros(2)
        self._physics = self._bare_gantry() if mode == "physics" else None
        self._source_of_stage: Callable[[int], Dataset | GridImages | str | Path] | None = None
        self.stage = 0

    def _bare_gantry(self) -> Gantry:
        """The gantry without plants: physics moves need its joints and actuators, never its pixels."""
        from lettuce_mj.sim.gantry import Gantry

        return Gantry(self._bare_scene(), replace(self.config, channels=("gray",)))

    def _bare_scene(self) -> object:
        from lettuce_mj.sim.scene import DEFAULT_CAMERA_HEIGHT_M, marker_scene

        return marker_scene([], self.camera_height_m or DEFAULT_CAMERA_HEIGHT_M)

    @property
    def gray_shape(self) -> tuple[int, int]:
        """(height, width) of the recorded gray (or depth, segmentation) images."""
        return self.config.gray_size

    def position(self) -> np.ndarray:
        """Current (x, y) in mm, as the joints would report it."""
        return self._physics.position() if self._physics else self._position_mm.copy()

    @property
    def time_s(self) -> float:
        return self._physics.time_s if self._physics else 0.0

    def _place(self, target_mm: np.ndarray) -> None:
        if self._physics:
            self._physics.place(target_mm)
        else:
            self._position_mm = target_mm / 1000.0 * 1000.0  # through metres, as the joints report them

    def teleport(self, *target: float, clip: bool = False) -> np.ndarray:
        """Put the gantry at ``(x, y)`` mm at rest; return the position."""
        target_mm, _ = check_target(parse_target(target), clip)
        self._place(target_mm)
        return self.position()

    def nearest_index(self, positions_mm: np.ndarray) -> np.ndarray:
        """Index of the recorded image nearest to each (x, y) in mm."""
        _, index = self._tree.query(np.asarray(positions_mm, dtype=np.float64))
        return index

    def sampling_report(self) -> dict[str, float | int | str | None]:
        """Samples answered so far, their mean and worst distance to the recorded image they
        got, and how many were farther than one grid spacing (outside the recording)."""
        d = self._distances
        return {
            "samples": d["samples"],
            "grid_spacing_mm": self.grid_spacing_mm if np.isfinite(self.grid_spacing_mm) else None,
            "mean_nearest_mm": d["sum_mm"] / d["samples"] if d["samples"] else 0.0,
            "worst_nearest_mm": d["worst_mm"],
            "outside_recording": d["outside"],
        }

    def _answer(self, positions_mm: np.ndarray) -> np.ndarray:
        """The recorded images' indices for samples at ``positions_mm``, counted for the report."""
        distance, index = self._tree.query(np.asarray(positions_mm, dtype=np.float64).reshape(-1, 2))
        outside = distance > self.grid_spacing_mm + 1e-6
        d = self._distances
        if outside.any() and not d["outside"]:
            worst = int(np.argmax(distance))
            low, high = self.recorded.positions_mm.min(0), self.recorded.positions_mm.max(0)
            warnings.warn(
                f"replay: the sample at {np.round(positions_mm[worst], 1).tolist()} mm is "
                f"{distance[worst]:.0f} mm from the nearest recorded image (the recording covers "
                f"x {low[0]:g}..{high[0]:g}, y {low[1]:g}..{high[1]:g} mm); samples outside it get "
                "the nearest edge image. Scan the whole travel, or keep moves inside the recording",
                stacklevel=3,
            )
        d["samples"] += len(distance)
        d["sum_mm"] += float(distance.sum())
        d["worst_mm"] = max(d["worst_mm"], float(distance.max(initial=0.0)))
        d["outside"] += int(outside.sum())
        return index

    def move_to(self, *target: float, clip: bool = False) -> MoveSamples:
        """Move to ``(x, y)`` mm as the live gantry would; every sample gets its nearest image."""
        target_mm, clipped = check_target(parse_target(target), clip)
        if self._physics:
            gantry = self._physics
            driven = gantry.drive(
                target_mm, lambda: {"position_mm": gantry.position(), "time_s": gantry.time_s}
            )
            positions = np.stack([o["position_mm"] for o in driven])
            times = np.array([o["time_s"] for o in driven])
            return self._recorded_samples(positions, times, target_mm, clipped)
        if self.config.mode == "endpoint":
            path = target_mm[None]
        else:
            path = kinematic_path(self.position(), target_mm, self.config.spacing_mm)
        self._place(target_mm)
        positions = path / 1000.0 * 1000.0  # through metres, as the joints report them
        return self._recorded_samples(positions, np.full(len(positions), self.time_s), target_mm, clipped)

    def render_at(self, *target: float, clip: bool = False) -> MoveSamples:
        """Jump to ``(x, y)`` mm and return the one sample there."""
        target_mm, clipped = check_target(parse_target(target), clip)
        self._place(target_mm)
        positions = self.position()[None]
        return self._recorded_samples(positions, np.full(1, self.time_s), target_mm, clipped)

    def state_dict(self) -> dict:
        """What a checkpoint needs beyond the position to continue identically: the stream
        that picks each sample's variant."""
        return {"variant_stream": self._variant_stream.bit_generator.state}

    def load_state_dict(self, state: dict) -> None:
        self._variant_stream.bit_generator.state = state["variant_stream"]

    def _variants_of(self, index: np.ndarray) -> np.ndarray:
        """``index`` (grid points) with each point that sees a distractor replaced by a drawn
        variant of it (variant 0 is the point's own image)."""
        if self.variant_count == 1:
            return index
        variant = self._variant_stream.integers(self.variant_count, size=len(index))
        first = self._first_variant[index]
        drawn = (first >= 0) & (variant > 0)
        return np.where(drawn, first + variant - 1, index)

    def _recorded_samples(
        self, positions_mm: np.ndarray, times_s: np.ndarray, target_mm: np.ndarray, clipped: bool
    ) -> MoveSamples:
        index = self._variants_of(self._answer(positions_mm))
        return MoveSamples(
            positions_mm=positions_mm,
            times_s=times_s,
            target_mm=target_mm,
            clipped=clipped,
            images={c: self.recorded.images[c][index] for c in self.config.channels},
            grid_index=index,
        )

    @property
    def view_half_extent_mm(self) -> tuple[float, float]:
        """Half the width (along x) and height (along y) of the recorded gray images' view of
        the bed, mm, from the camera the scan store records."""
        if not self.camera:
            raise ValueError(
                "this replay's images record no camera (an image set or folder), so their view of "
                "the bed is unknown; replay a scan store (`lettuce-mj scan run`)"
            )
        fovy_deg = next(iter(self.camera["intrinsics"].values()))["fovy_deg"]
        half_height = self.camera["height_m"] * 1000.0 * math.tan(math.radians(fovy_deg) / 2)
        height, width = self.config.gray_size
        return half_height * width / height, half_height

    def set_stages(self, source_of_stage: Callable[[int], Dataset | GridImages | str | Path]) -> None:
        """Give the bed stages (a growing bed): ``source_of_stage(k)`` is the recording of stage
        ``k`` (a scan of the same grid and camera), 0 the one it replays now."""
        self._source_of_stage = source_of_stage

    def set_stage(self, stage: int) -> None:
        """Answer from the recording of stage ``stage`` from now on (see :meth:`set_stages`), the
        gantry where it is."""
        if self._source_of_stage is None:
            raise ValueError("this replay's bed has no stages; give them with set_stages first")
        other = ReplaySimulator(self._source_of_stage(stage), channels=self.config.channels)
        if other.camera != self.camera or not np.array_equal(
            other.recorded.positions_mm, self.recorded.positions_mm
        ):
            raise ValueError(
                f"the recording of stage {stage} has another grid or camera than this replay's; "
                "scan every stage on the same grid with the same camera"
            )
        self.recorded, self.layout, self.camera = other.recorded, other.layout, other.camera
        self._first_variant, self.variant_count = other._first_variant, other.variant_count
        self.stage = stage

    def world_scene(self) -> object:
        """The scene a recording draws: the store's layout's plants under the gantry, or the
        bare gantry for images without a layout (MuJoCo, on demand)."""
        if self.layout is None:
            return self._bare_scene()
        from lettuce_mj.beds.bed import build_scene
        from lettuce_mj.beds.layout import layout_from_dict
        from lettuce_mj.sim.scene import DEFAULT_CAMERA_HEIGHT_M

        return build_scene(layout_from_dict(self.layout), self.camera_height_m or DEFAULT_CAMERA_HEIGHT_M)

    def close(self) -> None:
        if self._physics:
            self._physics.close()

    def __enter__(self) -> ReplaySimulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _with_variants(
    grid: GridImages, variants: tuple[np.ndarray, dict[str, np.ndarray]] | None
) -> tuple[GridImages, np.ndarray, int]:
    """The grid's images followed by the variants 1..K-1 of each point that has them; the
    index of each point's variant 1 in it (-1: no variants); K."""
    count = len(grid)
    if variants is None:
        return grid, np.full(count, -1), 1
    rows, images = variants
    extra = next(iter(images.values())).shape[1]
    first = np.full(count, -1)
    first[rows] = count + np.arange(len(rows)) * extra
    joined = {
        channel: np.concatenate(
            [grid.images[channel], images[channel].reshape(-1, *grid.images[channel].shape[1:])]
        )
        for channel in grid.images
    }
    positions = np.concatenate([grid.positions_mm, np.repeat(grid.positions_mm[rows], extra, axis=0)])
    return GridImages(positions, joined), first, extra + 1


def _grid_spacing(tree: cKDTree) -> float:
    """The recording's grid spacing: the median distance between neighbouring images."""
    if tree.n < 2:
        return float("inf")
    distance, _ = tree.query(tree.data, k=2)
    return float(np.median(distance[:, 1]))
