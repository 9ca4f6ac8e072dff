"""Compile gantry scenes: the shipped X-Carve model over a bed, with labelled objects.

A :class:`Scene` is a compiled MuJoCo model plus the bookkeeping the camera needs to
turn segmentation geom ids into object ids (a plant's index in its layout, or a
marker's index). Positions given to builders are in millimetres on the bed, as the
gantry's workspace is; the compiled model is in metres.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lettuce_mj.resources import mjcf_path
from lettuce_mj.sim._gl import import_mujoco

mujoco = import_mujoco()

DEFAULT_CAMERA_HEIGHT_M = 0.4
CAMERA_NAME = "top"
MARKER_PREFIX = "marker_"
# A plain int: comparing an array with the pybind enum itself is element-by-element Python.
_GEOM_TYPE = int(mujoco.mjtObj.mjOBJ_GEOM)


@dataclass(frozen=True)
class Marker:
    """A placeholder cylinder standing on the bed (positions and sizes in mm)."""

    x_mm: float
    y_mm: float
    radius_mm: float = 30.0
    height_mm: float = 20.0
    rgba: tuple[float, float, float, float] = (0.2, 0.7, 0.2, 1.0)


PLACEHOLDER_MARKERS = (Marker(200.0, 300.0), Marker(550.0, 600.0, 40.0, 30.0, (0.8, 0.2, 0.2, 1.0)))


@dataclass
class Scene:
    """A compiled scene and the map from its geoms to labelled objects."""

    model: mujoco.MjModel
    object_names: list[str]
    object_of_geom: np.ndarray  # int32 per geom: object index, or -1 for the bed and gantry
    camera_height_m: float
    metadata: dict = field(default_factory=dict)

    def fingerprint(self) -> str:
        """A short hash of the compiled model: equal scenes render equal images."""
        binary = np.zeros(mujoco.mj_sizeModel(self.model), dtype=np.uint8)
        mujoco.mj_saveModel(self.model, None, binary)
        return hashlib.sha256(binary.tobytes()).hexdigest()[:12]

    @property
    def camera_id(self) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)

    def labels(self, segmentation: np.ndarray) -> np.ndarray:
        """Object index per pixel of a raw ``mujoco.Renderer`` segmentation image; -1 elsewhere."""
        geom_ids, object_types = segmentation[..., 0], segmentation[..., 1]
        is_geom = (object_types == _GEOM_TYPE) & (geom_ids >= 0)
        labels = np.full(geom_ids.shape, -1, dtype=np.int32)
        labels[is_geom] = self.object_of_geom[geom_ids[is_geom]]
        return labels


def z_travel_mm(model: mujoco.MjModel) -> tuple[float, float]:
    """The z carriage's travel (low, high) in mm from home (0), from its joint's range."""
    z_joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "z")
    low, high = (float(v) * 1000.0 for v in model.jnt_range[z_joint])
    return low, high


def gantry_spec(camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M) -> mujoco.MjSpec:
    """The shipped ``scene.xml`` as an editable spec, camera at ``camera_height_m`` over the bed."""
    if not np.isfinite(camera_height_m) or not 0.05 <= camera_height_m <= 0.6:
        raise ValueError(
            f"camera_height_m={camera_height_m} is outside the gantry's z travel; "
            "use a height between 0.05 and 0.6 m"
        )
    spec = mujoco.MjSpec.from_file(str(mjcf_path("scene.xml")))
    spec.body("z_plate").pos = [0.0, 0.0, camera_height_m]
    return spec


def add_marker(spec: mujoco.MjSpec, name: str, marker: Marker) -> None:
    body = spec.worldbody.add_body(name=name, pos=[marker.x_mm / 1000, marker.y_mm / 1000, 0])
    body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[marker.radius_mm / 1000, marker.height_mm / 2000, 0],
        pos=[0, 0, marker.height_mm / 2000],
        rgba=list(marker.rgba),
        contype=0,
        conaffinity=0,
    )


def compile_scene(
    spec: mujoco.MjSpec, object_bodies: Sequence[str], camera_height_m: float, metadata: dict | None = None
) -> Scene:
    """Compile ``spec``; every geom in the subtree of ``object_bodies[i]`` is labelled i."""
    model = spec.compile()
    body_object = np.full(model.nbody, -1, dtype=np.int32)
    for index, name in enumerate(object_bodies):
        body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if body_id < 0:
            raise ValueError(f"object body {name!r} is not in the compiled scene")
        body_object[body_id] = index
    # Bodies are stored parents first, so one pass propagates labels down each subtree.
    for body_id in range(1, model.nbody):
        if body_object[body_id] < 0:
            body_object[body_id] = body_object[model.body_parentid[body_id]]
    object_of_geom = body_object[model.geom_bodyid].astype(np.int32)
    return Scene(model, list(object_bodies), object_of_geom, camera_height_m, metadata or {})


def marker_scene(markers: Sequence[Marker], camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M) -> Scene:
    """The gantry over a bare bed with the given markers, labelled 0..n-1 in order."""
    spec = gantry_spec(camera_height_m)
    names = [f"{MARKER_PREFIX}{i}" for i in range(len(markers))]
    for name, marker in zip(names, markers, strict=True):
        add_marker(spec, name, marker)
    return compile_scene(spec, names, camera_height_m)


def placeholder_scene(camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M) -> Scene:
    """The gantry over a bare bed with two placeholder markers (a green and a red cylinder)."""
    return marker_scene(PLACEHOLDER_MARKERS, camera_height_m)
