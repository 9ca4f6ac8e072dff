"""The rerun entity layout of the gantry's world and camera, and how images are logged.

Names and small helpers only (no MuJoCo), shared by the simulator's recordings
(:mod:`lettuce_mj.viewing.recording`) and the agent's (``agent.recording``).
"""

from __future__ import annotations

import colorsys

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

WORLD = "world"
CAMERA = "world/camera"
IMAGE = "world/camera/image"
RGB_IMAGE = "world/camera/rgb"
SCAN_POSITIONS = "world/scan_positions"
CHANNEL_ENTITIES = {
    "gray": f"{IMAGE}/gray",
    "depth": f"{IMAGE}/depth",
    "segmentation": f"{IMAGE}/segmentation",
    "rgb": f"{RGB_IMAGE}/image",
}
CHANNEL_TITLES = {
    "gray": "camera (gray)",
    "depth": "depth",
    "segmentation": "segmentation",
    "rgb": "camera (RGB)",
}


def object_color(index: int) -> tuple[int, int, int]:
    """A distinct, deterministic colour for object ``index`` (golden-ratio hues)."""
    r, g, b = colorsys.hsv_to_rgb((index * 0.618034) % 1.0, 0.65, 0.95)
    return round(r * 255), round(g * 255), round(b * 255)


def image_archetype(channel: str, image: np.ndarray) -> rr.AsComponents:
    """The rerun archetype of one camera image of ``channel``."""
    if channel == "depth":
        return rr.DepthImage(image, meter=1.0)
    if channel == "segmentation":
        return rr.SegmentationImage(class_ids(image))
    return rr.Image(image, color_model="L" if channel == "gray" else "RGB")


def class_ids(labels: np.ndarray) -> np.ndarray:
    """Segmentation labels (-1 background, i object) as rerun class ids (0, i + 1)."""
    return (np.asarray(labels) + 1).astype(np.uint16)


def camera_view(channel: str) -> rrb.Spatial2DView:
    """A 2D view of one camera channel, inside its pinhole."""
    origin = RGB_IMAGE if channel == "rgb" else IMAGE
    return rrb.Spatial2DView(
        origin=origin, contents=f"{CHANNEL_ENTITIES[channel]}/**", name=CHANNEL_TITLES[channel]
    )
