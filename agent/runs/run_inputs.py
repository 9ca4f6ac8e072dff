"""Build what a run needs from its config: the simulator, the image set and the CAE (cached).

The agent's door to ``lettuce_mj``'s simulators, imported lazily here so that the learner's
modules load without MuJoCo.
"""

from __future__ import annotations

import contextlib
import functools
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from agent.cache import cache_dir
from agent.learner.camera_images import modality_images
from agent.learner.growth_config import GrowthConfig
from agent.learner.simulator import Simulator
from agent.networks.cae import CAE, default_preset, load_cae
from agent.networks.cae_train import CAETrainConfig, train_cae
from agent.runs.config import RunConfig, SimulatorConfig
from agent.runs.data import ImageSet, grid_points, load_images, render_grid, save_images
from agent.runs.first_use import announce, cae_training_seconds, rendering_seconds
from agent.runs.test_images import rendered_test_images
from lettuce_mj.files import arrays_sha256, exclusive_lock

if TYPE_CHECKING:
    from lettuce_mj.sim.scene import Scene


def _replay(config: SimulatorConfig, progress: bool, channels: tuple[str, ...]) -> Simulator:
    return replay_simulator(replay_dataset(config, progress, channels), config, channels)


def replay_simulator(path: Path, config: SimulatorConfig, channels: tuple[str, ...]) -> Simulator:
    """The replay of the grid recorded at ``path`` (a scan store or an image set file)."""
    from lettuce_mj.datasets.grid import GridImages
    from lettuce_mj.datasets.replay import ReplaySimulator

    if path.is_file():  # an image set of ours (.npz), held in memory
        images = load_images(path)
        source: GridImages | Path = GridImages(images.positions_mm, images.channels())
    else:
        source = path
    return ReplaySimulator(source, mode=config.mode, spacing_mm=config.spacing_mm, channels=channels)


def _live(config: SimulatorConfig, progress: bool, channels: tuple[str, ...]) -> Simulator:
    from lettuce_mj.sim.gantry import Gantry, GantryConfig

    gantry = GantryConfig(mode=config.mode, spacing_mm=config.spacing_mm, channels=channels)
    return Gantry(_scene(config.layout), gantry)


def _grbl(config: SimulatorConfig, progress: bool, channels: tuple[str, ...]) -> Simulator:
    from lettuce_mj.gantry_driver.gantry import GrblGantry

    return GrblGantry(config.driver_config(), channels)


SIMULATORS: dict[str, Callable[[SimulatorConfig, bool, tuple[str, ...]], Simulator]] = {
    "replay": _replay,
    "live": _live,
    "grbl": _grbl,
}
"""``simulator.kind`` -> the factory of that simulator."""


def make_simulator(
    config: SimulatorConfig, progress: bool = True, channels: tuple[str, ...] = ("gray",)
) -> Simulator:
    """The simulator ``simulator.kind`` names: the live MuJoCo gantry over the configured bed,
    the replay of a recorded grid (by default the bed's cached scan, made on first use), or a
    real Grbl gantry and its camera;
    its samples carry ``channels`` (``modality.channels``: gray, and depth when it is used)."""
    return SIMULATORS[config.kind](config, progress, channels)


def replay_dataset(
    config: SimulatorConfig,
    progress: bool = True,
    channels: tuple[str, ...] = ("gray",),
    growth: GrowthConfig | None = None,
    stage: int = 0,
) -> Path:
    """The replayed grid: ``simulator.dataset``, or the cached scan of the bed (made on first use),
    or of its growth ``stage`` (see :func:`with_growth`).

    The cached scan covers 0..785 mm every ``scan_spacing_mm`` (the paper's recorded grid at
    5 mm) and is keyed by the compiled scene's fingerprint and, beyond gray, its ``channels``
    (``...-scan5mm-gray-depth.zarr``); an interrupted scan resumes, one killed while its store
    was created is made again, and while another process is making it, this one waits for it.
    """
    if config.dataset:
        return Path(config.dataset)
    from lettuce_mj.datasets.dataset import open_dataset
    from lettuce_mj.datasets.grid import Grid
    from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan
    from lettuce_mj.files import LockedError

    grown = growth is not None and stage > 0
    scene = _scene(config.layout) if growth is None else _stage_scene(config.layout, growth, stage)
    key = f"scene-{scene.fingerprint()}-scan{config.scan_spacing_mm:g}mm"
    path = cache_dir() / "scans" / f"{key}{_channels_key(channels)}.zarr"
    path.parent.mkdir(parents=True, exist_ok=True)
    source = SceneSource(scene.metadata["layout"]) if grown else SceneSource.from_file(config.layout or None)
    grid = ScanConfig(grid=Grid(spacing_mm=config.scan_spacing_mm), channels=channels)
    announced = False
    while True:
        try:
            open_dataset(path)
            return path
        except ValueError:
            pass  # not there yet, unfinished, or half-created
        if not announced:
            what = f"the bed at growth stage {stage}" if grown else "the bed"
            _announce_scan(config, grid.grid.positions_mm(), channels, path, what)
            announced = True
        try:
            resumable = _opens(path)
            scan(
                path,
                source,
                grid,
                workers=os.cpu_count() or 1,
                resume=resumable,
                overwrite=not resumable and path.exists(),
                progress=progress,
            )
            return path
        except LockedError:
            time.sleep(2.0)  # another run is making this scan: use it once it is done


def _announce_scan(
    config: SimulatorConfig, positions: np.ndarray, channels: tuple[str, ...], path: Path, what: str
) -> None:
    from lettuce_mj.sim.gantry import Gantry, GantryConfig

    with Gantry(_scene(config.layout), GantryConfig(channels=channels)) as gantry:

        def render(x: float, y: float) -> dict:
            gantry.place(np.array([x, y]))
            return gantry.observe()

        seconds = rendering_seconds(render, positions, os.cpu_count() or 1)
    announce(
        f"scanning {what} for the replay ({len(positions)} images every {config.scan_spacing_mm:g} mm, "
        f"cached in {path})",
        seconds,
        "skip it with a scan of your own (simulator.dataset, e.g. --set simulator.dataset=STORE.zarr), "
        "a coarser one (simulator.scan_spacing_mm) or live rendering (simulator.kind = 'live')",
    )


def _opens(path: Path) -> bool:
    """Whether a scan store at ``path`` opens (finished or not), i.e. can be resumed."""
    from lettuce_mj.datasets.dataset import open_dataset

    try:
        open_dataset(path, require_complete=False)
    except (ValueError, FileNotFoundError):
        return False
    return True


def _channels_key(channels: tuple[str, ...]) -> str:
    """Nothing for gray alone (the caches made before depth), else ``-gray-depth``."""
    return "" if tuple(channels) == ("gray",) else "-" + "-".join(channels)


def _scene(layout: str) -> Scene:
    """The compiled scene of ``layout`` (empty: the default bed), compiled once per process
    and layout file version: a run start asks for it up to three times (simulator, scan key,
    grid key)."""
    return _compiled_scene(layout, _stamp(layout))


def _stamp(layout: str) -> int | None:
    """The layout file's version (its modification time), None for the default bed."""
    return Path(layout).stat().st_mtime_ns if layout and Path(layout).is_file() else None


@functools.lru_cache(maxsize=2)
def _compiled_scene(layout: str, stamp: int | None) -> Scene:
    from lettuce_mj.beds.bed import load_scene

    return load_scene(layout or None)


def _stage_scene(layout: str, growth: GrowthConfig, stage: int) -> Scene:
    """The scene of ``layout`` at ``stage`` of ``growth`` (0: as laid out), compiled once per
    process."""
    if stage == 0:
        return _scene(layout)
    center = (growth.center_x_mm, growth.center_y_mm)
    return _grown_scene(layout, _stamp(layout), center, growth.side_mm, stage * growth.days)


@functools.lru_cache(maxsize=8)
def _grown_scene(
    layout: str, stamp: int | None, center_mm: tuple[float, float], side_mm: float, days: float
) -> Scene:
    from lettuce_mj.beds.bed import build_scene
    from lettuce_mj.beds.growth import GrowthRegion, grown_layout
    from lettuce_mj.beds.layout import layout_from_dict

    first = layout_from_dict(_compiled_scene(layout, stamp).metadata["layout"])
    return build_scene(grown_layout(first, GrowthRegion(center_mm, side_mm), days))


def with_growth(
    sim: Simulator,
    config: SimulatorConfig,
    growth: GrowthConfig,
    progress: bool = True,
    channels: tuple[str, ...] = ("gray",),
) -> Simulator:
    """``sim`` with the stages of ``growth`` (as it is when ``growth.at`` is empty): the live
    gantry compiles a stage's scene when it first changes to it, the replay answers from a scan
    of each stage, cached as the first bed's is (made here, on first use)."""
    if not growth.at:
        return sim
    if config.kind == "live":
        from lettuce_mj.sim.gantry import Gantry

        assert isinstance(sim, Gantry)
        sim.set_stages(lambda stage: _stage_scene(config.layout, growth, stage))
    else:
        from lettuce_mj.datasets.replay import ReplaySimulator

        assert isinstance(sim, ReplaySimulator)
        stages = range(len(growth.at) + 1)
        scans = [replay_dataset(config, progress, channels, growth, stage) for stage in stages]
        sim.set_stages(scans.__getitem__)
    return sim


def scene_key(config: SimulatorConfig) -> str:
    """A short name of the live scene for cache file names: the compiled model's hash.

    Hashing the compiled model (not the layout file) also renews caches when the plant
    generator, the gantry model or the camera change.
    """
    return f"scene-{_scene(config.layout).fingerprint()}"


def image_set_path(config: RunConfig, progress: bool = True) -> Path:
    """Where the image set is read from: ``data.images``, the replayed scan, or the cached grid
    of the live scene (which :func:`image_set` renders when it is missing)."""
    channels = config.modality.channels
    if config.data.images:
        return Path(config.data.images)
    if config.simulator.kind == "replay":
        return replay_dataset(config.simulator, progress, channels)
    name = f"{scene_key(config.simulator)}-{config.data.grid_spacing_mm:g}mm{_channels_key(channels)}.npz"
    return cache_dir() / "grids" / name


def off_grid_test_images(config: RunConfig, positions_mm: np.ndarray) -> ImageSet:
    """The held-out test images at ``positions_mm``, rendered on the configured bed by a
    gantry of their own (cached; agent.runs.test_images)."""
    if config.simulator.kind == "grbl" or (config.simulator.kind == "replay" and config.simulator.dataset):
        shown = "a real gantry shows" if config.simulator.kind == "grbl" else "a recorded store may show"
        raise ValueError(
            "data.test_from = 'off-grid' renders test images of simulator.layout's bed, but "
            f"{shown} another: set data.test_from = 'all' or 'cae-held-out'"
        )
    from lettuce_mj.sim.gantry import Gantry, GantryConfig

    channels = config.modality.channels
    layout = config.simulator.layout
    return rendered_test_images(
        positions_mm,
        lambda: _rendering(Gantry(_scene(layout), GantryConfig(channels=channels))),
        scene_key(config.simulator),
        channels,
    )


def other_bed_images(config: RunConfig, positions_mm: np.ndarray) -> ImageSet:
    """Gray images at ``positions_mm`` of another bed than the run's: the random layout of
    ``goals.unreachable_bed_seed`` (cached like the test images)."""
    from lettuce_mj.beds.bed import build_scene
    from lettuce_mj.beds.layout_generators import random_layout
    from lettuce_mj.sim.gantry import Gantry

    scene = build_scene(random_layout(config.goals.unreachable_bed_seed))
    return rendered_test_images(
        positions_mm, lambda: _rendering(Gantry(scene)), f"scene-{scene.fingerprint()}", ("gray",)
    )


@contextlib.contextmanager
def _rendering(simulator: Simulator) -> Iterator[Callable[[float, float], object]]:
    try:
        yield simulator.render_at
    finally:
        simulator.close()


def load_image_set(path: Path, channels: tuple[str, ...]) -> ImageSet:
    """``channels`` of the image set at ``path``: a Zarr scan or an ``.npz`` of ours."""
    return _load_scan(path, channels) if path.is_dir() else load_images(path)


def image_set(config: RunConfig, sim: Simulator | None, progress: bool = True) -> ImageSet:
    """The configured image set, the replayed scan, or a grid rendered from ``sim`` once and cached."""
    path = image_set_path(config, progress)
    if path.exists() or config.data.images or config.simulator.kind == "replay":
        return load_image_set(path, config.modality.channels)
    if sim is None:
        raise ValueError("no image set given (data.images) and no simulator to render one")
    points = grid_points(sim.workspace_mm, config.data.grid_spacing_mm)
    announce(
        f"rendering the image set ({len(points)} images every {config.data.grid_spacing_mm:g} mm, "
        f"cached in {path})",
        rendering_seconds(sim.render_at, points),
        "skip it with an image set of your own (data.images, e.g. --images SET.npz)",
    )
    images = render_grid(sim, config.data.grid_spacing_mm, progress)
    save_images(path, images)
    return images


def _load_scan(path: Path, channels: tuple[str, ...]) -> ImageSet:
    """``channels`` of a Zarr scan written by ``lettuce-mj scan`` (its errors are ValueErrors
    naming the store)."""
    from lettuce_mj.datasets.dataset import open_dataset

    loaded = open_dataset(path).load(channels)
    return ImageSet(loaded.positions_mm, loaded.gray, loaded.images.get("depth"))


def cae_preset(config: RunConfig) -> str:
    return default_preset() if config.cae.preset == "auto" else config.cae.preset


def trained_cae(config: RunConfig, images: ImageSet, progress: bool = True, modality: str = "gray") -> CAE:
    """The CAE of ``modality``: for gray the configured checkpoint, else (and for depth always)
    one trained on the modality's images and cached (resumable).

    A checkpoint is checked against ``cae.preset`` unless that is ``auto``.
    """
    if config.cae.checkpoint and modality == "gray":
        expected = None if config.cae.preset == "auto" else config.cae.preset
        return load_cae(Path(config.cae.checkpoint), expected)
    inputs = modality_images(images.channels(), modality)
    preset = cae_preset(config)
    train = CAETrainConfig(preset=preset, epochs=config.cae.epochs, batch_size=config.cae.batch_size)
    # keyed by the images' content: a store or file rewritten in place gets its own CAE
    source = f"images-{arrays_sha256(inputs, images.positions_mm)[:16]}"
    folder = cache_dir() / "cae" / f"{source}-{preset}-e{train.epochs}-b{train.batch_size}"
    path = folder / "cae.pt"
    with exclusive_lock(folder, "CAE cache", wait=True):  # another run may be training it
        if not (folder / "cae_summary.json").exists():
            _announce_cae(inputs, train, modality, folder)
            train_cae(inputs, train, folder, resume=True, progress=progress)
    return load_cae(path, preset)


def _announce_cae(inputs: np.ndarray, train: CAETrainConfig, modality: str, folder: Path) -> None:
    skip = (
        "skip it with a trained CAE (cae.checkpoint, e.g. --cae cae.pt from `lettuce-agent train-cae`) "
        "or fewer epochs (cae.epochs)"
        if modality == "gray"
        else "it is trained once and cached; fewer epochs: cae.epochs"
    )
    announce(
        f"training the {modality} CAE ({train.preset}, {train.epochs} epochs on {len(inputs)} images, "
        f"cached in {folder})",
        cae_training_seconds(inputs, train),
        skip,
    )


def modality_caes(config: RunConfig, images: ImageSet, progress: bool = True) -> list[CAE]:
    """The CAE of each modality in use (``modality.use``), in order."""
    return [trained_cae(config, images, progress, name) for name in config.modality.names]
