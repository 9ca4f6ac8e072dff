"""Recorded-grid replay: the gantry's interface, answering each sample with a stored image.

This is the simulator the paper's agent ran on: a move's path is sampled exactly as the
live :class:`~lettuce_mj.gantry.Gantry` samples it (kinematic, physics or endpoint mode,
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
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from lettuce_mj.dataset import Dataset, GridImages, open_dataset
from lettuce_mj.gantry import Channel, Gantry, GantryConfig, MoveSamples, SampleMode
from lettuce_mj.scene import DEFAULT_CAMERA_HEIGHT_M, marker_scene
from lettuce_mj.workspace import check_target, kinematic_path, parse_target


class ReplaySimulator(Gantry):
    """A gantry whose camera returns the nearest recorded image.

    ``source`` is a scan store (a path or an open :class:`Dataset`) or images already in
    memory (:class:`GridImages`, e.g. from :func:`lettuce_mj.export.load_image_folder`).
    ``mode`` and ``spacing_mm`` sample moves as :class:`GantryConfig` does; further
    ``GantryConfig`` fields may be given as keywords. Positions in the returned samples are
    the gantry's positions along the path; the images are those of the nearest grid points
    (see :meth:`nearest_index`).
    """

    def __init__(
        self,
        source: Dataset | GridImages | str | Path,
        mode: SampleMode = "kinematic",
        spacing_mm: float = GantryConfig.spacing_mm,
        channels: tuple[Channel, ...] = ("gray",),
        **config: object,
    ) -> None:
        camera_height_m = DEFAULT_CAMERA_HEIGHT_M
        if isinstance(source, str | Path):
            source = open_dataset(source)
        if isinstance(source, Dataset):
            camera_height_m = source.metadata["camera"]["height_m"]
            source = source.load(channels)
        missing = set(channels) - set(source.images)
        if missing:
            raise ValueError(
                f"replay source has no {', '.join(sorted(missing))} images; "
                f"replay one of {', '.join(source.images)}"
            )
        self.recorded = source
        self._tree = cKDTree(source.positions_mm)
        self.spacing_mm = _grid_spacing(self._tree)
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
        # The bare gantry: moves need its joints and actuators, never its pixels.
        super().__init__(marker_scene([], camera_height_m), gantry_config)

    def recorded_gray(self) -> np.ndarray:
        """Every recorded gray image, indexed as the samples' ``grid_index``."""
        return self.recorded.images["gray"]

    def nearest_index(self, positions_mm: np.ndarray) -> np.ndarray:
        """Index of the recorded image nearest to each (x, y) in mm."""
        _, index = self._tree.query(np.asarray(positions_mm, dtype=np.float64))
        return index

    def sampling_report(self) -> dict[str, float | int]:
        """Samples answered so far, their mean and worst distance to the recorded image they
        got, and how many were farther than one grid spacing (outside the recording)."""
        d = self._distances
        return {
            "samples": d["samples"],
            "grid_spacing_mm": self.spacing_mm,
            "mean_nearest_mm": d["sum_mm"] / d["samples"] if d["samples"] else 0.0,
            "worst_nearest_mm": d["worst_mm"],
            "outside_recording": d["outside"],
        }

    def _answer(self, positions_mm: np.ndarray) -> np.ndarray:
        """The recorded images' indices for samples at ``positions_mm``, counted for the report."""
        distance, index = self._tree.query(np.asarray(positions_mm, dtype=np.float64).reshape(-1, 2))
        outside = distance > self.spacing_mm + 1e-6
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
        if self.config.mode == "physics":
            samples = super().move_to(*target, clip=clip)
            samples.grid_index = self._answer(samples.positions_mm)
            return samples
        target_mm, clipped = check_target(parse_target(target), clip)
        if self.config.mode == "endpoint":
            path = target_mm[None]
        else:
            path = kinematic_path(self.position(), target_mm, self.config.spacing_mm)
        self.place(target_mm)
        return self._recorded_samples(path, target_mm, clipped)

    def render_at(self, *target: float, clip: bool = False) -> MoveSamples:
        target_mm, clipped = check_target(parse_target(target), clip)
        self.place(target_mm)
        return self._recorded_samples(target_mm[None], target_mm, clipped)

    def _recorded_samples(self, path_mm: np.ndarray, target_mm: np.ndarray, clipped: bool) -> MoveSamples:
        positions_mm = path_mm / 1000.0 * 1000.0  # through metres, as the joints report them
        index = self._answer(positions_mm)
        return MoveSamples(
            positions_mm=positions_mm,
            times_s=np.full(len(positions_mm), self.time_s),
            target_mm=target_mm,
            clipped=clipped,
            images={c: self.recorded.images[c][index] for c in self.config.channels},
            grid_index=index,
        )

    def observe(self) -> dict:
        position = self.position()
        index = int(self.nearest_index(position))
        observation = {"position_mm": position, "time_s": self.time_s}
        for channel in self.config.channels:
            observation[channel] = self.recorded.images[channel][index]
        return observation


def _grid_spacing(tree: cKDTree) -> float:
    """The recording's grid spacing: the median distance between neighbouring images."""
    if tree.n < 2:
        return float("inf")
    distance, _ = tree.query(tree.data, k=2)
    return float(np.median(distance[:, 1]))
