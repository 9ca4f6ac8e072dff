"""Locate the files shipped with the project (MJCF models, assets).

An installed wheel carries them inside the package (``lettuce_mj/mjcf``,
``lettuce_mj/assets``); a source checkout keeps them at the repository root.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def _shipped_dir(name: str) -> Path:
    for candidate in (_PACKAGE_DIR / name, _PACKAGE_DIR.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"lettuce_mj cannot find its {name}/ folder next to {_PACKAGE_DIR}; "
        "reinstall the package (pip install lettuce-mj) or run from a full checkout."
    )


def mjcf_path(filename: str = "scene.xml") -> Path:
    """Path of a shipped MJCF file, e.g. ``scene.xml`` or ``xcarve.xml``."""
    path = _shipped_dir("mjcf") / filename
    if not path.is_file():
        raise FileNotFoundError(f"no MJCF file {filename!r} in {path.parent}")
    return path


def asset_path(filename: str) -> Path:
    """Path of a shipped asset (textures, the default bed layout)."""
    path = _shipped_dir("assets") / filename
    if not path.is_file():
        raise FileNotFoundError(f"no asset {filename!r} in {path.parent}")
    return path
