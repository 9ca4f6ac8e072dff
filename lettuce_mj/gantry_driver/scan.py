"""A grid scan of the real bed through the driver: the camera at every grid point, into a
scan store (:mod:`lettuce_mj.datasets.dataset`) that replays, trains CAEs and gives image
sets as a rendered scan does.

The gantry visits each chunk's points row by row, alternating direction, and takes one
stop-and-shoot frame at each, calibrated to the store's gray size. Every point must lie in the
controller's travel, and is checked before the first move. A point is stored at its grid
position once the machine has stopped within :data:`REACHED_MM` of it (a move that stops
farther away ends the scan). A chunk is written when all its points are shot, so an interrupted
scan resumes (``resume``) from its first missing chunk; chunks are small
(:data:`DRIVER_CHUNK_LEN` points) so that little is shot again. Positions are work coordinates
of the work offset the scan began with (its metadata's ``grbl.wco_mm``): a resumed scan shoots
at the same machine positions whatever the controller's offset is now.
"""

from __future__ import annotations

import shutil
from dataclasses import asdict
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lettuce_mj.datasets.dataset import (
    Dataset,
    DatasetError,
    create_dataset,
    open_dataset,
    open_scan_root,
    store_attributes,
)
from lettuce_mj.datasets.grid import Grid
from lettuce_mj.files import exclusive_lock
from lettuce_mj.gantry_driver.config import Calibration, DriverConfig, DriverError, parse_crop
from lettuce_mj.gantry_driver.gantry import GrblGantry

REACHED_MM = 0.5
DRIVER_CHUNK_LEN = 16
SCAN_RESUME_HINT = (
    "rerun the same `lettuce-mj scan run` with --resume: it continues from the last whole chunk"
)
_IDENTITY_KEYS = ("grid", "chunk_len", "channels", "camera")


def driver_scan(
    output: str | Path,
    config: DriverConfig,
    grid: Grid,
    chunk_len: int | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> Dataset:
    """Shoot the gray image (of ``config.calibration.size``) at every point of ``grid`` with the
    gantry and camera of ``config``, into the scan store ``output``; return it, finished."""
    output = Path(output)
    if resume and overwrite:
        raise ValueError("pass either --resume or --overwrite, not both")
    if chunk_len is not None and chunk_len < 1:
        raise ValueError(f"chunk_len={chunk_len} must be >= 1")
    positions = grid.positions_mm()
    with exclusive_lock(output, "scan store"):
        offset = _resumed_offset(output) if resume else None
        with GrblGantry(config, work_offset_mm=offset, resume_hint=SCAN_RESUME_HINT) as gantry:
            return _scan(output, config, grid, positions, gantry, chunk_len, resume, overwrite, progress)


def _resumed_offset(output: Path) -> np.ndarray | None:
    """The work offset a scan to resume in ``output`` began with (None: nothing to resume)."""
    if not (output.is_dir() and any(output.iterdir())):
        return None
    stored = open_dataset(output, require_complete=False).metadata.get("grbl", {}).get("wco_mm")
    try:
        offset = np.array(stored, dtype=np.float64)
    except (TypeError, ValueError):
        offset = np.array([])
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise ValueError(
            f"{output} holds a scan without a work offset (grbl.wco_mm is {stored!r}, not x, y, z in mm): "
            "not one shot through the driver, or damaged; give another output folder, or pass "
            "--overwrite to replace it"
        )
    return offset


def _scan(
    output: Path,
    config: DriverConfig,
    grid: Grid,
    positions: np.ndarray,
    gantry: GrblGantry,
    chunk_len: int | None,
    resume: bool,
    overwrite: bool,
    progress: bool,
) -> Dataset:
    for corner in (positions.min(axis=0), positions.max(axis=0)):
        gantry.checked_target(corner)
    attrs = _metadata(config, gantry)
    chunk = chunk_len or DRIVER_CHUNK_LEN
    dataset = _prepare(output, grid, {"gray": config.calibration.size}, attrs, chunk, resume, overwrite)
    todo = np.flatnonzero(~dataset.done_chunks())
    done = len(dataset) - sum(len(positions[dataset.chunk_slice(int(c))]) for c in todo)
    with tqdm(
        total=len(dataset), initial=done, unit="img", desc=f"scan {output.name}", disable=not progress
    ) as bar:
        for index in todo:
            where = dataset.chunk_slice(int(index))
            gray = np.empty((where.stop - where.start, *config.calibration.size), np.uint8)
            for offset in _serpentine(positions[where], grid.spacing_mm):
                gray[offset] = _shoot(gantry, positions[where.start + offset])
                bar.update(1)
            dataset.write_chunk(int(index), positions[where], {"gray": gray})
    return open_dataset(output)


def _shoot(gantry: GrblGantry, point_mm: np.ndarray) -> np.ndarray:
    samples = gantry.render_at(*point_mm)
    reached = samples.positions_mm[-1]
    if not np.hypot(*(reached - point_mm)) <= REACHED_MM:  # NaN too
        raise DriverError(
            f"the gantry stopped at {reached[0]:g},{reached[1]:g} mm for the grid point "
            f"{point_mm[0]:g},{point_mm[1]:g} mm (more than {REACHED_MM:g} mm away); check the machine's "
            "mechanics and settings, then resume the scan (--resume)"
        )
    return samples.gray[-1]


def _serpentine(points_mm: np.ndarray, spacing_mm: float) -> np.ndarray:
    """Indices of ``points_mm`` row by row (y), every other row backwards on x."""
    row = np.round(points_mm[:, 1] / spacing_mm).astype(int)
    x = np.where(row % 2 == 0, points_mm[:, 0], -points_mm[:, 0])
    return np.lexsort((x, row))


def _metadata(config: DriverConfig, gantry: GrblGantry) -> dict:
    settings = gantry.link.settings
    calibration = asdict(config.calibration)
    return {
        "layout": {"json": None, "path": None},  # the real bed: no layout
        "camera": {"height_m": None, "source": config.camera, "calibration": calibration},
        "render": {
            "gray": f"camera frames cropped, resized (area), gray by {config.calibration.gray}",
            "positions": f"grid targets; the machine stopped within {REACHED_MM:g} mm of each (Grbl WPos)",
        },
        "grbl": {
            "port": config.port,
            "travel_mm": [settings[130], settings[131]],
            "machine_space": config.machine_space,
            "machine_spaces": list(gantry.machine_spaces),
            "wco_mm": gantry.work_offset_mm.tolist(),  # positions are relative to it
        },
        "versions": _versions(),
    }


def _versions() -> dict[str, str]:
    versions = {}
    for name in ("lettuce-mj", "numpy", "zarr", "opencv-python-headless", "pyserial"):
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def _prepare(
    output: Path,
    grid: Grid,
    sizes: dict[str, tuple[int, int]],
    attrs: dict,
    chunk_len: int,
    resume: bool,
    overwrite: bool,
) -> Dataset:
    """A new store, the one to resume, or a replaced scan store; never anything else touched."""
    if output.exists() and not output.is_dir():
        raise ValueError(f"output {output} is a file; give a folder path for the scan store")
    if not (output.is_dir() and any(output.iterdir())):
        return create_dataset(output, grid, sizes, attrs, chunk_len)
    if resume:
        dataset = open_dataset(output, require_complete=False, writable=True)
        expected = store_attributes(grid, sizes, attrs, chunk_len)
        stored = dataset.metadata | {"grid": dataset.grid.to_json()}  # as written now, y extent included
        for key in _IDENTITY_KEYS:
            if stored.get(key) != expected[key]:
                raise ValueError(
                    f"{output} holds a scan with other {key} settings than this one; resume with the "
                    "same grid, camera and calibration, or pass --overwrite to replace it"
                )
        return dataset
    if not overwrite:
        raise ValueError(
            f"output folder {output} is not empty; pass --resume to continue the scan in it, "
            "or --overwrite to replace it"
        )
    try:
        open_scan_root(output)
    except DatasetError as error:
        raise ValueError(f"refusing to overwrite {output}: it is not a scan store ({error})") from error
    shutil.rmtree(output)
    return create_dataset(output, grid, sizes, attrs, chunk_len)


def scan_with_options(
    output: Path,
    grid: Grid,
    *,
    port: str | None,
    camera: str | None,
    machine_space: str,
    crop: str,
    channels: str,
    gray_size: tuple[int, int],
    chunk_len: int | None,
    resume: bool,
    overwrite: bool,
    progress: bool,
) -> Dataset:
    """``lettuce-mj scan run --grbl PORT --camera SOURCE``, its options checked and named."""
    if port is None or camera is None:
        raise ValueError("--grbl PORT and --camera SOURCE go together: give both to scan through the driver")
    if channels.replace(" ", "") != "gray":
        raise ValueError(f"--channels {channels}: a scan through the driver stores gray images; give -c gray")
    calibration = Calibration(crop=parse_crop(crop, "--camera-crop"), size=gray_size)
    config = DriverConfig(port=port, camera=camera, machine_space=machine_space, calibration=calibration)
    return driver_scan(output, config, grid, chunk_len, resume=resume, overwrite=overwrite, progress=progress)
