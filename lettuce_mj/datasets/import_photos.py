"""Recorded photos into a scan store: a folder of photos taken on a grid by the robot.

Photos are found by their names, ``x{XXX}_y{YYY}.jpeg`` (``.jpg``, ``.png``: the camera
position in mm, as :mod:`lettuce_mj.datasets.export` writes and the original dataset was
named), or by a CSV of ``file,x,y`` rows (mm; files relative to the folder). Their positions
must form a complete grid, one spacing on x and y and an extent on each
(:mod:`lettuce_mj.datasets.photo_grid`); the store records that grid. Colour photos give
``gray`` (BT.601 luma, as the simulated camera's) and ``rgb``; gray photos give ``gray``.
Every image is resized to the store's size (area interpolation).

Only regular files inside the folder are read: a CSV row leading out of it (an absolute path,
``..``) or a link out of it is refused by its name, before anything is opened. Everything that
can be checked without decoding (names, the CSV, the grid, each photo's size from its PNG or
JPEG header, the output) is checked first: a photo of more than ``max_pixels``, or of another
size than the first (unless ``mixed_sizes``), is refused before any is decoded. The photos are
then decoded one store chunk at a time, so a folder of any size is never held in memory. The
store is written to a hidden sibling folder and renamed into place at the end: an error (one
line naming the file and the fix) leaves no store.
"""

from __future__ import annotations

import csv
import io
import math
import os
import platform
import re
import shutil
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from lettuce_mj.datasets.dataset import (
    COORDINATES,
    DONE,
    POSITIONS,
    Dataset,
    DatasetError,
    chunk_len_for,
    create_dataset,
    open_dataset,
    open_scan_root,
)
from lettuce_mj.datasets.grid import Grid
from lettuce_mj.datasets.photo_grid import photo_grid
from lettuce_mj.datasets.photo_size import MAX_PIXELS, photo_size
from lettuce_mj.files import exclusive_lock
from lettuce_mj.sim.sampling import check_image_size

# The export's (and the original dataset's) naming, with the lossless PNG beside JPEG.
PHOTO_NAME = re.compile(r"^x(\d{3,})_y(\d{3,})\.(?:jpe?g|png)$", re.IGNORECASE)
PHOTO_CHANNELS = ("gray", "rgb")
CSV_HEADER = ["file", "x", "y"]
DECODE_THREADS = min(8, os.cpu_count() or 1)  # OpenCV decodes and resizes without the GIL


class PhotoImportError(ValueError):
    """Photos, positions or an output that cannot be imported as asked."""


@dataclass(frozen=True)
class Photo:
    """One photo to import: its file, how messages name it, and where it was taken (mm)."""

    path: Path
    label: str
    position_mm: tuple[float, float]


def photos_in_folder(folder: str | Path) -> list[Photo]:
    """The photos of ``folder``, placed by their ``x{XXX}_y{YYY}`` names (hidden files ignored)."""
    folder = _check_folder(folder)
    photos = []
    for path in sorted(folder.iterdir()):
        if path.name.startswith("."):
            continue
        match = PHOTO_NAME.match(path.name)
        if match:
            _check_inside(folder, path.name, str(path))
        if not match or not path.is_file():
            raise PhotoImportError(
                f"{path}: the name matches no photo convention (x{{XXX}}_y{{YYY}}.jpeg, .jpg or .png, "
                "positions in mm); rename it, move it out of the folder, or give the positions as a CSV "
                "with --positions"
            )
        photos.append(Photo(path, str(path), (float(match[1]), float(match[2]))))
    if not photos:
        raise PhotoImportError(f"{folder} holds no photos; give a folder of x{{XXX}}_y{{YYY}}.jpeg photos")
    return photos


def photos_from_csv(folder: str | Path, positions_csv: str | Path) -> list[Photo]:
    """The photos a CSV of ``file,x,y`` rows (mm, an optional header row) places; files are
    relative to ``folder``. Every file it names must exist; each may appear once."""
    folder, positions_csv = _check_folder(folder), Path(positions_csv)
    if not positions_csv.is_file():
        raise PhotoImportError(
            f"positions file {positions_csv} does not exist; give a CSV of file,x,y rows (mm)"
        )
    photos: list[Photo] = []
    rows: dict[Path, int] = {}  # resolved path -> its row
    for number, row in enumerate(csv.reader(io.StringIO(_csv_text(positions_csv), newline="")), start=1):
        fields = [field.strip() for field in row]
        if not any(fields) or (number == 1 and [f.lower() for f in fields] == CSV_HEADER):
            continue
        where = f"{positions_csv} row {number}"
        if len(fields) != 3:
            raise PhotoImportError(f"{where}: {len(fields)} fields {row}; give file,x,y (x and y in mm)")
        path = _check_inside(folder, fields[0], f"{where}: {fields[0]}")
        position = tuple(_millimetres(text, axis, where) for text, axis in zip(fields[1:], "xy", strict=True))
        if path.resolve() in rows:
            raise PhotoImportError(
                f"{where} names {fields[0]} again (row {rows[path.resolve()]}); give each photo one row"
            )
        if not path.is_file():
            raise PhotoImportError(
                f"{where}: photo {path} does not exist; fix the file name in the CSV or add the photo"
            )
        rows[path.resolve()] = number
        photos.append(Photo(path, f"{where} ({path})", (position[0], position[1])))
    if not photos:
        raise PhotoImportError(f"positions file {positions_csv} has no rows; give one file,x,y row per photo")
    return photos


def import_photos(
    folder: str | Path,
    output: str | Path,
    *,
    positions_csv: str | Path | None = None,
    channels: tuple[str, ...] | None = None,
    gray_size: tuple[int, int] = (64, 64),
    rgb_size: tuple[int, int] = (256, 256),
    tolerance_mm: float = 0.01,
    camera_height_m: float | None = None,
    max_pixels: int = MAX_PIXELS,
    mixed_sizes: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> Dataset:
    """Import the photos of ``folder`` (named by position, or placed by ``positions_csv``)
    into a new scan store at ``output``, and return it opened.

    ``channels`` is ``("gray",)`` or ``("gray", "rgb")``; None takes both for colour photos
    and gray for gray ones (decided by the first photo, y-major). Positions within
    ``tolerance_mm`` of a grid point are on it. ``camera_height_m`` (above the bed) is
    recorded for the replay's world view; None records it as unknown. Each photo may have
    at most ``max_pixels``, and all one size unless ``mixed_sizes``. An existing
    ``output`` is replaced only with ``overwrite``, and only if it is a scan store.
    Raises :class:`PhotoImportError` (or :class:`~lettuce_mj.datasets.photo_grid.PhotoGridError`)
    naming the file at fault; nothing is left at ``output`` then.
    """
    if channels is not None and (
        not channels
        or set(channels) - set(PHOTO_CHANNELS)
        or "gray" not in channels
        or len(set(channels)) != len(channels)
    ):
        raise PhotoImportError(
            f"channels {', '.join(channels) or '(none)'}: photos give gray, or gray and rgb"
        )
    if max_pixels < 1:
        raise PhotoImportError(f"--max-pixels {max_pixels}: give the most pixels a photo may have, >= 1")
    if camera_height_m is not None and not (math.isfinite(camera_height_m) and camera_height_m > 0):
        raise PhotoImportError(f"camera height {camera_height_m} m: give a height above the bed > 0 in m")
    sizes = {"gray": gray_size, "rgb": rgb_size}
    for channel, size in sizes.items():
        check_image_size(f"{channel}_size", size)
    output = Path(output)
    photos = photos_in_folder(folder) if positions_csv is None else photos_from_csv(folder, positions_csv)
    grid, photo_at = photo_grid(
        np.array([p.position_mm for p in photos]), [p.label for p in photos], tolerance_mm
    )
    ordered = [photos[i] for i in photo_at]
    _check_sizes(ordered, max_pixels, mixed_sizes)
    if channels is None:
        channels = ("gray", "rgb") if _read(ordered[0]).ndim == 3 else ("gray",)
    sizes = {c: sizes[c] for c in channels}
    metadata = _metadata(folder, positions_csv, len(photos), tolerance_mm, camera_height_m, channels)
    with exclusive_lock(output, "scan store"):
        _check_output(output, overwrite)
        staging = output.parent / f".{output.name}.importing"
        _recover(output, staging)
        try:
            _write(staging, ordered, grid, sizes, metadata, f"import {output.name}", progress)
            _move_into_place(staging, output)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
    return open_dataset(output)


def _write(
    staging: Path,
    photos: list[Photo],
    grid: Grid,
    sizes: dict[str, tuple[int, int]],
    metadata: dict,
    description: str,
    progress: bool,
) -> None:
    dataset = create_dataset(staging, grid, sizes, metadata, chunk_len_for(sizes))
    positions = grid.positions_mm()
    first = photos[0].label
    with (
        ThreadPoolExecutor(DECODE_THREADS) as pool,
        tqdm(total=len(photos), unit="img", desc=description, disable=not progress) as bar,
    ):
        for chunk in range(dataset.nchunks):
            where = dataset.chunk_slice(chunk)
            block = {
                c: np.empty((where.stop - where.start, *dataset.images[c].shape[1:]), np.uint8) for c in sizes
            }
            for offset, images in enumerate(
                pool.map(lambda p: _store_images(p, sizes, first), photos[where])
            ):
                for channel, image in images.items():
                    block[channel][offset] = image
                bar.update()
            dataset.write_chunk(chunk, positions[where], block)


def _store_images(photo: Photo, sizes: dict[str, tuple[int, int]], first: str) -> dict[str, np.ndarray]:
    """The store's channels of one photo, each at its size."""
    image = _read(photo)
    if image.ndim == 2 and "rgb" in sizes:
        raise PhotoImportError(
            f"{photo.label} is a gray photo but the store holds rgb ({first} is colour); import gray "
            "only with --channels gray, or replace it with the colour photo"
        )
    converted = {"gray": image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)}
    if "rgb" in sizes:
        converted["rgb"] = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return {c: _resized(converted[c], sizes[c]) for c in sizes}


def _check_sizes(photos: list[Photo], max_pixels: int, mixed_sizes: bool) -> None:
    """Refuse, from their headers, photos of more than ``max_pixels`` or (unless ``mixed_sizes``)
    of another size than the first."""
    first: tuple[Photo, tuple[int, int]] | None = None
    for photo in photos:
        try:
            size = photo_size(photo.path)
        except OSError as error:
            raise _unreadable(photo, error) from error
        if size is None:
            raise PhotoImportError(
                f"{photo.label} is not a readable image (no intact PNG or JPEG header: empty, truncated, "
                "corrupt or another format); replace it with an intact copy of the photo, in PNG or JPEG"
            )
        (width, height), pixels = size, size[0] * size[1]
        if pixels > max_pixels:
            raise PhotoImportError(
                f"{photo.label} is {width}x{height} pixels ({pixels:,}), more than --max-pixels "
                f"{max_pixels:,}; pass --max-pixels {pixels} to import photos that large (each then takes "
                f"{3 * pixels / 2**20:,.0f} MiB in colour while decoded, on each of {DECODE_THREADS} "
                "threads), or shrink the photos"
            )
        if first is None:
            first = photo, size
        elif size != first[1] and not mixed_sizes:
            raise PhotoImportError(
                f"{photo.label} is {width}x{height} pixels but {first[0].label} is {first[1][0]}x"
                f"{first[1][1]}: an import takes photos of one size; pass --mixed-sizes to import photos "
                "of several sizes (each is resized to the store's sizes), or leave this one out"
            )


def _read(photo: Photo) -> np.ndarray:
    """The photo decoded as 8-bit gray (H, W) or BGR (H, W, 3); alpha is dropped."""
    try:
        data = np.fromfile(photo.path, dtype=np.uint8)
    except OSError as error:
        raise _unreadable(photo, error) from error
    image = cv2.imdecode(data, cv2.IMREAD_ANYCOLOR) if data.size else None
    if image is None:
        raise PhotoImportError(
            f"{photo.label} is not a readable image (empty, truncated or corrupt); "
            "replace it with an intact copy of the photo"
        )
    return image


def _unreadable(photo: Photo, error: OSError) -> PhotoImportError:
    return PhotoImportError(f"{photo.label} cannot be read ({error.strerror}); check its permissions")


def _resized(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    if image.shape[:2] == size:
        return image
    return cv2.resize(image, (size[1], size[0]), interpolation=cv2.INTER_AREA)


def _millimetres(text: str, axis: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise PhotoImportError(f"{where}: {axis} = {text!r} is not a position in mm; fix the row")
    return value


def _check_folder(folder: str | Path) -> Path:
    folder = Path(folder)
    if not folder.is_dir():
        raise PhotoImportError(f"{folder} is not a folder; give the folder that holds the photos")
    return folder


def _check_inside(folder: Path, name: str, label: str) -> Path:
    """The path of the file ``name`` of ``folder``, refused unless it lies inside the folder, as
    written and with links followed. Decided by the names alone, before the file is opened
    or looked for: the error says nothing of what lies outside."""
    root, path = folder.resolve(), folder / name
    for resolved in (os.path.normpath(root / name), os.path.realpath(path)):  # as written, linked
        if not Path(resolved).is_relative_to(root):
            raise PhotoImportError(
                f"{label} is outside the folder {folder} (an absolute path, '..' or a link out of it): an "
                "import reads only the folder's own files; copy the photo into the folder and name it there"
            )
    return path


def _csv_text(positions_csv: Path) -> str:
    data = positions_csv.read_bytes()
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        raise PhotoImportError(
            f"positions file {positions_csv} is not UTF-8 text (byte 0x{data[error.start]:02x} on line "
            f"{line}); save it as UTF-8 (e.g. iconv -f latin1 -t utf-8 {positions_csv} > positions-utf8.csv) "
            "and give that file"
        ) from None


def _check_output(output: Path, overwrite: bool) -> None:
    """Refuse an existing output unless ``overwrite`` and it is a scan store (and nothing more)."""
    if not output.exists() or (output.is_dir() and not any(output.iterdir())):
        return
    if not output.is_dir():
        raise PhotoImportError(f"output {output} is a file; give a folder path for the scan store")
    if not overwrite:
        raise PhotoImportError(
            f"output {output} exists; pass --overwrite to replace it, or choose another path"
        )
    try:
        stored = open_scan_root(output)
    except DatasetError as error:
        raise PhotoImportError(f"refusing to overwrite {output}: it is not a scan store ({error})") from error
    own = {"zarr.json", POSITIONS, DONE, *COORDINATES, *stored.get("channels", {})}
    foreign = sorted(entry.name for entry in output.iterdir() if entry.name not in own)
    if foreign:
        raise PhotoImportError(
            f"refusing to overwrite {output}: it holds files that are not the store's "
            f"({', '.join(foreign[:5])}); move them out first"
        )


def _recover(output: Path, staging: Path) -> None:
    """Clear what a killed import left (we hold the lock): its staging folder, or a store set
    aside between the two renames of :func:`_move_into_place`."""
    shutil.rmtree(staging, ignore_errors=True)
    old = _set_aside(output)
    if old.is_dir() and not output.exists():
        old.rename(output)
    elif old.exists():
        shutil.rmtree(old)


def _move_into_place(staging: Path, output: Path) -> None:
    old = _set_aside(output)
    if output.exists():  # kept until the new store is in place
        output.rename(old)
    staging.rename(output)
    if old.exists():
        shutil.rmtree(old)


def _set_aside(output: Path) -> Path:
    return output.parent / f".{output.name}.replaced"


def _metadata(
    folder: str | Path,
    positions_csv: str | Path | None,
    count: int,
    tolerance_mm: float,
    camera_height_m: float | None,
    channels: Iterable[str],
) -> dict:
    """The store's record of the import (the grid and channels are added by the store)."""
    gray = "the gray photo" if tuple(channels) == ("gray",) else "ITU-R BT.601 luma of the colour photo"
    return {
        "layout": {"json": None, "path": None},  # real photos: no layout to rebuild
        "camera": {"name": "recorded photos", "height_m": camera_height_m, "intrinsics": {}},
        "photos": {
            "folder": str(folder),
            "positions": str(positions_csv) if positions_csv else "file names x{XXX}_y{YYY} (mm)",
            "count": count,
            "tolerance_mm": tolerance_mm,
            "resize": "OpenCV INTER_AREA to each channel's size (aspect ratio not kept)",
            "gray": f"{gray}, uint8",
        },
        "versions": _versions(),
    }


def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in ("lettuce-mj", "numpy", "zarr", "opencv-python-headless"):
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions
