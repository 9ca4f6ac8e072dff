"""Build what a run needs from its config: the simulator, the image set and the CAE (cached).

The agent's door to ``lettuce_mj``'s simulators, imported lazily here so that the learner's
modules load without MuJoCo. The run's ``[world]`` (agent.runs.world_config) is applied here:
its distractor joins the bed's layout, the simulators redraw it from a stream seeded by the
run's seed, :func:`contaminated` says which camera positions see it and
:func:`wholly_inside` which see nothing else (a noise screen's views, unlearnable by
construction).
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
from agent.learner.growth_config import REACHABLE_MM, GrowthConfig
from agent.learner.simulator import Simulator
from agent.networks.cae import CAE, default_preset, load_cae
from agent.networks.cae_train import CAETrainConfig, train_cae
from agent.networks.shipped_cae import checkpoint_path, find_shipped_cae, shipped_cae_mismatch
from agent.runs.config import RunConfig, SimulatorConfig
from agent.runs.data import ImageSet, grid_points, load_images, render_grid, save_images
from agent.runs.first_use import announce, cae_training_seconds, rendering_seconds
from agent.runs.test_images import rendered_images
from agent.runs.world_config import SCREEN, WorldConfig
from lettuce_mj.files import arrays_sha256, exclusive_lock

if TYPE_CHECKING:
    from lettuce_mj.beds.layout import Layout, Plant
    from lettuce_mj.sim.scene import Scene

NO_WORLD = WorldConfig()
IMAGE_SET_SEED = 0  # a world's image set is rendered with this stream, whatever the run's seed


def _replay(
    config: SimulatorConfig, progress: bool, channels: tuple[str, ...], world: WorldConfig, seed: int
) -> Simulator:
    if config.dataset and world.active:
        raise ValueError(
            f"world.distractor = {world.distractor!r} is added to the bed the run scans; "
            f"simulator.dataset = {config.dataset!r} is replayed as recorded: leave simulator.dataset "
            "empty, or give a store scanned from a layout with the distractor and world.distractor = 'none'"
        )
    return replay_simulator(replay_dataset(config, progress, channels, world), config, channels, seed)


def replay_simulator(
    path: Path, config: SimulatorConfig, channels: tuple[str, ...], seed: int = 0
) -> Simulator:
    """The replay of the grid recorded at ``path`` (a scan store or an image set file); a store
    scanned in variants draws them from a stream seeded by ``seed``."""
    from lettuce_mj.datasets.grid import GridImages
    from lettuce_mj.datasets.replay import ReplaySimulator

    if path.is_file():  # an image set of ours (.npz), held in memory
        images = load_images(path)
        source: GridImages | Path = GridImages(images.positions_mm, images.channels())
    else:
        source = path
    return ReplaySimulator(
        source, mode=config.mode, spacing_mm=config.spacing_mm, channels=channels, seed=seed
    )


def _live(
    config: SimulatorConfig, progress: bool, channels: tuple[str, ...], world: WorldConfig, seed: int
) -> Simulator:
    from lettuce_mj.sim.gantry import Gantry, GantryConfig

    gantry = GantryConfig(mode=config.mode, spacing_mm=config.spacing_mm, channels=channels)
    return Gantry(_scene(config.layout, world), gantry, distractor_seed=seed)


def _grbl(
    config: SimulatorConfig, progress: bool, channels: tuple[str, ...], world: WorldConfig, seed: int
) -> Simulator:
    from lettuce_mj.gantry_driver.gantry import GrblGantry

    if world.active:
        raise ValueError(
            f"world.distractor = {world.distractor!r} is drawn into a simulated bed; a real gantry "
            "shows its own: set world.distractor = 'none'"
        )
    return GrblGantry(config.driver_config(), channels)


SIMULATORS: dict[str, Callable[[SimulatorConfig, bool, tuple[str, ...], WorldConfig, int], Simulator]] = {
    "replay": _replay,
    "live": _live,
    "grbl": _grbl,
}
"""``simulator.kind`` -> the factory of that simulator."""


def make_simulator(
    config: SimulatorConfig,
    progress: bool = True,
    channels: tuple[str, ...] = ("gray",),
    world: WorldConfig = NO_WORLD,
    seed: int = 0,
) -> Simulator:
    """The simulator ``simulator.kind`` names: the live MuJoCo gantry over the configured bed,
    the replay of a recorded grid (by default the bed's cached scan, made on first use), or a
    real Grbl gantry and its camera; its samples carry ``channels`` (``modality.channels``:
    gray, and depth when it is used). ``world``'s distractor joins the bed, redrawn from a
    stream seeded by ``seed``."""
    return SIMULATORS[config.kind](config, progress, channels, world, seed)


def run_simulator(config: RunConfig, progress: bool = True) -> Simulator:
    """The simulator of a run: its bed, channels, world and seed (what a run's inputs make)."""
    return make_simulator(config.simulator, progress, config.modality.channels, config.world, config.seed)


def replay_dataset(
    config: SimulatorConfig,
    progress: bool = True,
    channels: tuple[str, ...] = ("gray",),
    world: WorldConfig = NO_WORLD,
    growth: GrowthConfig | None = None,
    stage: int = 0,
) -> Path:
    """The replayed grid: ``simulator.dataset``, or the cached scan of the bed (made on first use),
    or of its growth ``stage`` (see :func:`with_growth`).

    The cached scan covers 0..785 mm every ``scan_spacing_mm`` (the paper's recorded grid at
    5 mm) and is keyed by the compiled scene's fingerprint and, beyond gray, its ``channels``
    (``...-scan5mm-gray-depth.zarr``) and ``world`` (its distractor joins the bed, scanned in
    ``world.variants`` variants where a view meets it); an interrupted scan resumes, one killed
    while its store was created is made again, and while another process is making it, this
    one waits for it.
    """
    if config.dataset:
        return Path(config.dataset)
    from lettuce_mj.datasets.dataset import open_dataset
    from lettuce_mj.datasets.grid import Grid
    from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan
    from lettuce_mj.files import LockedError

    if growth is not None and stage > 0:
        scene = _stage_scene(config.layout, growth, stage)
        key = f"scene-{scene.fingerprint()}-scan{config.scan_spacing_mm:g}mm"
        source = SceneSource(scene.metadata["layout"])
        what = f"the bed at growth stage {stage}"
    else:
        key, what = _scan_key(config, world), "the bed"
        source = SceneSource.from_file(config.layout or None)
        if world.active:
            source = SceneSource(world_layout(config.layout, world).to_dict(), source.path)
    path = cache_dir() / "scans" / f"{key}{_channels_key(channels)}.zarr"
    path.parent.mkdir(parents=True, exist_ok=True)
    grid = ScanConfig(
        grid=Grid(spacing_mm=config.scan_spacing_mm), channels=channels, variants=world.variants
    )
    announced = False
    while True:
        try:
            open_dataset(path)
            return path
        except ValueError:
            pass  # not there yet, unfinished, or half-created
        if not announced:
            _announce_scan(config, world, grid.grid.positions_mm(), channels, path, what)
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
    config: SimulatorConfig,
    world: WorldConfig,
    positions: np.ndarray,
    channels: tuple[str, ...],
    path: Path,
    what: str,
) -> None:
    from lettuce_mj.sim.distractor_draws import distractors_in_view
    from lettuce_mj.sim.gantry import Gantry, GantryConfig

    scene = _scene(config.layout, world)
    variants = (world.variants - 1) * int(distractors_in_view(scene, positions).sum()) if world.active else 0
    with Gantry(scene, GantryConfig(channels=channels)) as gantry:

        def render(x: float, y: float) -> dict:
            gantry.place(np.array([x, y]))
            return gantry.observe()

        seconds = rendering_seconds(render, positions, os.cpu_count() or 1) * (1 + variants / len(positions))
    extra = f" and {variants} variants of the views that see its {world.distractor}" if variants else ""
    announce(
        f"scanning {what} for the replay ({len(positions)} images every {config.scan_spacing_mm:g} mm"
        f"{extra}, cached in {path})",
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


def _scan_key(config: SimulatorConfig, world: WorldConfig = NO_WORLD) -> str:
    """The compiled scene's hash, the spacing and, for a world, its distractor and variants
    (wind leaves the compiled model as it is: it moves plants at each sample)."""
    variants = f"-k{world.variants}" if world.active else ""
    return f"{scene_key(config, world)}-scan{config.scan_spacing_mm:g}mm{variants}"


def world_layout(layout: str, world: WorldConfig) -> Layout:
    """The layout of ``layout`` (empty: the default bed) with ``world``'s distractor added (a
    noise screen: a noisy TV whose square's plants are taken out)."""
    from dataclasses import replace

    from lettuce_mj.beds.bed import DEFAULT_BED
    from lettuce_mj.beds.layout import Distractor, load_layout, validate
    from lettuce_mj.resources import asset_path
    from lettuce_mj.sim.workspace import WORKSPACE_MM

    bed = load_layout(layout or asset_path(DEFAULT_BED))
    if not world.active:
        return bed
    regions = world.regions_mm(WORKSPACE_MM)
    for x0, y0, x1, y1 in regions:
        if not (bed.bed.contains(x0, y0) and bed.bed.contains(x1, y1)):
            raise ValueError(
                f"world.center_x_mm, world.center_y_mm = ({world.center_x_mm:g}, {world.center_y_mm:g}) "
                f"with world.dose = {world.dose:g}{' and world.mirrored' if world.mirrored else ''} put the "
                f"distractor's square [{x0:g}, {y0:g}, {x1:g}, {y1:g}] mm outside the bed (centre "
                f"{bed.bed.center_mm}, size {bed.bed.size_mm} mm); move the centre or lower the dose"
            )
    if len(regions) == 2 and _overlap(*regions):
        raise ValueError(
            f"world.mirrored with world.center_x_mm, world.center_y_mm = ({world.center_x_mm:g}, "
            f"{world.center_y_mm:g}) and world.dose = {world.dose:g}: the square and its mirror image "
            f"{regions[1]} overlap; move the centre towards a corner or lower the dose"
        )
    kind, plants = world.distractor, bed.plants
    if kind == SCREEN:
        _check_screen_holds_a_view(layout, world)
        kind = "noisy-tv"
        plants = tuple(p for p in plants if not any(_canopy_meets(p, region) for region in regions))
    added = tuple(Distractor(kind, region) for region in regions)
    return validate(replace(bed, plants=plants, distractors=(*bed.distractors, *added)))


Rect = tuple[float, float, float, float]


def _overlap(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _canopy_meets(plant: Plant, region: Rect) -> bool:
    """Whether a plant's canopy (a disc of its radius, bounded by its square) reaches into
    ``region``."""
    x0, y0, x1, y1 = region
    radius = plant.radius_mm
    return x0 - radius < plant.x_mm < x1 + radius and y0 - radius < plant.y_mm < y1 + radius


def view_half_mm(layout: str) -> float:
    """Half the side of what the camera of ``layout``'s bed can see, mm: its footprint (with
    the carriage at home, its widest) and the margin its edge pixels sample beyond it."""
    from lettuce_mj.sim.distractor_draws import VIEW_MARGIN_MM, footprint_half_mm

    return float(footprint_half_mm(_scene(layout), 1.0).max()) + VIEW_MARGIN_MM


def _check_screen_holds_a_view(layout: str, world: WorldConfig) -> None:
    view = 2 * view_half_mm(layout)
    if world.side_mm <= view:
        least = (view / (REACHABLE_MM[1] - REACHABLE_MM[0])) ** 2
        raise ValueError(
            f"world.dose = {world.dose:g} gives the noise screen a square of side {world.side_mm:.0f} mm; "
            f"the camera sees {view:.0f} mm (its footprint and edge margin), so no view lies wholly "
            f"inside it and no goal is unlearnable by construction: give world.dose > {least:.3f}"
        )


def contaminated(config: RunConfig, positions_mm: np.ndarray) -> np.ndarray:
    """(N,) bool: whether the camera at each (x, y) mm sees what the run's distractors change
    (the noisy TV's square; wind's square and the plants it moves; flicker's lit circle and
    the light it spills over the soil around): the positions of goals and test images whose
    pixels no model can learn."""
    from lettuce_mj.sim.distractor_draws import distractors_in_view

    return distractors_in_view(_scene(config.simulator.layout, config.world), positions_mm)


def wholly_inside(config: RunConfig, positions_mm: np.ndarray) -> np.ndarray:
    """(N,) bool: whether the camera's whole view at each (x, y) mm (footprint and edge margin)
    lies inside one of the run's noise screens, so that every pixel of it is redrawn before
    every sample (all False in other worlds): the positions of goals no model can learn."""
    from lettuce_mj.sim.workspace import WORKSPACE_MM

    positions = np.asarray(positions_mm, dtype=np.float64).reshape(-1, 2)
    inside = np.zeros(len(positions), dtype=bool)
    if config.world.distractor != SCREEN:
        return inside
    half = view_half_mm(config.simulator.layout)
    for x0, y0, x1, y1 in config.world.regions_mm(WORKSPACE_MM):
        x, y = positions.T
        inside |= (x - half >= x0) & (x + half <= x1) & (y - half >= y0) & (y + half <= y1)
    return inside


def _scene(layout: str, world: WorldConfig = NO_WORLD) -> Scene:
    """The compiled scene of ``layout`` (empty: the default bed) in ``world``, compiled once
    per process and layout file version: a run start asks for it up to three times
    (simulator, scan key, grid key)."""
    return _compiled_scene(layout, _stamp(layout), world)


def _stamp(layout: str) -> int | None:
    """The layout file's version (its modification time), None for the default bed."""
    return Path(layout).stat().st_mtime_ns if layout and Path(layout).is_file() else None


@functools.lru_cache(maxsize=2)
def _compiled_scene(layout: str, stamp: int | None, world: WorldConfig) -> Scene:
    from lettuce_mj.beds.bed import build_scene, load_scene

    if not world.active:
        return load_scene(layout or None)
    return build_scene(world_layout(layout, world))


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

    first = layout_from_dict(_compiled_scene(layout, stamp, NO_WORLD).metadata["layout"])
    return build_scene(grown_layout(first, GrowthRegion(center_mm, side_mm), days))


def stage_scans(
    config: SimulatorConfig,
    growth: GrowthConfig,
    progress: bool = True,
    channels: tuple[str, ...] = ("gray",),
) -> list[Path]:
    """The replayed scan of each stage of ``growth``, the bed as laid out first (cached, made on
    first use)."""
    stages = range(len(growth.at) + 1)
    return [replay_dataset(config, progress, channels, growth=growth, stage=stage) for stage in stages]


def with_growth(
    sim: Simulator,
    config: SimulatorConfig,
    growth: GrowthConfig,
    progress: bool = True,
    channels: tuple[str, ...] = ("gray",),
    scans: list[Path] | None = None,
) -> Simulator:
    """``sim`` with the stages of ``growth`` (as it is when ``growth.at`` is empty): the live
    gantry compiles a stage's scene when it first changes to it, the replay answers from a scan
    of each stage: ``scans``, or :func:`stage_scans`."""
    if not growth.at:
        return sim
    if config.kind == "live":
        from lettuce_mj.sim.gantry import Gantry

        assert isinstance(sim, Gantry)
        sim.set_stages(lambda stage: _stage_scene(config.layout, growth, stage))
    else:
        from lettuce_mj.datasets.replay import ReplaySimulator

        assert isinstance(sim, ReplaySimulator)
        if scans is None:
            scans = stage_scans(config, growth, progress, channels)
        sim.set_stages(scans.__getitem__)
    return sim


def scene_key(config: SimulatorConfig, world: WorldConfig = NO_WORLD) -> str:
    """A short name of the live scene for cache file names: the compiled model's hash, and
    the world's distractor.

    Hashing the compiled model (not the layout file) also renews caches when the plant
    generator, the gantry model or the camera change.
    """
    return f"scene-{_scene(config.layout, world).fingerprint()}{world.key()}"


def image_set_path(config: RunConfig, progress: bool = True) -> Path:
    """Where the image set is read from: ``data.images``, the replayed scan, or the cached grid
    of the live scene (which :func:`image_set` renders when it is missing)."""
    channels = config.modality.channels
    if config.data.images:
        return Path(config.data.images)
    if config.simulator.kind == "replay":
        return replay_dataset(config.simulator, progress, channels, config.world)
    scene = scene_key(config.simulator, config.world)
    name = f"{scene}-{config.data.grid_spacing_mm:g}mm{_channels_key(channels)}.npz"
    return cache_dir() / "grids" / name


def off_grid_test_images(config: RunConfig, positions_mm: np.ndarray) -> ImageSet:
    """The held-out test images at ``positions_mm``, rendered on the configured bed (with the
    run's distractor) by a gantry of their own (cached; agent.runs.test_images)."""
    if config.simulator.kind == "grbl" or (config.simulator.kind == "replay" and config.simulator.dataset):
        shown = "a real gantry shows" if config.simulator.kind == "grbl" else "a recorded store may show"
        raise ValueError(
            "data.test_from = 'off-grid' renders test images of simulator.layout's bed, but "
            f"{shown} another: set data.test_from = 'all' or 'cae-held-out'"
        )
    from lettuce_mj.sim.gantry import Gantry, GantryConfig

    channels, world = config.modality.channels, config.world
    scene = _scene(config.simulator.layout, world)  # in the run's world: its distractor drawn as it is
    return rendered_images(
        positions_mm,
        lambda: _rendering(Gantry(scene, GantryConfig(channels=channels), distractor_seed=config.seed)),
        f"{scene_key(config.simulator, world)}-seed{config.seed}"
        if world.active
        else scene_key(config.simulator),
        channels,
    )


def other_bed_images(config: RunConfig, positions_mm: np.ndarray) -> ImageSet:
    """Gray images at ``positions_mm`` of another bed than the run's: the random layout of
    ``goals.unreachable_bed_seed`` (cached like the test images)."""
    from lettuce_mj.beds.bed import build_scene
    from lettuce_mj.beds.layout_generators import random_layout
    from lettuce_mj.sim.gantry import Gantry

    scene = build_scene(random_layout(config.goals.unreachable_bed_seed))
    return rendered_images(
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
    """The configured image set, the replayed scan, or a grid rendered from ``sim`` once and cached.

    A world's grid is rendered by a simulator of its own, its distractors drawn from the
    stream of :data:`IMAGE_SET_SEED`: the cached set is the one any run's seed would render,
    and the run's stream is left where it was."""
    path = image_set_path(config, progress)
    if path.exists() or config.data.images or config.simulator.kind == "replay":
        return load_image_set(path, config.modality.channels)
    if sim is None:
        raise ValueError("no image set given (data.images) and no simulator to render one")
    own = config.world.active
    if own:
        sim = make_simulator(
            config.simulator, progress, config.modality.channels, config.world, IMAGE_SET_SEED
        )
    try:
        points = grid_points(sim.workspace_mm, config.data.grid_spacing_mm)
        announce(
            f"rendering the image set ({len(points)} images every {config.data.grid_spacing_mm:g} mm, "
            f"cached in {path})",
            rendering_seconds(sim.render_at, points),
            "skip it with an image set of your own (data.images, e.g. --images SET.npz)",
        )
        images = render_grid(sim, config.data.grid_spacing_mm, progress)
    finally:
        if own:
            sim.close()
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

    A checkpoint is checked against ``cae.preset`` unless that is ``auto``. A CAE already
    cached here for these images and settings comes before the one shipped in the package, so
    that runs begun with it resume with it.
    """
    if config.cae.checkpoint and modality == "gray":
        expected = None if config.cae.preset == "auto" else config.cae.preset
        return load_cae(checkpoint_path(config.cae.checkpoint), expected)
    inputs = modality_images(images.channels(), modality)
    preset = cae_preset(config)
    train = CAETrainConfig(preset=preset, epochs=config.cae.epochs, batch_size=config.cae.batch_size)
    # keyed by the images' content: a store or file rewritten in place gets its own CAE
    digest = arrays_sha256(inputs, images.positions_mm)
    folder = cache_dir() / "cae" / f"images-{digest[:16]}-{preset}-e{train.epochs}-b{train.batch_size}"
    path = folder / "cae.pt"
    shipping = config.cae.shipped and modality == "gray"
    if (
        shipping
        and not (folder / "cae_summary.json").exists()
        and (shipped := find_shipped_cae(digest, train))
    ):
        return load_cae(shipped, preset)
    with exclusive_lock(folder, "CAE cache", wait=True):  # another run may be training it
        if not (folder / "cae_summary.json").exists():
            _announce_cae(inputs, train, modality, folder, shipped_cae_mismatch(train) if shipping else "")
            train_cae(inputs, train, folder, resume=True, progress=progress)
    return load_cae(path, preset)


def _announce_cae(
    inputs: np.ndarray, train: CAETrainConfig, modality: str, folder: Path, why_not_shipped: str
) -> None:
    skip = (
        "skip it with a trained CAE (cae.checkpoint, e.g. --cae cae.pt from `lettuce-agent train-cae`) "
        "or fewer epochs (cae.epochs)"
        if modality == "gray"
        else "it is trained once and cached; fewer epochs: cae.epochs"
    )
    announce(
        f"training the {modality} CAE ({train.preset}, {train.epochs} epochs on {len(inputs)} images, "
        f"cached in {folder}){why_not_shipped}",
        cae_training_seconds(inputs, train),
        skip,
    )


def modality_caes(config: RunConfig, images: ImageSet, progress: bool = True) -> list[CAE]:
    """The CAE of each modality in use (``modality.use``), in order."""
    return [trained_cae(config, images, progress, name) for name in config.modality.names]
