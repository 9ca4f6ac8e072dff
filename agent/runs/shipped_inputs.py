"""A run's input files held in memory, to run it on a node that does not share the driver's
files (a Ray cluster): the replayed grid, the image set and the CAE checkpoints.

The driver prepares the inputs (scan, image set, CAE training) in its own cache and reads
them with :func:`gather_inputs`; a worker writes them once into its cache under
``shipped/<digest>/`` and reads them from there, so no node scans the bed or trains a CAE.
:class:`LocalInputs` is what a run on the driver's machine reads: its own files and caches.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agent.learner.simulator import Simulator
from agent.networks.cae import CAE, load_cae
from agent.runs.config import RunConfig
from agent.runs.data import ImageSet
from agent.runs.run_inputs import (
    cache_dir,
    image_set,
    image_set_path,
    load_image_set,
    make_simulator,
    modality_caes,
    off_grid_test_images,
    other_bed_images,
    replay_dataset,
    replay_simulator,
    run_simulator,
    stage_scans,
    with_growth,
)
from lettuce_mj.files import atomic_write_bytes


class LocalInputs:
    """A run's inputs from this machine's files and caches (made on first use)."""

    def simulator(self, config: RunConfig, progress: bool) -> Simulator:
        sim = run_simulator(config, progress)
        return with_growth(sim, config.simulator, config.growth, progress, config.modality.channels)

    def images(self, config: RunConfig, sim: Simulator, progress: bool) -> ImageSet:
        return image_set(config, sim, progress)

    def caes(self, config: RunConfig, images: ImageSet, progress: bool) -> list[CAE]:
        return modality_caes(config, images, progress)

    def test_images(self, config: RunConfig, positions_mm: np.ndarray) -> ImageSet:
        return off_grid_test_images(config, positions_mm)

    def other_bed_images(self, config: RunConfig, positions_mm: np.ndarray) -> ImageSet:
        return other_bed_images(config, positions_mm)


@dataclass(frozen=True)
class ShippedFile:
    """A file or a folder (a Zarr scan) as its name and every file's bytes by relative path."""

    name: str
    files: dict[str, bytes]

    @classmethod
    def read(cls, path: Path) -> ShippedFile:
        if path.is_file():
            return cls(path.name, {"": path.read_bytes()})
        files = sorted(p for p in path.rglob("*") if p.is_file())
        return cls(path.name, {str(p.relative_to(path)): p.read_bytes() for p in files})

    @functools.cached_property
    def local_path(self) -> Path:
        """The copy in this node's cache, written on first use (atomically, file by file)."""
        digest = hashlib.sha256()
        for relative, data in sorted(self.files.items()):
            digest.update(f"{relative}\0{len(data)}\0".encode())
            digest.update(data)
        root = cache_dir() / "shipped" / digest.hexdigest()[:24] / self.name
        for relative, data in self.files.items():
            target = root / relative if relative else root
            if not target.exists():
                atomic_write_bytes(target, data)
        return root


@dataclass(frozen=True)
class ShippedInputs:
    """A run's inputs read on the driver, used on a worker in place of its own files."""

    replay_file: ShippedFile | None
    """The replayed grid (``simulator.kind = "replay"``); None for the live simulator."""
    image_file: ShippedFile
    cae_files: tuple[ShippedFile, ...]
    """The CAE checkpoint of each modality in use, in order (none for ``cae.start = "random"``)."""
    stage_files: tuple[ShippedFile, ...] = ()
    """A replayed growing bed's scan of each stage after the first (``growth.at``)."""

    def simulator(self, config: RunConfig, progress: bool) -> Simulator:
        channels = config.modality.channels
        if self.replay_file is None:
            sim = make_simulator(config.simulator, progress, channels, config.world, config.seed)
        else:
            sim = replay_simulator(self.replay_file.local_path, config.simulator, channels, config.seed)
        scans = None
        if self.replay_file is not None and self.stage_files:
            scans = [self.replay_file.local_path, *(stage.local_path for stage in self.stage_files)]
        return with_growth(sim, config.simulator, config.growth, progress, channels, scans)

    def images(self, config: RunConfig, sim: Simulator, progress: bool) -> ImageSet:
        return load_image_set(self.image_file.local_path, config.modality.channels)

    def caes(self, config: RunConfig, images: ImageSet, progress: bool) -> list[CAE]:
        return [load_cae(cae.local_path) for cae in self.cae_files]

    def test_images(self, config: RunConfig, positions_mm: np.ndarray) -> ImageSet:
        """Rendered on this node (a few dozen images of the configured bed)."""
        return off_grid_test_images(config, positions_mm)

    def other_bed_images(self, config: RunConfig, positions_mm: np.ndarray) -> ImageSet:
        """Rendered on this node, like the test images."""
        return other_bed_images(config, positions_mm)


RunInputs = LocalInputs | ShippedInputs


def gather_inputs(config: RunConfig) -> ShippedInputs:
    """The input files of a run of ``config`` on this machine, read into memory (once they
    are prepared: see :func:`agent.runs.sweep.prepare_shared_inputs`)."""
    channels = config.modality.channels
    images_path = image_set_path(config, progress=False)
    replay_path = (
        replay_dataset(config.simulator, False, channels, config.world)
        if config.simulator.kind == "replay"
        else None
    )
    replay = None if replay_path is None else ShippedFile.read(replay_path)
    images = replay if replay is not None and replay_path == images_path else ShippedFile.read(images_path)
    caes: tuple[ShippedFile, ...] = ()
    if config.cae.start != "random":
        trained = modality_caes(config, load_image_set(images_path, channels), progress=False)
        caes = tuple(ShippedFile.read(cae.checkpoint_path) for cae in trained)
    stages: tuple[ShippedFile, ...] = ()
    if replay_path is not None and config.growth.at:
        later = stage_scans(config.simulator, config.growth, False, channels)[1:]
        stages = tuple(ShippedFile.read(path) for path in later)
    return ShippedInputs(replay, images, caes, stages)
