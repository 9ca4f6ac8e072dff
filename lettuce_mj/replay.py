"""Recorded-grid replay: the gantry's interface, answering each sample with a stored image.

This is the simulator the paper's agent ran on: a move's path is sampled exactly as the
live :class:`~lettuce_mj.gantry.Gantry` samples it (kinematic, physics or endpoint mode,
the same workspace checks), and each sample gets the stored image of the grid point
nearest to its position instead of a render. Motion still runs on the MuJoCo gantry model
(physics mode needs its dynamics), but nothing is rendered and no GL context is created.

The replayed channels are held in memory (a default scan's gray images take 102 MB).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from lettuce_mj.dataset import Dataset, GridImages, open_dataset
from lettuce_mj.gantry import Channel, Gantry, GantryConfig, SampleMode
from lettuce_mj.scene import DEFAULT_CAMERA_HEIGHT_M, marker_scene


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

    def nearest_index(self, positions_mm: np.ndarray) -> np.ndarray:
        """Index of the recorded image nearest to each (x, y) in mm."""
        _, index = self._tree.query(np.asarray(positions_mm, dtype=np.float64))
        return index

    def observe(self) -> dict:
        position = self.position()
        index = int(self.nearest_index(position))
        observation = {"position_mm": position, "time_s": self.time_s}
        for channel in self.config.channels:
            observation[channel] = self.recorded.images[channel][index]
        return observation
