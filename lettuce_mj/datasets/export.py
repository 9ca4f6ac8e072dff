"""Image-folder exports in the original recorded dataset's naming, and a loader for such folders.

The dataset behind the paper was one folder of JPEG files named ``x{XXX}_y{YYY}.jpeg``:
the camera position in mm, zero-padded to 3 digits. :func:`export_folder` writes a scan
that way; :func:`load_image_folder` reads any such folder (ours, or a copy of the
original) into :class:`~lettuce_mj.datasets.dataset.GridImages`, in the scan stores' y-major order.
JPEG is lossy: a round trip returns the positions exactly and the images within a few
grey levels (quality 95 by default).
"""

from __future__ import annotations

import glob
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from lettuce_mj.datasets.dataset import Dataset, open_dataset
from lettuce_mj.datasets.grid import GridImages
from lettuce_mj.files import exclusive_lock

FILENAME = re.compile(r"^x(\d{3,})_y(\d{3,})\.(jpe?g|png)$")


class ExportError(ValueError):
    """An export or image folder that cannot be written or read as asked."""


IMAGE_FORMATS = ("jpeg", "png")
"""``jpeg``: the original dataset's files (lossy); ``png``: lossless, a store's exact pixels."""

EXPORTED_CHANNELS = ("gray", "rgb", "depth")
"""What an export writes: gray or colour images, or depth as 16-bit PNGs in whole millimetres
(0 where the store holds no depth), the usual encoding of depth images."""


def image_name(x_mm: float, y_mm: float, image_format: str = "jpeg") -> str:
    """``x{XXX}_y{YYY}.jpeg`` (or ``.png``) for a position in whole mm."""
    return f"x{round(x_mm):03d}_y{round(y_mm):03d}.{image_format}"


def export_folder(
    source: Dataset | str | Path,
    output: str | Path,
    quality: int = 95,
    overwrite: bool = False,
    progress: bool = True,
    image_format: str = "jpeg",
    channel: str = "gray",
) -> Path:
    """Write every image of ``channel`` (see :data:`EXPORTED_CHANNELS`) of a finished scan to
    ``output`` as ``x{XXX}_y{YYY}.jpeg`` (or ``.png``: lossless, so that ``lettuce-mj scan
    import`` gives a gray store's pixels back; depth is PNG only).

    The folder appears complete or not at all: files go to a hidden sibling folder that is
    renamed at the end. An existing ``output`` is replaced only with ``overwrite`` and only
    if it holds nothing but such images.
    """
    dataset = source if isinstance(source, Dataset) else open_dataset(source)
    output = Path(output)
    positions = dataset.positions_mm
    if not (np.array_equal(positions, np.round(positions)) and positions.min() >= 0):
        raise ExportError(
            f"{dataset.path}: folder names need whole, non-negative mm positions; this grid has "
            f"spacing {dataset.grid.spacing_mm} mm from ({dataset.grid.low_mm}, {dataset.grid.y_low_mm}) mm"
        )
    if not 0 <= quality <= 100:
        raise ExportError(f"quality={quality}; JPEG quality is 0..100")
    if image_format not in IMAGE_FORMATS:
        raise ExportError(f"image format {image_format!r}; choose one of {', '.join(IMAGE_FORMATS)}")
    if channel not in EXPORTED_CHANNELS:
        raise ExportError(f"channel {channel!r}; choose one of {', '.join(EXPORTED_CHANNELS)}")
    if channel not in dataset.channels:
        raise ExportError(
            f"{dataset.path} holds no {channel} images (it holds {', '.join(dataset.channels)}); "
            f"rescan with --channels {','.join((*dataset.channels, channel))}"
        )
    if channel == "depth" and image_format != "png":
        raise ExportError("depth is exported as 16-bit PNG (millimetres); pass --image-format png")
    with exclusive_lock(output, "export folder"):
        if output.exists():
            _check_replaceable(output, overwrite)
        pattern = f".{glob.escape(output.name)}.partial*"
        for stale in output.parent.glob(pattern):  # a killed export's; we hold the lock
            shutil.rmtree(stale) if stale.is_dir() else stale.unlink()
        old = output.parent / f".{output.name}.replaced"
        if old.is_dir() and not output.exists():  # killed between the two renames below
            old.rename(output)
        elif old.exists():
            shutil.rmtree(old)
        return _write_folder(dataset, output, quality, progress, image_format, channel)


def _encodable(channel: str, images: np.ndarray) -> np.ndarray:
    """Images as OpenCV writes them: colour in BGR order, depth in uint16 millimetres."""
    if channel == "rgb":
        return images[..., ::-1]
    if channel == "depth":
        millimetres = np.nan_to_num(images * 1000.0, nan=0.0)
        return np.clip(np.round(millimetres), 0, np.iinfo(np.uint16).max).astype(np.uint16)
    return images


def _write_folder(
    dataset: Dataset, output: Path, quality: int, progress: bool, image_format: str, channel: str
) -> Path:
    positions = dataset.positions_mm
    staging = output.parent / f".{output.name}.partial"
    staging.mkdir(parents=True)
    try:
        with tqdm(total=len(dataset), unit="img", desc=f"export {output.name}", disable=not progress) as bar:
            for chunk in range(dataset.nchunks):
                where = dataset.chunk_slice(chunk)
                options = [cv2.IMWRITE_JPEG_QUALITY, quality] if image_format == "jpeg" else []
                images = _encodable(channel, dataset.read(channel, where))
                for (x, y), image in zip(positions[where], images, strict=True):
                    name = staging / image_name(x, y, image_format)
                    if not cv2.imwrite(str(name), image, options):
                        raise ExportError(f"writing {name} failed; check the disk")
                bar.update(where.stop - where.start)
        old = output.parent / f".{output.name}.replaced"
        if output.exists():  # set aside, not deleted, until the new folder is in place
            output.rename(old)
        staging.rename(output)
        if old.exists():
            shutil.rmtree(old)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return output


def _check_replaceable(output: Path, overwrite: bool) -> None:
    if not output.is_dir():
        raise ExportError(f"{output} is a file; give a folder path for the export")
    entries = list(output.iterdir())
    if not entries:
        return
    if not overwrite:
        raise ExportError(f"export folder {output} is not empty; pass --overwrite to replace it")
    strangers = [e.name for e in entries if not FILENAME.match(e.name)]
    if strangers:
        raise ExportError(
            f"refusing to overwrite {output}: it holds files that are not exported images "
            f"({', '.join(sorted(strangers)[:3])}); choose another folder"
        )


def load_image_folder(folder: str | Path, size: tuple[int, int] | None = None) -> GridImages:
    """Read a folder of ``x{XXX}_y{YYY}.jpeg`` images as positions (mm) and gray images.

    Colour files are converted to gray (BT.601 luma, as the camera does); ``size``
    (height, width) resizes every image (area interpolation), otherwise all must share
    one size. Files not named that way are ignored. Images are ordered y-major.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ExportError(f"{folder} is not a folder; give a folder of x{{XXX}}_y{{YYY}}.jpeg images")
    entries = []
    for path in folder.iterdir():
        match = FILENAME.match(path.name)
        if match:
            entries.append((int(match[2]), int(match[1]), path))
    if not entries:
        raise ExportError(f"{folder} holds no images named x{{XXX}}_y{{YYY}}.jpeg")
    entries.sort()
    images = []
    for _, _, path in entries:
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise ExportError(f"{path} is not a readable JPEG or PNG image")
        if size is not None and image.shape != tuple(size):
            image = cv2.resize(image, (size[1], size[0]), interpolation=cv2.INTER_AREA)
        images.append(image)
    shapes = {image.shape for image in images}
    if len(shapes) > 1:
        raise ExportError(f"{folder}: images have several sizes {sorted(shapes)}; pass size=(height, width)")
    positions = np.array([(x, y) for y, x, _ in entries], dtype=np.float64)
    if len(np.unique(positions, axis=0)) != len(positions):
        raise ExportError(f"{folder}: several files name the same position (e.g. .jpg and .jpeg)")
    return GridImages(positions, {"gray": np.stack(images)})
