"""Log a gantry scene and its camera samples to rerun.

The world is right-handed, z up, in metres, as in MuJoCo. Entities:

- ``world/bed``, ``world/plants/<object>``, ``world/gantry/<body>``: one entity per body
  with its geoms as children, taken from the compiled model itself (mesh vertices, faces,
  texture coordinates and textures; boxes, cylinders, spheres, capsules, planes), so plants
  have the vertex counts MuJoCo renders. Static, logged once; the bodies that the gantry's
  joints move get a Transform3D per camera sample.
- ``world/camera``: the camera pose; ``world/camera/image`` is a pinhole of the grayscale
  size with ``gray``, ``depth`` (``rr.DepthImage``, metres) and ``segmentation`` (class
  ``i + 1`` is object ``i``, 0 the background) under it; ``world/camera/rgb`` is a pinhole
  of the RGB size with ``image`` under it.

Timelines: live runs use ``iteration`` (sequence) and ``sim_time`` (simulated seconds);
callers pass whatever :class:`rr.TimeColumn` they need to the ``send_*`` methods.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from lettuce_mj.beds.bed import build_scene
from lettuce_mj.beds.layout import layout_from_dict
from lettuce_mj.datasets.dataset import Dataset
from lettuce_mj.sim._gl import import_mujoco
from lettuce_mj.sim.camera import CameraIntrinsics
from lettuce_mj.sim.gantry import Gantry
from lettuce_mj.sim.sampling import CHANNELS, GantryConfig, MoveSamples
from lettuce_mj.sim.scene import DEFAULT_CAMERA_HEIGHT_M, Scene, marker_scene
from lettuce_mj.viewing.rerun_entities import (
    CAMERA,
    CHANNEL_ENTITIES,
    IMAGE,
    RGB_IMAGE,
    SCAN_POSITIONS,
    WORLD,
    camera_view,
    class_ids,
    image_archetype,
    object_color,
)

mujoco = import_mujoco()

VISIBLE_GEOM_GROUPS = 3  # MuJoCo's default visualiser shows geom groups 0, 1 and 2
MAX_PLANE_TEXTURE_PX = 1024
_DEFAULT_GEOM_RGBA = (0.5, 0.5, 0.5, 1.0)
_GEOM = mujoco.mjtGeom
_TEXROLE_RGB = int(mujoco.mjtTextureRole.mjTEXROLE_RGB)


def _quat_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    return np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]


def _transform(translation: np.ndarray, quat_wxyz: np.ndarray) -> rr.Transform3D:
    return rr.Transform3D(translation=translation, quaternion=_quat_xyzw(quat_wxyz))


class SceneLogger:
    """Logs one :class:`Scene` into ``recording``: statics once, then poses and images over time."""

    def __init__(
        self,
        recording: rr.RecordingStream,
        scene: Scene,
        gray_size: tuple[int, int] = (64, 64),
        rgb_size: tuple[int, int] | None = None,
    ) -> None:
        self.recording = recording
        self.scene = scene
        self.gray_size = gray_size
        self.rgb_size = rgb_size
        model = scene.model
        self._data = mujoco.MjData(model)
        joint = mujoco.mjtObj.mjOBJ_JOINT
        self._qpos = [model.jnt_qposadr[mujoco.mj_name2id(model, joint, name)] for name in "xy"]
        self._moving = [b for b in range(1, model.nbody) if model.body_weldid[b] != 0]
        self._set_position(np.zeros(2))

    def body_path(self, body: int) -> str:
        """Entity path of a body: the bed (world body), a plant/object, or a gantry part."""
        if body == 0:
            return f"{WORLD}/bed"
        scene = self.scene
        obj = next((int(scene.object_of_geom[g]) for g in self._geoms_of(body)), -1)
        name = self.scene.model.body(body).name or f"body_{body}"
        if obj >= 0 or name in scene.object_names:
            return f"{WORLD}/plants/{name}"
        return f"{WORLD}/gantry/{name}"

    def _geoms_of(self, body: int) -> range:
        model = self.scene.model
        start = model.body_geomadr[body]
        return range(start, start + model.body_geomnum[body]) if start >= 0 else range(0)

    def log_static(self) -> None:
        """World axes, annotation context, every visible geom, and the camera pinholes."""
        rec, model = self.recording, self.scene.model
        rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(WORLD, self.annotation_context(), static=True)
        for body in range(model.nbody):
            path = self.body_path(body)
            if body not in self._moving:
                rec.log(path, _transform(self._data.xpos[body], self._data.xquat[body]), static=True)
            for geom in self._geoms_of(body):
                if model.geom_group[geom] >= VISIBLE_GEOM_GROUPS or model.geom_rgba[geom][3] == 0:
                    continue
                shape = self._geom_archetype(geom)
                if shape is None:
                    continue
                geom_path = f"{path}/{model.geom(geom).name or f'geom_{geom}'}"
                rec.log(geom_path, _transform(model.geom_pos[geom], model.geom_quat[geom]), static=True)
                rec.log(geom_path, shape, static=True)
        distance = 0.5 * self.scene.camera_height_m
        rec.log(IMAGE, self._pinhole(*self.gray_size, distance), static=True)
        if self.rgb_size is not None:
            rec.log(RGB_IMAGE, self._pinhole(*self.rgb_size, distance * 0.98), static=True)

    def annotation_context(self) -> rr.AnnotationContext:
        """Segmentation classes: 0 background, ``i + 1`` object ``i`` by name (and species, for plants)."""
        plants = self.scene.metadata.get("plants", [])
        classes = [rr.AnnotationInfo(id=0, label="background", color=(0, 0, 0))]
        for i, name in enumerate(self.scene.object_names):
            label = f"{name} ({plants[i]['species']})" if i < len(plants) else name
            classes.append(rr.AnnotationInfo(id=i + 1, label=label, color=object_color(i)))
        return rr.AnnotationContext(classes)

    def _pinhole(self, height: int, width: int, distance: float) -> rr.Pinhole:
        fovy = float(self.scene.model.cam_fovy[self.scene.camera_id])
        intrinsics = CameraIntrinsics(height, width, fovy)
        return rr.Pinhole(
            focal_length=intrinsics.focal_px,
            principal_point=intrinsics.principal_point,
            width=width,
            height=height,
            camera_xyz=rr.ViewCoordinates.RUB,  # MuJoCo cameras: x right, y up, looking along -z
            image_plane_distance=distance,
        )

    def _rgba(self, geom: int) -> np.ndarray:
        model = self.scene.model
        rgba, material = model.geom_rgba[geom], model.geom_matid[geom]
        if material >= 0 and np.allclose(rgba, _DEFAULT_GEOM_RGBA):
            rgba = model.mat_rgba[material]
        return np.round(np.asarray(rgba) * 255).astype(np.uint8)

    def _texture(self, geom: int) -> np.ndarray | None:
        """The geom's material RGB texture as (height, width, channels) uint8, if it has a 2D one."""
        model = self.scene.model
        material = model.geom_matid[geom]
        texture = model.mat_texid[material, _TEXROLE_RGB] if material >= 0 else -1
        if texture < 0 or model.tex_type[texture] != mujoco.mjtTexture.mjTEXTURE_2D:
            return None
        height, width = model.tex_height[texture], model.tex_width[texture]
        channels, start = model.tex_nchannel[texture], model.tex_adr[texture]
        return model.tex_data[start : start + height * width * channels].reshape(height, width, channels)

    def _geom_archetype(self, geom: int) -> rr.AsComponents | None:
        model = self.scene.model
        kind, size, rgba = model.geom_type[geom], model.geom_size[geom], self._rgba(geom)
        if kind == _GEOM.mjGEOM_MESH:
            return self._mesh(geom, rgba)
        if kind == _GEOM.mjGEOM_PLANE:
            return self._plane(geom, rgba)
        if kind == _GEOM.mjGEOM_BOX:
            return rr.Boxes3D(half_sizes=[size], colors=[rgba], fill_mode="solid")
        if kind == _GEOM.mjGEOM_CYLINDER:
            return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[rgba], fill_mode="solid")
        if kind == _GEOM.mjGEOM_CAPSULE:
            return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], colors=[rgba], fill_mode="solid")
        if kind == _GEOM.mjGEOM_SPHERE:
            return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[rgba], fill_mode="solid")
        if kind == _GEOM.mjGEOM_ELLIPSOID:
            return rr.Ellipsoids3D(half_sizes=[size], colors=[rgba], fill_mode="solid")
        return None  # height fields and SDFs are not part of gantry scenes

    def _mesh(self, geom: int, rgba: np.ndarray) -> rr.Mesh3D:
        model = self.scene.model
        mesh = model.geom_dataid[geom]
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        faces = model.mesh_face[f0 : f0 + nf]
        texture = self._texture(geom)
        if texture is None or model.mesh_texcoordnum[mesh] == 0:
            return rr.Mesh3D(
                vertex_positions=model.mesh_vert[v0 : v0 + nv],
                triangle_indices=faces,
                vertex_colors=np.tile(rgba, (nv, 1)),
            )
        # MuJoCo indexes texture coordinates per face corner; rerun wants one per vertex.
        # Taking each vertex's coordinate from the corners that use it keeps the vertex count
        # (exact for meshes whose face and texcoord indices coincide, as generated plants do).
        t0 = model.mesh_texcoordadr[mesh]
        texcoords = np.zeros((nv, 2), np.float32)
        texcoords[faces.ravel()] = model.mesh_texcoord[t0 + model.mesh_facetexcoord[f0 : f0 + nf].ravel()]
        return rr.Mesh3D(
            vertex_positions=model.mesh_vert[v0 : v0 + nv],
            triangle_indices=faces,
            vertex_texcoords=texcoords,
            albedo_texture=texture,
        )

    def _plane(self, geom: int, rgba: np.ndarray) -> rr.Mesh3D:
        model = self.scene.model
        hx, hy = model.geom_size[geom][:2]
        corners = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], np.float32)
        quad = dict(vertex_positions=corners, triangle_indices=[[0, 1, 2], [0, 2, 3]])
        texture = self._texture(geom)
        if texture is None:
            return rr.Mesh3D(**quad, vertex_colors=np.tile(rgba, (4, 1)))
        repeat = model.mat_texrepeat[model.geom_matid[geom]]
        return rr.Mesh3D(
            **quad, vertex_texcoords=[[0, 1], [1, 1], [1, 0], [0, 0]], albedo_texture=_tiled(texture, repeat)
        )

    def _set_position(self, position_mm: np.ndarray) -> None:
        self._data.qpos[self._qpos] = np.asarray(position_mm) / 1000.0
        mujoco.mj_kinematics(self.scene.model, self._data)
        mujoco.mj_camlight(self.scene.model, self._data)  # camera poses are not part of mj_kinematics

    def _poses(self, positions_mm: np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Entity paths of the moving bodies and the camera, their translations and wxyz quaternions."""
        camera, data = self.scene.camera_id, self._data
        paths = [self.body_path(b) for b in self._moving] + [CAMERA]
        positions_mm = np.asarray(positions_mm, np.float64).reshape(-1, 2)
        translations = np.empty((len(paths), len(positions_mm), 3))
        rotations = np.empty((len(paths), len(positions_mm), 4))  # wxyz, as MuJoCo
        for sample, position in enumerate(positions_mm):
            self._set_position(position)
            translations[:-1, sample] = data.xpos[self._moving]
            rotations[:-1, sample] = data.xquat[self._moving]
            translations[-1, sample] = data.cam_xpos[camera]
            mujoco.mju_mat2Quat(rotations[-1, sample], data.cam_xmat[camera])
        return paths, translations, rotations

    def log_gantry_static(self, position_mm: np.ndarray) -> None:
        """Fix the gantry at ``position_mm`` for the whole recording (a scene without motion)."""
        paths, translations, rotations = self._poses(position_mm)
        for path, translation, rotation in zip(paths, translations[:, 0], rotations[:, 0], strict=True):
            self.recording.log(path, _transform(translation, rotation), static=True)

    def send_poses(self, positions_mm: np.ndarray, indexes: list[rr.TimeColumn]) -> None:
        """Poses of the moving gantry bodies and the camera at each of ``positions_mm`` (N, 2)."""
        paths, translations, rotations = self._poses(positions_mm)
        for path, translation, rotation in zip(paths, translations, rotations, strict=True):
            self.recording.send_columns(
                path,
                indexes=indexes,
                columns=rr.Transform3D.columns(translation=translation, quaternion=_quat_xyzw(rotation)),
            )

    def log_images(self, images: dict[str, np.ndarray]) -> None:
        """Log one sample's images (channel -> array) at the recording's current time."""
        for channel, image in images.items():
            self.recording.log(CHANNEL_ENTITIES[channel], image_archetype(channel, image))

    def send_images(self, channel: str, images: np.ndarray, indexes: list[rr.TimeColumn]) -> None:
        """A whole series of one channel's images, (N, H, W[, 3]), in one call."""
        entity = CHANNEL_ENTITIES[channel]
        if channel == "segmentation":
            images = class_ids(images)
        height, width = images.shape[1:3]
        color_model = {"gray": "L", "rgb": "RGB"}.get(channel)
        datatype = rr.ChannelDatatype.from_np_dtype(images.dtype)
        image_format = rr.components.ImageFormat(
            width, height, color_model=color_model, channel_datatype=datatype
        )
        archetype = {"depth": rr.DepthImage, "segmentation": rr.SegmentationImage}.get(channel, rr.Image)
        static = {"meter": 1.0} if channel == "depth" else {}
        self.recording.log(entity, archetype.from_fields(format=image_format, **static), static=True)
        self.recording.send_columns(
            entity, indexes=indexes, columns=archetype.columns(buffer=images.reshape(len(images), -1))
        )

    def send_samples(self, positions_mm: np.ndarray, iterations: np.ndarray, times_s: np.ndarray) -> None:
        """Gantry poses at camera samples, on the ``iteration`` and ``sim_time`` timelines."""
        self.send_poses(
            positions_mm,
            [rr.TimeColumn("iteration", sequence=iterations), rr.TimeColumn("sim_time", duration=times_s)],
        )

    def log_sample_images(self, samples: MoveSamples, iteration: int) -> None:
        """The images of a move's last sample, at ``iteration`` and that sample's simulated time."""
        self.recording.set_time("iteration", sequence=iteration)
        self.recording.set_time("sim_time", duration=float(samples.times_s[-1]))
        self.log_images({channel: stack[-1] for channel, stack in samples.images.items()})


def _tiled(texture: np.ndarray, repeat: np.ndarray) -> np.ndarray:
    """``texture`` repeated ``repeat`` (x, y) times, as MuJoCo maps it over a plane, at most 1024 px."""
    rx, ry = (max(1.0, float(r)) for r in repeat)
    height, width = texture.shape[:2]
    tiled = np.tile(texture, (math.ceil(ry), math.ceil(rx), 1))[: round(height * ry), : round(width * rx)]
    scale = min(1.0, MAX_PLANE_TEXTURE_PX / max(tiled.shape[:2]))
    if scale < 1.0:
        tiled = cv2.resize(tiled, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return tiled


def scene_blueprint() -> rrb.Blueprint:
    """The 3D view beside the camera's images."""
    cameras = rrb.Grid(*(camera_view(channel) for channel in CHANNEL_ENTITIES))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Spatial3DView(origin=WORLD, name="3D"), cameras, column_shares=[2, 1]),
        collapse_panels=True,
    )


def record_layout(recording: rr.RecordingStream, scene: Scene, position_mm: np.ndarray | None = None) -> None:
    """A layout's bed and plants, with the gantry and its camera's images at ``position_mm``.

    ``position_mm`` defaults to the bed's centre (the workspace centre for scenes without a bed).
    """
    config = GantryConfig(channels=CHANNELS)
    if position_mm is None:
        position_mm = np.asarray(scene.metadata.get("bed", {}).get("center_mm", (375.0, 375.0)))
    with Gantry(scene, config) as gantry:
        samples = gantry.render_at(*position_mm, clip=True)
    logger = SceneLogger(recording, scene, config.gray_size, config.rgb_size)
    logger.log_static()
    logger.log_gantry_static(samples.positions_mm[0])
    for channel, images in samples.images.items():
        recording.log(CHANNEL_ENTITIES[channel], image_archetype(channel, images[0]), static=True)


def check_scan_channels(dataset: Dataset, channels: tuple[str, ...]) -> None:
    """Raise ValueError unless ``channels`` is a non-empty selection of the store's channels."""
    missing = set(channels) - set(dataset.channels)
    if missing or not channels:
        raise ValueError(
            f"channels {', '.join(channels) or '(none)'}: {dataset.path} holds "
            f"{', '.join(dataset.channels)}; choose among those"
        )


def record_scan(
    recording: rr.RecordingStream, dataset: Dataset, channels: tuple[str, ...] = ("gray",)
) -> None:
    """A scan store: its bed in 3D, every grid position, and per position (timeline ``sample``)
    the gantry's pose and the stored images of ``channels``."""
    check_scan_channels(dataset, channels)
    metadata = dataset.metadata
    camera_height_m = metadata["camera"]["height_m"] or DEFAULT_CAMERA_HEIGHT_M
    layout = (metadata.get("layout") or {}).get("json")
    scene = (  # imported photos have no layout: the bare gantry, as their replay draws it
        marker_scene([], camera_height_m)
        if layout is None
        else build_scene(layout_from_dict(layout), camera_height_m)
    )
    sizes = {name: tuple(info["size"]) for name, info in metadata["channels"].items()}
    logger = SceneLogger(recording, scene, sizes.get("gray", (64, 64)), sizes.get("rgb"))
    logger.log_static()
    positions_mm = dataset.positions_mm
    points = np.column_stack([positions_mm / 1000.0, np.zeros(len(positions_mm))])
    recording.log(SCAN_POSITIONS, rr.Points3D(points, radii=0.002, colors=(255, 200, 0)), static=True)
    for chunk in range(dataset.nchunks):
        where = dataset.chunk_slice(chunk)
        indexes = [rr.TimeColumn("sample", sequence=np.arange(where.start, where.stop))]
        logger.send_poses(positions_mm[where], indexes)
        for channel in channels:
            logger.send_images(channel, dataset.read(channel, where), indexes)
