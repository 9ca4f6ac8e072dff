"""Scanned datasets: camera images on a regular grid of gantry positions, in a Zarr v3 store.

A store holds one array per channel (``gray``, ``rgb``, ``depth``, ``segmentation``), the
grid position of every image (``positions_mm``) and a completion marker per chunk
(``done``). All arrays share one chunk length along their first axis, so chunk ``k`` of
every array covers the same positions; a chunk counts only once its marker is written,
after its data, which is what lets an interrupted scan resume. Zarr writes each chunk file
to a temporary name and renames it, so a killed writer never leaves a half-written chunk.

Positions run y-major: index ``iy * nx + ix`` is the point ``(x[ix], y[iy])`` in mm. The
grid metadata gives the extent on x (``extent_mm``) and on y (``y_extent_mm``); a store
without ``y_extent_mm`` (written before grids could be rectangular) is square, so the
format version stays 1.
The root group's ``lettuce_mj_scan`` attribute holds the metadata (grid, layout,
camera intrinsics, render settings, versions, format version).

A scan of a bed with distractors (parts redrawn before every sample) also records
``distractors`` in the metadata (their regions, the variant count K and seed), a
``sees_distractor`` array (whether each position's view meets one) and, for K > 1, one
``<channel>_variants`` array per channel: (positions, K - 1, ...) holding variants 1..K-1 of
the positions that see a distractor (fill values elsewhere; the channel's own array holds
variant 0). Stores without distractors are exactly those of earlier releases.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zarr
import zarr.errors

from lettuce_mj.datasets.grid import Grid, GridImages

FORMAT_NAME = "lettuce-mj-scan"
FORMAT_VERSION = 1
METADATA_KEY = "lettuce_mj_scan"
POSITIONS = "positions_mm"
DONE = "done"
COORDINATES = ("x", "y", "row", "rgb_row")  # arrays that only give xarray its coordinates
SEES_DISTRACTOR = "sees_distractor"
VARIANTS_SUFFIX = "_variants"
CHUNK_BYTES = 8 * 2**20  # target size of the largest channel's raw chunk
MAX_CHUNK_LEN = 256

# channel -> (dtype, trailing shape after (height, width), fill value)
CHANNEL_FORMATS: dict[str, tuple[str, tuple[int, ...], int | float]] = {
    "gray": ("uint8", (), 0),
    "rgb": ("uint8", (3,), 0),
    "depth": ("float32", (), float("nan")),
    "segmentation": ("int32", (), -1),
}

# What xarray shows for each array (CF-style ``units``, ``long_name``; ``coordinates`` makes
# x and y coordinates of the position dimension).
ARRAY_ATTRIBUTES: dict[str, dict[str, str]] = {
    POSITIONS: {"units": "mm", "long_name": "camera position (x, y) on the bed", "coordinates": "y x"},
    "x": {"units": "mm", "long_name": "camera x position"},
    "row": {"units": "px", "long_name": "image row, 0 at the top, negative downward (plots upright)"},
    "rgb_row": {"units": "px", "long_name": "RGB image row, 0 at the top, negative downward (plots upright)"},
    "y": {"units": "mm", "long_name": "camera y position"},
    "gray": {
        "units": "1",
        "long_name": "gray level (ITU-R BT.601 luma of the RGB render)",
        "coordinates": "y x",
    },
    "rgb": {"units": "1", "long_name": "RGB render", "coordinates": "y x"},
    "depth": {"units": "m", "long_name": "distance along the optical axis", "coordinates": "y x"},
    "segmentation": {
        "units": "1",
        "long_name": "layout plant index, -1 for bed, gantry and sky",
        "coordinates": "y x",
    },
    DONE: {"long_name": "chunk completely written (1) or not (0)"},
    SEES_DISTRACTOR: {
        "long_name": "the view meets a distractor (1): its variants are stored",
        "coordinates": "y x",
    },
}


def variants_name(channel: str) -> str:
    """The array holding variants 1..K-1 of ``channel``'s images."""
    return channel + VARIANTS_SUFFIX


class DatasetError(ValueError):
    """A store that is not a readable, complete lettuce-mj scan."""


def chunk_len_for(channels: dict[str, tuple[int, int]]) -> int:
    """Positions per chunk so that the largest channel's raw chunk is about ``CHUNK_BYTES``."""
    largest = max(image_nbytes(name, size) for name, size in channels.items())
    return max(1, min(MAX_CHUNK_LEN, CHUNK_BYTES // largest))


def image_nbytes(channel: str, size: tuple[int, int]) -> int:
    dtype, trailing, _ = CHANNEL_FORMATS[channel]
    return int(np.dtype(dtype).itemsize * size[0] * size[1] * math.prod(trailing))


class Dataset:
    """A scan store opened by :func:`open_dataset` or :func:`create_dataset`.

    ``positions_mm`` is read into memory (16 bytes a position); ``images[channel]`` are
    lazy Zarr arrays, read a slice at a time.
    """

    def __init__(self, path: Path, group: zarr.Group, writable: bool) -> None:
        self.path = path
        self.metadata: dict = dict(group.attrs[METADATA_KEY])
        self.grid = Grid.from_json(self.metadata["grid"])
        self.chunk_len: int = self.metadata["chunk_len"]
        self.channels: tuple[str, ...] = tuple(self.metadata["channels"])
        distractors = self.metadata.get("distractors")
        self.variant_count: int = int(distractors["variants"]) if distractors else 1
        """K: renders of each position whose view meets a distractor (1: one render per position)."""
        variant_arrays = tuple(variants_name(c) for c in self.channels) if self.variant_count > 1 else ()
        names = (
            POSITIONS,
            DONE,
            *self.channels,
            *variant_arrays,
            *((SEES_DISTRACTOR,) if distractors else ()),
        )
        # Zarr skips writing a chunk that holds only the fill value (a segmentation chunk of
        # bare soil) unless told otherwise at open time; every done chunk must have its file.
        with zarr.config.set({"array.write_empty_chunks": True}):
            self._arrays = {name: _open_array(path, name, writable) for name in names}
        self.images: dict[str, zarr.Array] = {name: self._arrays[name] for name in self.channels}
        self._chunked = (POSITIONS, *self.channels, *variant_arrays)  # one file per chunk each
        self._check_shapes()
        self.positions_mm: np.ndarray = _read(self._arrays[POSITIONS], slice(None), path, POSITIONS)

    def _check_shapes(self) -> None:
        count = len(self.grid)
        expected = {POSITIONS: ((count, 2), "float64"), DONE: ((self.nchunks,), "uint8")}
        for name, info in self.metadata["channels"].items():
            dtype, trailing, _ = CHANNEL_FORMATS[name]
            expected[name] = ((count, *info["size"], *trailing), dtype)
            if self.variant_count > 1:
                shape = (count, self.variant_count - 1, *info["size"], *trailing)
                expected[variants_name(name)] = (shape, dtype)
        if SEES_DISTRACTOR in self._arrays:
            expected[SEES_DISTRACTOR] = ((count,), "uint8")
        for name, (shape, dtype) in expected.items():
            array = self._arrays[name]
            if array.shape != shape or str(array.dtype) != dtype:
                raise DatasetError(
                    f"{self.path}: array {name!r} has shape {array.shape} {array.dtype}, expected "
                    f"{shape} {dtype} from the grid metadata; the store is damaged: rescan it"
                )

    def __len__(self) -> int:
        return len(self.grid)

    @property
    def gray(self) -> zarr.Array:
        return self.images["gray"]

    @property
    def nchunks(self) -> int:
        return -(-len(self.grid) // self.chunk_len)

    def chunk_slice(self, chunk: int) -> slice:
        return slice(chunk * self.chunk_len, min((chunk + 1) * self.chunk_len, len(self.grid)))

    def done_chunks(self) -> np.ndarray:
        """(nchunks,) bool: which chunks are completely written."""
        return _read(self._arrays[DONE], slice(None), self.path, DONE).astype(bool)

    @property
    def complete(self) -> bool:
        return bool(self.done_chunks().all())

    def missing_chunk_files(self) -> dict[int, list[str]]:
        """Chunks marked done whose file is missing in some array -> the names of those arrays."""
        missing: dict[int, list[str]] = {}
        for chunk in np.flatnonzero(self.done_chunks()):
            for name in self._chunked:
                array = self._arrays[name]
                key = array.metadata.encode_chunk_key((int(chunk),) + (0,) * (array.ndim - 1))
                if not (self.path / name / key).is_file():
                    missing.setdefault(int(chunk), []).append(name)
        return missing

    def mark_not_done(self, chunks: list[int]) -> None:
        """Clear the completion markers of ``chunks`` so that a resumed scan renders them again."""
        for chunk in chunks:
            self._arrays[DONE][chunk] = 0

    def write_chunk(self, chunk: int, positions_mm: np.ndarray, images: dict[str, np.ndarray]) -> None:
        """Store one chunk's positions and images, then its completion marker."""
        where = self.chunk_slice(chunk)
        self._arrays[POSITIONS][where] = positions_mm
        for name in self._chunked[1:]:
            self._arrays[name][where] = images[name]
        self._arrays[DONE][chunk] = 1

    def read(self, channel: str, where: slice | np.ndarray) -> np.ndarray:
        """Images of ``channel`` at a slice or at sorted unique indices, as a NumPy array."""
        array = self.images[channel]
        if isinstance(where, slice):
            return _read(array, where, self.path, channel)
        return _read(array, (np.asarray(where),), self.path, channel, orthogonal=True)

    def load(self, channels: tuple[str, ...] = ("gray",)) -> GridImages:
        """Read ``channels`` whole into memory."""
        missing = set(channels) - set(self.channels)
        if missing:
            raise DatasetError(
                f"{self.path} has no {', '.join(sorted(missing))} images (it holds "
                f"{', '.join(self.channels)}); rescan with those channels"
            )
        return GridImages(self.positions_mm.copy(), {c: self.read(c, slice(None)) for c in channels})

    def sees_distractor(self) -> np.ndarray:
        """(N,) bool: which positions' views meet a distractor (all False without distractors)."""
        if SEES_DISTRACTOR not in self._arrays:
            return np.zeros(len(self), dtype=bool)
        return _read(self._arrays[SEES_DISTRACTOR], slice(None), self.path, SEES_DISTRACTOR).astype(bool)

    def load_variants(
        self, channels: tuple[str, ...] = ("gray",)
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The positions that see a distractor (sorted indices) and variants 1..K-1 of their
        ``channels``: ``{channel: (M, K - 1, ...)}`` (empty arrays when K is 1)."""
        rows = np.flatnonzero(self.sees_distractor())
        if self.variant_count == 1:
            return rows, {
                c: np.zeros((len(rows), 0, *self.images[c].shape[1:]), self.images[c].dtype) for c in channels
            }
        return rows, {
            c: _read(self._arrays[variants_name(c)], (rows,), self.path, variants_name(c), True)
            for c in channels
        }

    def layout_json(self) -> str | None:
        """The scanned layout as JSON text (None for a scene not built from a layout)."""
        layout = self.metadata["layout"]["json"]
        return None if layout is None else json.dumps(layout, indent=2)


def _open_array(path: Path, name: str, writable: bool) -> zarr.Array:
    try:
        return zarr.open_array(str(path), path=name, mode="r+" if writable else "r")
    except (
        FileNotFoundError,
        KeyError,
        zarr.errors.ArrayNotFoundError,
        zarr.errors.NodeTypeValidationError,
    ) as e:
        raise DatasetError(
            f"{path}: the {name!r} array is missing ({e}); the store is incomplete: rescan it"
        ) from e
    except (ValueError, TypeError, json.JSONDecodeError) as error:
        raise DatasetError(
            f"{path}: the {name!r} array's metadata is unreadable ({error}); rescan it"
        ) from error


def _read(
    array: zarr.Array, where: slice | tuple, path: Path, name: str, orthogonal: bool = False
) -> np.ndarray:
    try:
        return np.asarray(array.get_orthogonal_selection(where) if orthogonal else array[where])
    except Exception as error:  # codecs raise many types for a damaged chunk
        raise DatasetError(
            f"{path}: reading array {name!r} failed ({type(error).__name__}: {error}); "
            "a chunk file is damaged: run `lettuce-mj scan verify` and rescan with --resume after deleting it"
        ) from error


def _open_group(path: Path, mode: str) -> zarr.Group:
    if not path.is_dir():
        raise DatasetError(f"{path} is not a directory; give the path of a scan store (a .zarr folder)")
    try:
        group = zarr.open_group(str(path), mode=mode, zarr_format=3)
    except (FileNotFoundError, zarr.errors.GroupNotFoundError, zarr.errors.NodeTypeValidationError) as error:
        raise DatasetError(
            f"{path} is not a Zarr v3 store ({error}); give the path of a scan store"
        ) from error
    except (ValueError, TypeError, json.JSONDecodeError) as error:
        raise DatasetError(f"{path}: the store's zarr.json is unreadable ({error}); rescan it") from error
    metadata = group.attrs.get(METADATA_KEY)
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT_NAME:
        raise DatasetError(f"{path} is a Zarr store but not a lettuce-mj scan (no {METADATA_KEY!r} metadata)")
    version = metadata.get("format_version")
    if version != FORMAT_VERSION:
        raise DatasetError(
            f"{path} has scan format version {version}; this lettuce-mj reads version {FORMAT_VERSION}. "
            "Rescan the layout recorded in its metadata, or open it with the lettuce-mj that wrote it"
        )
    return group


def open_scan_root(path: str | Path) -> dict:
    """The metadata of the scan store at ``path``, checking only its root (not its arrays)."""
    return dict(_open_group(Path(path), "r").attrs[METADATA_KEY])


def open_dataset(path: str | Path, require_complete: bool = True, writable: bool = False) -> Dataset:
    """Open a scan store, checking its format, arrays and (by default) that the scan finished.

    Raises :class:`DatasetError` naming the problem: not a store, wrong format version,
    a missing or misshapen array, an unreadable positions chunk, an unfinished scan, or
    (for a finished one) missing chunk files or positions off the grid.
    """
    path = Path(path)
    dataset = Dataset(path, _open_group(path, "r+" if writable else "r"), writable)
    if require_complete:
        done = dataset.done_chunks()
        if not done.all():
            raise DatasetError(
                f"{path} is an unfinished scan ({int(done.sum())} of {len(done)} "
                f"chunk{'s' if len(done) != 1 else ''} done); "
                "finish it with `lettuce-mj scan run --resume`"
            )
        missing = dataset.missing_chunk_files()
        if missing:
            chunk, names = next(iter(missing.items()))
            raise DatasetError(
                f"{path}: {len(missing)} chunk(s) marked done have no file (chunk {chunk} of "
                f"{', '.join(repr(n) for n in names)}): the store was truncated; "
                "`lettuce-mj scan run --resume` renders them again"
            )
        if not np.array_equal(dataset.positions_mm, dataset.grid.positions_mm()):
            raise DatasetError(
                f"{path}: the stored positions differ from the grid in the metadata; rescan it"
            )
    return dataset


def store_attributes(
    grid: Grid, channels: dict[str, tuple[int, int]], metadata: dict, chunk_len: int
) -> dict:
    """The root's ``lettuce_mj_scan`` attribute for a store of this grid, channels and metadata."""
    attrs = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "grid": grid.to_json(),
        "count": len(grid),
        "chunk_len": chunk_len,
        "channels": {
            name: {"size": list(size), "dtype": CHANNEL_FORMATS[name][0]} for name, size in channels.items()
        },
        **metadata,
    }
    return json.loads(json.dumps(attrs))


def create_dataset(
    path: Path,
    grid: Grid,
    channels: dict[str, tuple[int, int]],
    metadata: dict,
    chunk_len: int,
    sees_distractor: np.ndarray | None = None,
) -> Dataset:
    """Create an empty scan store at ``path`` (which must not hold one) and return it writable.

    ``channels`` maps a channel name to its (height, width); ``metadata`` is stored under
    the root's ``lettuce_mj_scan`` attribute along with the grid and format version. With
    ``metadata["distractors"]``, ``sees_distractor`` (per position) is stored and, for
    ``variants`` K > 1, the arrays of variants 1..K-1 are made.
    """
    count, nchunks = len(grid), -(-len(grid) // chunk_len)
    attrs = store_attributes(grid, channels, metadata, chunk_len)
    group = zarr.open_group(str(path), mode="w-", zarr_format=3, attributes={METADATA_KEY: attrs})
    compressor = zarr.codecs.ZstdCodec(level=3, checksum=True)
    group.create_array(
        POSITIONS,
        shape=(count, 2),
        chunks=(chunk_len, 2),
        dtype="float64",
        fill_value=float("nan"),
        compressors=compressor,
        dimension_names=("position", "axis"),
        attributes=ARRAY_ATTRIBUTES[POSITIONS],
    )
    for axis, values in zip(("x", "y"), grid.positions_mm().T, strict=True):  # coordinates for xarray
        coordinate = group.create_array(
            axis,
            shape=(count,),
            chunks=(count,),
            dtype="float64",
            compressors=compressor,
            dimension_names=("position",),
            attributes=ARRAY_ATTRIBUTES[axis],
        )
        coordinate[:] = values
    group.create_array(
        DONE,
        shape=(nchunks,),
        chunks=(1,),
        dtype="uint8",
        fill_value=0,
        compressors=None,
        dimension_names=("chunk",),
        attributes=ARRAY_ATTRIBUTES[DONE],
    )
    if "distractors" in metadata:
        sees = group.create_array(
            SEES_DISTRACTOR,
            shape=(count,),
            chunks=(count,),
            dtype="uint8",
            compressors=compressor,
            dimension_names=("position",),
            attributes=ARRAY_ATTRIBUTES[SEES_DISTRACTOR],
        )
        sees[:] = np.asarray(sees_distractor, dtype=np.uint8)
    extra = metadata["distractors"]["variants"] - 1 if "distractors" in metadata else 0
    rows: dict[str, int] = {}
    for name, (height, width) in channels.items():
        dtype, trailing, fill = CHANNEL_FORMATS[name]
        # RGB has its own image size, so its own row and column dimensions for xarray
        dims = ("position", "rgb_row", "rgb_column", "channel") if trailing else ("position", "row", "column")
        rows[dims[1]] = height
        arrays = {name: ()} | ({variants_name(name): (extra,)} if extra else {})
        for array, variants in arrays.items():
            long_name = ARRAY_ATTRIBUTES[name]["long_name"] + (", variants 1..K-1" if variants else "")
            group.create_array(
                array,
                shape=(count, *variants, height, width, *trailing),
                chunks=(chunk_len, *variants, height, width, *trailing),
                dtype=dtype,
                fill_value=fill,
                compressors=compressor,
                dimension_names=(dims[0], *(("variant",) if variants else ()), *dims[1:]),
                attributes=ARRAY_ATTRIBUTES[name] | {"long_name": long_name},
            )
    for dim, height in rows.items():  # decreasing, so that xarray plots row 0 at the top
        coordinate = group.create_array(
            dim, shape=(height,), dtype="float64", dimension_names=(dim,), attributes=ARRAY_ATTRIBUTES[dim]
        )
        coordinate[:] = -np.arange(height, dtype=np.float64)
    with warnings.catch_warnings():  # "not part of the Zarr 3 spec": xarray and zarr-python read it
        warnings.simplefilter("ignore", zarr.errors.ZarrUserWarning)
        zarr.consolidate_metadata(str(path))  # the metadata is final: xarray opens it without a warning
    return Dataset(path, group, writable=True)


@dataclass(frozen=True)
class VerifyReport:
    positions: int
    chunks: int
    channels: tuple[str, ...]

    def __str__(self) -> str:
        chunks = f"{self.chunks} chunk" + ("s" if self.chunks != 1 else "")
        return f"{self.positions} positions in {chunks}, channels {', '.join(self.channels)}: OK"


def verify_dataset(path: str | Path) -> VerifyReport:
    """Check a finished scan end to end: :func:`open_dataset`'s checks, then decode every chunk.

    Reads one chunk at a time, so it runs in bounded memory. Raises :class:`DatasetError`.
    """
    dataset = open_dataset(path, require_complete=True)
    for chunk in range(dataset.nchunks):
        where = dataset.chunk_slice(chunk)
        for name in dataset.channels:
            block = dataset.read(name, where)
            if dataset.variant_count > 1:
                variants = _read(
                    dataset._arrays[variants_name(name)], where, dataset.path, variants_name(name)
                )
                block = np.concatenate([block, variants.reshape(-1, *block.shape[1:])])
            if name == "depth" and not np.isfinite(block).all():
                raise DatasetError(
                    f"{dataset.path}: chunk {chunk} of 'depth' holds non-finite values; rescan it"
                )
    return VerifyReport(len(dataset), dataset.nchunks, dataset.channels)
