"""The CAE's input images of each modality: gray as rendered, depth by one fixed mapping.

Depth (float metres along the optical axis) becomes an 8-bit image by :func:`depth_to_uint8`,
so the CAE class that encodes gray images trains on and encodes depth images too.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

DEPTH_NEAR_M = 0.25
"""Depth (m) mapped to 255: 15 cm above the bed at the default camera height (0.4 m)."""
DEPTH_FAR_M = 0.45
"""Depth (m) mapped to 0: beyond the bed at the default camera height (the bed is 64)."""


def depth_to_uint8(depth_m: np.ndarray) -> np.ndarray:
    """Depth images in metres as uint8, near bright: linear from 0 at ``DEPTH_FAR_M`` (and
    farther) to 255 at ``DEPTH_NEAR_M`` (and nearer), rounded; about 0.78 mm per level.
    Non-finite depths (NaN, inf: nothing hit) count as far (0)."""
    depth = np.asarray(depth_m, np.float64)
    depth = np.where(np.isfinite(depth), depth, DEPTH_FAR_M)
    scaled = np.clip((DEPTH_FAR_M - depth) / (DEPTH_FAR_M - DEPTH_NEAR_M), 0.0, 1.0)
    return np.round(scaled * 255.0).astype(np.uint8)


def modality_images(images: Mapping[str, np.ndarray], name: str) -> np.ndarray:
    """The CAE input of modality ``name`` from images by channel: gray as it is, depth mapped."""
    if name not in images:
        raise ValueError(
            f"modality {name!r} needs {name} images, but the images hold only {', '.join(images)}; "
            f"give images with {name}: a `lettuce-mj scan run --channels gray,{name}` store, or an "
            f".npz with a {name!r} array"
        )
    return depth_to_uint8(images[name]) if name == "depth" else images[name]
