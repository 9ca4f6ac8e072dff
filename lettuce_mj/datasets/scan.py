"""Scan a layout: render the gantry camera at every point of a grid into a scan store.

Work is split by store chunk: a worker (this process, a local process pool, or Ray
tasks) rebuilds the scene from the layout's JSON, renders a chunk's positions and returns
the images; only this process writes the store, one chunk and then its completion
marker at a time. Which chunks are done is read back from the markers, so a scan that
was interrupted (even by SIGKILL) resumes with the chunks it lacks. Every worker renders a
position the same way, so serial, parallel and Ray scans write byte-identical stores.

Grid points beyond the 750 mm soft limits (the default grid reaches 785 mm, as the
recorded dataset behind the paper did) are rendered by setting the joint positions
directly: the image is what the camera sees with the carriages there; no limit, clip or
dynamics is involved.

A layout with distractors (parts of the bed redrawn before every sample) is scanned in
``ScanConfig.variants`` = K variants where a position's view meets one (its K renders are
draws 0..K-1 of the stream seeded ``variant_seed``, lettuce_mj.sim.distractor_draws), and once
elsewhere, so a replay can draw one of K per sample and keep its speed.
"""

from __future__ import annotations

import math
import os
import platform
import shutil
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lettuce_mj.beds.bed import DEFAULT_BED, build_scene
from lettuce_mj.beds.layout import layout_from_dict, load_layout
from lettuce_mj.datasets.dataset import (
    CHANNEL_FORMATS,
    COORDINATES,
    DONE,
    POSITIONS,
    SEES_DISTRACTOR,
    Dataset,
    DatasetError,
    Grid,
    chunk_len_for,
    create_dataset,
    image_nbytes,
    open_dataset,
    open_scan_root,
    store_attributes,
    variants_name,
)
from lettuce_mj.files import exclusive_lock
from lettuce_mj.resources import asset_path
from lettuce_mj.sim.camera import CameraRenderer
from lettuce_mj.sim.distractor_draws import distractors_in_view, footprint_half_mm
from lettuce_mj.sim.gantry import Gantry
from lettuce_mj.sim.sampling import CHANNELS, GantryConfig, check_image_size
from lettuce_mj.sim.scene import CAMERA_NAME, DEFAULT_CAMERA_HEIGHT_M, Scene, mujoco
from lettuce_mj.workers import process_map, ray_map

# Metadata that must match for a resumed scan to continue the same one: everything that
# changes pixels (the camera height and intrinsics included) or the store's layout.
MAX_CHUNK_BYTES = 2**30
_IDENTITY_KEYS = ("grid", "chunk_len", "channels", "layout", "camera", "render", "versions", "distractors")
MAX_VARIANTS = 64


class ScanError(ValueError):
    """A scan that cannot start: bad arguments, or an output folder it must not touch."""


@dataclass(frozen=True)
class ScanConfig:
    """What a scan renders, and where."""

    grid: Grid = field(default_factory=Grid)
    """Positions: by default every 5 mm over 0..785 mm on x and y (158 x 158)."""
    channels: tuple[str, ...] = ("gray",)
    """Any of gray, rgb, depth, segmentation."""
    gray_size: tuple[int, int] = (64, 64)
    """(height, width) of gray, depth and segmentation images."""
    rgb_size: tuple[int, int] = (256, 256)
    """(height, width) of RGB images."""
    camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M
    """Camera height above the bed with the z carriage at home, in metres."""
    z_mm: float = 0.0
    """The z carriage's height from home during the scan (negative: lowered), in mm."""
    chunk_len: int | None = None
    """Positions per chunk (the unit of work and of resume); None sizes chunks to about 8 MiB."""
    variants: int = 8
    """A layout with distractors: renders (K) of each position whose view meets one."""
    variant_seed: int = 0
    """A layout with distractors: the seed of the draws its variants are."""

    def __post_init__(self) -> None:
        unknown = [c for c in self.channels if c not in CHANNELS]
        if unknown or not self.channels or len(set(self.channels)) != len(self.channels):
            raise ScanError(
                f"channels {list(self.channels)}: choose distinct ones from {', '.join(CHANNELS)}"
            )
        for name in ("gray_size", "rgb_size"):
            try:
                check_image_size(name, getattr(self, name))
            except ValueError as error:
                raise ScanError(str(error)) from None
        if not (math.isfinite(self.z_mm) and self.z_mm <= 0):
            raise ScanError(f"z {self.z_mm} mm: z runs down from home, give 0 or a negative height in mm")
        if self.chunk_len is not None and self.chunk_len < 1:
            raise ScanError(f"chunk_len={self.chunk_len} must be >= 1")
        if not 1 <= self.variants <= MAX_VARIANTS or self.variant_seed < 0:
            raise ScanError(
                f"variants={self.variants}, variant_seed={self.variant_seed}: give 1 to {MAX_VARIANTS} "
                "variants and a seed >= 0"
            )
        largest = max(image_nbytes(name, size) for name, size in self.channel_sizes().items())
        if self.resolved_chunk_len * largest > MAX_CHUNK_BYTES:
            raise ScanError(
                f"chunk_len={self.chunk_len} makes chunks of {self.resolved_chunk_len * largest / 2**30:.1f} "
                f"GiB (a chunk is held in memory while it is written); use at most "
                f"{MAX_CHUNK_BYTES // largest} positions per chunk, or leave it unset (about 8 MiB)"
            )

    @property
    def aspect(self) -> float:
        """The widest image's width / height: what its footprint spans beyond a square's."""
        return max(width / height for height, width in self.channel_sizes().values())

    def channel_sizes(self) -> dict[str, tuple[int, int]]:
        sizes = {}
        for channel in self.channels:
            height, width = self.rgb_size if channel == "rgb" else self.gray_size
            sizes[channel] = (int(height), int(width))
        return sizes

    @property
    def resolved_chunk_len(self) -> int:
        return self.chunk_len or chunk_len_for(self.channel_sizes())


@dataclass(frozen=True)
class SceneSource:
    """A layout as plain JSON data, from which any process can rebuild the scene."""

    layout: dict
    path: str | None = None  # where it was read from, for the record

    @classmethod
    def from_file(cls, path: str | Path | None = None) -> SceneSource:
        """Read and validate a layout file; None is the shipped default bed."""
        path = asset_path(DEFAULT_BED) if path is None else Path(path)
        if not path.is_file():
            raise ScanError(f"layout file {path} does not exist; give the path of a layout JSON file")
        return cls(load_layout(path).to_dict(), str(path))

    def build(self, camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M) -> Scene:
        return build_scene(layout_from_dict(self.layout), camera_height_m)


@dataclass(frozen=True)
class _Job:
    """Everything a worker needs, picklable (the scene is rebuilt, never pickled)."""

    source: SceneSource
    config: ScanConfig


class _ChunkRenderer:
    """A worker's scene and gantry, rendering one chunk of positions at a time."""

    def __init__(self, job: _Job) -> None:
        config = job.config
        self.positions_mm = config.grid.positions_mm()
        self.chunk_len = config.resolved_chunk_len
        self.channels = config.channels
        gantry_config = GantryConfig(
            channels=config.channels, gray_size=config.gray_size, rgb_size=config.rgb_size, z_mm=config.z_mm
        )
        scene = job.source.build(config.camera_height_m)
        self.gantry = Gantry(scene, gantry_config, distractor_seed=config.variant_seed)
        self.variants = config.variants if self.gantry.distractors else 1
        self.sees = distractors_in_view(scene, self.positions_mm, config.aspect)

    def render(self, chunk: int) -> dict[str, np.ndarray]:
        where = slice(chunk * self.chunk_len, (chunk + 1) * self.chunk_len)
        observations, variants = [], []
        for point, sees in zip(self.positions_mm[where], self.sees[where], strict=True):
            # place() skips the workspace check: the grid may reach past the soft limits
            self.gantry.place(point)
            renders = []
            for variant in range(self.variants if sees else 1):
                self.gantry.distractors.seek(variant)
                renders.append(self.gantry.observe())
            observations.append(renders[0])
            variants.append(renders[1:])
        images = {c: np.stack([o[c] for o in observations]) for c in self.channels}
        if self.variants > 1:
            for channel, first in list(images.items()):
                fill = np.full(
                    (self.variants - 1, *first.shape[1:]), CHANNEL_FORMATS[channel][2], first.dtype
                )
                images[variants_name(channel)] = np.stack(
                    [np.stack([o[channel] for o in renders]) if renders else fill for renders in variants]
                )
        return images

    def close(self) -> None:
        self.gantry.close()


_worker: tuple[_Job, _ChunkRenderer] | None = None


def _render_chunk(job: _Job, chunk: int) -> dict[str, np.ndarray]:
    """Render one chunk in this process, reusing its scene across calls for the same job."""
    global _worker
    if _worker is None or _worker[0] != job:
        _release_worker()
        _worker = (job, _ChunkRenderer(job))
    return _worker[1].render(chunk)


def _release_worker() -> None:
    global _worker
    if _worker is not None:
        _worker[1].close()
        _worker = None


def _serial(job: _Job, chunks: list[int]) -> Iterator[tuple[int, dict]]:
    try:
        for chunk in chunks:
            yield chunk, _render_chunk(job, chunk)
    finally:
        _release_worker()


def _versions() -> dict[str, str]:
    names = ("lettuce-mj", "mujoco", "numpy", "zarr", "opencv-python-headless")
    versions = {"python": platform.python_version()}
    for name in names:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def sees_distractor(job: _Job, scene: Scene) -> np.ndarray:
    """(N,) bool per grid position: whether its view meets one of the scene's distractors."""
    return distractors_in_view(scene, job.config.grid.positions_mm(), job.config.aspect)


def scan_metadata(job: _Job, scene: Scene) -> dict:
    """The store's record of how it was made: layout, scene, camera, render settings, versions
    (and, for a bed with distractors, their regions, the variant count and seed)."""
    camera = CameraRenderer(scene)  # creates no GL context until it renders
    intrinsics = {}
    for channel, (height, width) in job.config.channel_sizes().items():
        k = camera.intrinsics(height, width)
        intrinsics[channel] = {
            "height": height,
            "width": width,
            "fovy_deg": k.fovy_deg,
            "focal_px": k.focal_px,
            "principal_point_px": list(k.principal_point),
        }
    camera.close()
    return {
        "layout": {"json": job.source.layout, "path": job.source.path},
        "scene": {
            "objects": scene.object_names,
            "plants": scene.metadata.get("plants", []),
            "triangles": scene.metadata.get("triangles"),
        },
        "camera": {
            "name": CAMERA_NAME,
            "height_m": job.config.camera_height_m + job.config.z_mm / 1000.0,
            "intrinsics": intrinsics,
        }
        | ({"z_mm": job.config.z_mm} if job.config.z_mm else {}),  # z at home: as scans before z
        "render": {
            "backend": os.environ.get("MUJOCO_GL", ""),
            "gray": "ITU-R BT.601 luma of the RGB render, uint8",
            "depth": "metres along the optical axis, float32",
            "segmentation": "layout plant index per pixel, -1 for bed, gantry and sky, int32",
            "positions": "joint positions set directly (no dynamics, no soft-limit clip), also beyond 750 mm",
        },
        "versions": _versions(),
    } | _distractor_metadata(job, scene)


def _distractor_metadata(job: _Job, scene: Scene) -> dict:
    entries = scene.metadata.get("distractors", [])
    if not entries:
        return {}  # as stores before distractors
    record = [{key: entry[key] for key in ("kind", "region_mm", "reach_mm")} for entry in entries]
    return {
        "distractors": {
            "variants": job.config.variants,
            "seed": job.config.variant_seed,
            "views": int(sees_distractor(job, scene).sum()),
            "entries": record,
            "variant": "draw k of this seed's stream (lettuce_mj.sim.distractor_draws); 0 is in the channel",
        }
    }


def _differences(stored: object, wanted: object, where: str, limit: int = 3) -> str:
    """The first few settings that differ, as ``where.key: stored -> wanted``."""
    found: list[str] = []

    def walk(a: object, b: object, path: str) -> None:
        if len(found) >= limit or a == b:
            return
        if isinstance(a, dict) and isinstance(b, dict):
            for key in sorted(set(a) | set(b), key=str):
                walk(a.get(key), b.get(key), f"{path}.{key}")
        elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
            for index, (x, y) in enumerate(zip(a, b, strict=True)):
                walk(x, y, f"{path}[{index}]")
        else:
            found.append(f"{path}: store {_short(a)}, now {_short(b)}")

    walk(stored, wanted, where)
    return "; ".join(found)


def _short(value: object, width: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def _prepare(output: Path, job: _Job, scene: Scene, attrs: dict, resume: bool, overwrite: bool) -> Dataset:
    """Create the store, or reopen it for resume; refuse to touch anything else."""
    config = job.config
    if output.exists() and not output.is_dir():
        raise ScanError(f"output {output} is a file; give a folder path for the scan store")
    if output.is_dir() and any(output.iterdir()):
        if resume:
            dataset = open_dataset(output, require_complete=False, writable=True)
            expected = store_attributes(config.grid, config.channel_sizes(), attrs, config.resolved_chunk_len)
            stored = dataset.metadata | {"grid": dataset.grid.to_json()}  # as written now, y extent included
            for key in _IDENTITY_KEYS:
                if stored.get(key) != expected.get(key):
                    raise ScanError(
                        f"{output} holds a scan with other {key} settings than this one "
                        f"({_differences(stored.get(key), expected.get(key), key)}); resume with "
                        "the same layout and options, or pass --overwrite to replace it"
                    )
            for partial in output.rglob("*.partial"):  # left by a writer killed mid-rename
                partial.unlink()
            dataset.mark_not_done(list(dataset.missing_chunk_files()))  # deleted or lost files
            return dataset
        if not overwrite:
            raise ScanError(
                f"output folder {output} is not empty; pass --resume to continue the scan in it, "
                "or --overwrite to replace it"
            )
        try:
            metadata = open_scan_root(output)  # a store killed while its arrays were created still counts
        except DatasetError as error:
            raise ScanError(f"refusing to overwrite {output}: it is not a scan store ({error})") from error
        channels = metadata.get("channels", {})
        own = {
            "zarr.json",
            POSITIONS,
            DONE,
            SEES_DISTRACTOR,
            *COORDINATES,
            *channels,
            *map(variants_name, channels),
        }
        foreign = sorted(entry.name for entry in output.iterdir() if entry.name not in own)
        if foreign:
            raise ScanError(
                f"refusing to overwrite {output}: it holds files that are not the store's "
                f"({', '.join(foreign[:5])}); move them out first"
            )
        shutil.rmtree(output)
    sees = np.asarray(sees_distractor(job, scene)) if "distractors" in attrs else None
    return create_dataset(output, config.grid, config.channel_sizes(), attrs, config.resolved_chunk_len, sees)


BED_GEOM = "bed"  # the soil plane of mjcf/scene.xml
OVERHANG = 0.5  # of the view's half-width: how far past the soil bed's edge a view may reach


def check_views_on_bed(scene: Scene, config: ScanConfig) -> None:
    """Refuse a grid whose camera views reach past the soil bed by more than :data:`OVERHANG`
    of their half-width (a quarter of the image: such views would be stored as images of the
    void around the bed), naming the extent the bed allows."""
    bed = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_GEOM, BED_GEOM)
    centre_mm, half_mm = scene.model.geom_pos[bed][:2] * 1000.0, scene.model.geom_size[bed][:2] * 1000.0
    inset_mm = (1.0 - OVERHANG) * footprint_half_mm(scene, config.aspect)  # at home, the view's widest
    allowed_low, allowed_high = centre_mm - half_mm + inset_mm, centre_mm + half_mm - inset_mm
    grid = config.grid
    for axis, (low, high), flags in (
        (0, grid.x_extent_mm, ("--low", "--high")),
        (1, grid.y_extent_mm, ("--y-low", "--y-high")),
    ):
        name, first, last = "xy"[axis], allowed_low[axis], allowed_high[axis]
        if low < first - 1e-6 or high > last + 1e-6:
            raise ScanError(
                f"the grid spans {name} {low:g}..{high:g} mm, where the camera's view would show more "
                f"than a quarter of the void past the soil bed: keep {flags[0]} and {flags[1]} within "
                f"{name} {first:.0f}..{last:.0f} mm"
            )


def scan(
    output: str | Path,
    source: SceneSource,
    config: ScanConfig | None = None,
    *,
    workers: int = 1,
    ray_address: str | None = None,
    use_ray: bool = False,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> Dataset:
    """Render ``source``'s scene at every grid position of ``config`` into the store ``output``.

    ``workers`` > 1 renders in that many local processes; ``use_ray`` renders in Ray tasks
    (connecting to ``ray_address``, or starting a local Ray when None and none is running).
    ``resume`` continues an interrupted scan in ``output``; ``overwrite`` replaces a scan
    store there. Returns the finished dataset.
    """
    config = config or ScanConfig()
    output = Path(output)
    if resume and overwrite:
        raise ScanError("pass either --resume or --overwrite, not both")
    if workers < 1:
        raise ScanError(f"workers={workers} must be >= 1")
    job = _Job(source, config)
    scene = source.build(config.camera_height_m)  # fails here, before any file is touched
    check_views_on_bed(scene, config)
    with exclusive_lock(output, "scan store"):
        dataset = _prepare(output, job, scene, scan_metadata(job, scene), resume, overwrite)
        _render_missing_chunks(dataset, job, workers, ray_address, use_ray, progress)
    return open_dataset(output)


def _render_missing_chunks(
    dataset: Dataset, job: _Job, workers: int, ray_address: str | None, use_ray: bool, progress: bool
) -> None:
    config = job.config
    done = dataset.done_chunks()
    todo = [int(c) for c in np.flatnonzero(~done)]
    chunks: Iterable[tuple[int, dict]]
    if use_ray:
        chunks = ray_map(_render_chunk, todo, ray_address, job)
    elif workers > 1:
        chunks = process_map(_render_chunk, todo, workers, job)
    else:
        chunks = _serial(job, todo)
    positions = config.grid.positions_mm()
    initial = len(dataset) - sum(len(positions[dataset.chunk_slice(c)]) for c in todo)
    with tqdm(
        total=len(dataset),
        initial=initial,
        unit="img",
        desc=f"scan {dataset.path.name}",
        disable=not progress,
        smoothing=0.1,
    ) as bar:
        for chunk, images in chunks:
            where = dataset.chunk_slice(chunk)
            dataset.write_chunk(chunk, positions[where], images)
            bar.update(where.stop - where.start)
