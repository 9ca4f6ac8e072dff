"""Atomic writes and validated loads of the agent's files (checkpoints, metrics, summaries)."""

from __future__ import annotations

import io
import json
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lettuce_mj.files import atomic_write, exclusive_lock  # stdlib only: no MuJoCo here

__all__ = [
    "atomic_write",
    "exclusive_lock",
    "load_checkpoint",
    "load_npz",
    "save_json",
    "save_npz",
    "save_torch",
]


def save_torch(path: Path, obj: Any) -> None:
    """``obj`` serialised in memory, then written: a full disk is then an OSError naming
    ``path`` (torch writing to the file itself would report only an ``unexpected pos``)."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write(path, lambda file: file.write(buffer.getbuffer()))


def save_json(path: Path, obj: Any) -> None:
    atomic_write(path, lambda file: file.write(json.dumps(obj, indent=2).encode() + b"\n"))


def save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write(path, lambda file: file.write(buffer.getvalue()))


def load_npz(
    path: Path, remedy: str, keys: tuple[str, ...] | None = None, optional: tuple[str, ...] = ()
) -> dict[str, np.ndarray]:
    """Every array (or only ``keys``, and those of ``optional`` it holds) of an ``.npz``, read
    whole; a missing or damaged file, or a missing key, is an error naming ``path`` and ``remedy``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist; {remedy}")
    try:
        with np.load(path, allow_pickle=False) as data:
            held = data.files
            missing = [key for key in keys or () if key not in held]
            wanted = held if keys is None else [*keys, *(k for k in optional if k in held)]
            arrays = {} if missing else {key: data[key] for key in wanted}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        raise ValueError(f"{path} is damaged or not an .npz ({error}); {remedy}") from error
    if missing:
        raise ValueError(f"{path} has no array {missing[0]!r} (it holds {', '.join(held)}); {remedy}")
    return arrays


def _check_crc(path: Path) -> None:
    """A torch file is a zip archive: every member's CRC-32 must match (torch.load never checks)."""
    with zipfile.ZipFile(path) as archive:
        damaged = archive.testzip()
    if damaged is not None:
        raise zipfile.BadZipFile(f"CRC mismatch in {damaged}")


# What the project's checkpoints hold besides tensors and plain containers: numpy arrays
# (an empty one pickles its data as a call of ``bytes``).
_NUMPY_TYPES = [
    np.dtype,
    np.ndarray,
    np._core.multiarray._reconstruct,
    bytes,
    *(getattr(np.dtypes, name) for name in dir(np.dtypes) if name.endswith("DType")),
]


def load_checkpoint(
    path: Path, kind: str, remedy: str, allowed: tuple[type | tuple[type, str], ...] = ()
) -> dict:
    """Load a checkpoint written with ``{"format": kind, ...}``; ValueError naming ``path`` otherwise.

    Only tensors, numpy arrays, plain containers and the ``allowed`` classes (or pairs of a
    class and an older dotted name of it) are unpickled (``weights_only``): a file carrying
    any other object is refused, its code never run.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist; create it with {remedy}")
    try:
        _check_crc(path)
        with torch.serialization.safe_globals([*_NUMPY_TYPES, *allowed]):
            state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        if "Weights only load failed" not in str(error):
            raise ValueError(f"checkpoint {path} is corrupt ({error}); recreate it with {remedy}") from error
        raise ValueError(
            f"checkpoint {path} holds objects other than tensors and arrays; it was refused "
            f"because loading it could run code. Recreate it with {remedy}"
        ) from error
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError) as error:
        raise ValueError(
            f"checkpoint {path} is corrupt or not a torch file ({error}); recreate it with {remedy}"
        ) from error
    if not isinstance(state, dict) or state.get("format") != kind:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise ValueError(f"{path} is not a {kind} checkpoint (found {found!r}); recreate it with {remedy}")
    return state
