"""Offscreen rendering of the gantry's top-down camera: RGB, grayscale, depth, segmentation."""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import cv2
import numpy as np

from lettuce_mj.sim._gl import RenderBackendError, import_mujoco
from lettuce_mj.sim._gl_fork import release_before_fork
from lettuce_mj.sim.scene import Scene

mujoco = import_mujoco()

DEFAULT_GRAY_SIZE = (64, 64)  # (height, width), the agent's input


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the gantry camera for an image of ``height`` x ``width`` pixels."""

    height: int
    width: int
    fovy_deg: float

    @property
    def focal_px(self) -> float:
        return (self.height / 2) / math.tan(math.radians(self.fovy_deg) / 2)

    @property
    def principal_point(self) -> tuple[float, float]:
        """(cx, cy) in pixels, measured from the top-left corner of the top-left pixel."""
        return self.width / 2, self.height / 2

    def matrix(self) -> np.ndarray:
        cx, cy = self.principal_point
        return np.array([[self.focal_px, 0, cx], [0, self.focal_px, cy], [0, 0, 1]])

    def bed_to_pixel(self, point_mm: np.ndarray, camera_mm: np.ndarray, height_mm: float) -> np.ndarray:
        """Pixel (column, row) of bed points ``point_mm`` seen from a camera at ``camera_mm``.

        ``height_mm`` is the camera's height above the points. Image columns grow with
        world +x and rows with world -y.
        """
        offset = (np.asarray(point_mm, float) - np.asarray(camera_mm, float)) / height_mm
        cx, cy = self.principal_point
        return np.stack([cx + self.focal_px * offset[..., 0], cy - self.focal_px * offset[..., 1]], -1)


class CameraRenderer:
    """Renders the scene's gantry camera. One GL context per (size, mode), closed by :meth:`close`.

    The contexts are made when first rendered with and dropped before each fork of the
    process (see ``_gl_fork``), so parent and child never share one.
    """

    def __init__(self, scene: Scene) -> None:
        self._scene = scene
        self._renderers: dict[tuple[int, int, str], mujoco.Renderer] = {}
        self._finalizer = weakref.finalize(self, _close_all, self._renderers)
        release_before_fork(self)

    def release_contexts(self) -> None:
        """Close the GL contexts; the next render makes new ones."""
        _close_all(self._renderers)

    def intrinsics(self, height: int, width: int) -> CameraIntrinsics:
        fovy = float(self._scene.model.cam_fovy[self._scene.camera_id])
        return CameraIntrinsics(height, width, fovy)

    def _renderer(self, height: int, width: int, mode: str) -> mujoco.Renderer:
        if not self._finalizer.alive:
            raise RuntimeError(
                "the camera was closed (Gantry.close or the end of its with block); open a new one"
            )
        key = (height, width, mode)
        renderer = self._renderers.get(key)
        if renderer is None:
            model = self._scene.model
            max_w, max_h = model.vis.global_.offwidth, model.vis.global_.offheight
            if not (0 < height <= max_h and 0 < width <= max_w):
                raise ValueError(
                    f"image size {height}x{width} is outside the offscreen buffer "
                    f"({max_h}x{max_w}); request a smaller size or raise "
                    "<visual><global offwidth/offheight> in the scene"
                )
            try:
                renderer = mujoco.Renderer(model, height, width)
            except Exception as error:  # GL context creation fails with several error types
                raise RenderBackendError(
                    f"creating an offscreen GL context failed: {error}. Check that the "
                    "packages for MUJOCO_GL are installed (EGL: libegl1 libopengl0 "
                    "libgl1-mesa-dri; OSMesa: libosmesa6)."
                ) from error
            if mode == "depth":
                renderer.enable_depth_rendering()
            elif mode == "segmentation":
                renderer.enable_segmentation_rendering()
            self._renderers[key] = renderer
        return renderer

    def _render(self, data: mujoco.MjData, height: int, width: int, mode: str) -> np.ndarray:
        renderer = self._renderer(height, width, mode)
        renderer.update_scene(data, camera=self._scene.camera_id)
        return renderer.render()

    def rgb(self, data: mujoco.MjData, height: int = 256, width: int = 256) -> np.ndarray:
        """(height, width, 3) uint8."""
        return self._render(data, height, width, "rgb")

    def gray(self, data: mujoco.MjData, height: int = 64, width: int = 64) -> np.ndarray:
        """(height, width) uint8 luma (ITU-R BT.601 weights)."""
        return cv2.cvtColor(self._render(data, height, width, "rgb"), cv2.COLOR_RGB2GRAY)

    def depth(self, data: mujoco.MjData, height: int = 64, width: int = 64) -> np.ndarray:
        """(height, width) float32 distance along the optical axis, in metres."""
        return self._render(data, height, width, "depth")

    def segmentation(self, data: mujoco.MjData, height: int = 64, width: int = 64) -> np.ndarray:
        """(height, width) int32 object index per pixel; -1 for the bed, gantry and sky."""
        return self._scene.labels(self._render(data, height, width, "segmentation"))

    def close(self) -> None:
        self._finalizer()

    def __enter__(self) -> CameraRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _close_all(renderers: dict) -> None:
    for renderer in renderers.values():
        renderer.close()
    renderers.clear()
