"""Build a gantry scene from a layout: soil bed, lighting and procedural plants.

Plant ``i`` of the layout becomes body ``plant_i`` with one textured mesh geom, so the
camera's segmentation reports ``i`` wherever the plant is seen. Meshes are cached on disk
by the content hash of their parameters under ``$LETTUCE_MJ_CACHE`` (default
``~/.cache/lettuce-mj``); deleting the cache only costs time.

``Scene.metadata`` holds ``plants`` (per plant: index, species, x_mm, y_mm,
bounding_radius_mm, height_mm, leaf_count, triangles), ``bed`` (centre and size in mm),
``triangles`` (all plants), ``layout`` (the layout as a dict) and ``distractors`` (what
lettuce_mj.beds.distractors built for the layout's distractors).
"""

from __future__ import annotations

import math
import warnings
import zipfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from lettuce_mj.beds.distractors import add_distractors
from lettuce_mj.beds.layout import Layout, Plant, Soil, load_layout
from lettuce_mj.beds.plants import DEFAULT_LOD, PlantMesh, PlantParams, generate_plant, params_key
from lettuce_mj.files import arrays_sha256, atomic_write, cache_root
from lettuce_mj.resources import asset_path
from lettuce_mj.sim._gl import import_mujoco
from lettuce_mj.sim.scene import DEFAULT_CAMERA_HEIGHT_M, Scene, compile_scene, gantry_spec

mujoco = import_mujoco()

DEFAULT_BED = "default_bed.json"
PLANT_PREFIX = "plant_"
OVERVIEW_CAMERA = "overview"
GANTRY_GEOM_GROUP = 2  # the X-Carve's visual geoms (mjcf/xcarve.xml); hidden in overviews
SOIL_TEXELS_PER_M = 900


def cache_dir() -> Path:
    """Where generated plant meshes are cached (under the project's cache folder)."""
    return cache_root()


_MESH_ARRAYS = ("vertices", "faces", "texcoords", "texture", "leaf_count")


def _entry_digest(key: str, arrays: dict[str, np.ndarray]) -> str:
    """The digest stored in a cache entry: of its arrays and of the plant they belong to."""
    return arrays_sha256(np.frombuffer(key.encode(), np.uint8), *arrays.values())


def cached_plant(params: PlantParams, lod: str = DEFAULT_LOD) -> PlantMesh:
    """:func:`generate_plant`, through the on-disk cache.

    An entry is used only if its arrays match the content digest stored with them; a
    truncated, bit-flipped or foreign file is regenerated (and rewritten)."""
    key = params_key(params, lod)
    path = cache_dir() / "plants" / f"{key}.npz"
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as stored:
                arrays = {name: stored[name] for name in _MESH_ARRAYS}
                if str(stored["sha256"]) == _entry_digest(key, arrays):
                    return PlantMesh(**arrays | {"leaf_count": int(arrays["leaf_count"])})
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            pass  # a damaged or foreign entry is regenerated below
        path.unlink(missing_ok=True)
    mesh = generate_plant(params, lod)
    try:
        arrays = {name: np.asarray(getattr(mesh, name)) for name in _MESH_ARRAYS}
        digest = np.array(_entry_digest(key, arrays))
        atomic_write(path, lambda stream: np.savez(stream, **arrays, sha256=digest))
    except OSError as error:  # a read-only or full disk only costs regeneration next time
        warnings.warn(
            f"plant mesh cache {path.parent} is not writable ({error}); set LETTUCE_MJ_CACHE", stacklevel=2
        )
    return mesh


def soil_texture(soil: Soil, width: int, height: int) -> np.ndarray:
    """Seeded soil image (height, width, 3) uint8: clods at several scales, crumbs and pebbles."""
    rng = np.random.default_rng(soil.seed)
    relief = np.zeros((height, width), np.float32)
    for octave, weight in ((8, 0.45), (32, 0.3), (128, 0.17), (512, 0.08)):
        coarse = rng.standard_normal((max(2, octave * height // width), octave)).astype(np.float32)
        relief += weight * cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    relief += 0.35 * rng.standard_normal((height, width)).astype(np.float32)  # crumbs
    shade = 1 + soil.roughness * 0.35 * np.tanh(relief)
    image = np.asarray(soil.color, np.float32)[None, None, :] * shade[..., None]
    # Pebbles: small light-grey discs, their number proportional to the area.
    count = int(soil.pebbles * width * height / 900)
    centres = rng.uniform((0, 0), (width, height), (count, 2)).astype(int)
    radii = rng.integers(1, 4, count)
    tones = rng.uniform(1.1, 1.5, count)
    grey = np.asarray(soil.color, np.float32) * 0.5 + np.mean(soil.color) * 0.5
    for (x, y), r, tone in zip(centres, radii, tones, strict=True):
        cv2.circle(image, (int(x), int(y)), int(r), (grey * tone).tolist(), -1)
    return (np.clip(image, 0, 1) * 255).round().astype(np.uint8)


def _set_image(texture: object, image: np.ndarray) -> None:
    """Give an ``MjsTexture`` the pixels of ``image`` (H, W, 3) uint8."""
    texture.builtin = mujoco.mjtBuiltin.mjBUILTIN_NONE
    texture.width, texture.height, texture.nchannel = image.shape[1], image.shape[0], 3
    texture.data = np.ascontiguousarray(image).tobytes()


def _configure_bed(spec: mujoco.MjSpec, layout: Layout) -> None:
    bed, lighting = layout.bed, layout.lighting
    size = np.asarray(bed.size_mm) / 1000
    texels = np.maximum(64, np.minimum(2048, size * SOIL_TEXELS_PER_M)).astype(int)
    # The scene's own soil texture and material are reused: one image over the whole bed.
    _set_image(spec.texture("soil"), soil_texture(layout.soil, int(texels[0]), int(texels[1])))
    spec.material("soil").texrepeat = [1, 1]
    geom = spec.geom("bed")
    geom.pos = [bed.center_mm[0] / 1000, bed.center_mm[1] / 1000, 0]
    geom.size = [size[0] / 2, size[1] / 2, 0.05]

    sun = spec.light("sun")
    direction = np.asarray(lighting.direction, float)
    sun.dir = direction / np.linalg.norm(direction)
    sun.diffuse = [lighting.intensity] * 3
    spec.visual.headlight.ambient = [lighting.ambient] * 3

    # Orthographic camera over the whole bed, for overviews (see render_overview).
    camera = spec.worldbody.add_camera(name=OVERVIEW_CAMERA)
    camera.pos = [bed.center_mm[0] / 1000, bed.center_mm[1] / 1000, 1.5]
    camera.proj = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    camera.fovy = float(max(size))


def _add_plant(spec: mujoco.MjSpec, index: int, plant: Plant, mesh: PlantMesh) -> None:
    name = f"{PLANT_PREFIX}{index}"
    _set_image(spec.add_texture(name=name, type=mujoco.mjtTexture.mjTEXTURE_2D), mesh.texture)
    material = spec.add_material(name=name, specular=0.15, shininess=0.1, reflectance=0)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
    spec.add_mesh(
        name=name,
        uservert=mesh.vertices.ravel().tolist(),
        userface=mesh.faces.ravel().tolist(),
        usertexcoord=mesh.texcoords.ravel().tolist(),
        userfacetexcoord=mesh.faces.ravel().tolist(),
        inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL,
    )
    half_angle = math.radians(plant.rotation_deg) / 2
    body = spec.worldbody.add_body(
        name=name,
        pos=[plant.x_mm / 1000, plant.y_mm / 1000, 0],
        quat=[math.cos(half_angle), 0, 0, math.sin(half_angle)],
    )
    body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=name,
        material=name,
        contype=0,
        conaffinity=0,
        density=0,
        group=0,
    )


def build_scene(
    layout: Layout, camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M, lod: str = DEFAULT_LOD
) -> Scene:
    """Compile the gantry over ``layout``'s bed; plant ``i`` is segmentation label ``i``."""
    spec = gantry_spec(camera_height_m)
    _configure_bed(spec, layout)
    plants_meta: list[dict[str, Any]] = []
    for index, plant in enumerate(layout.plants):
        mesh = cached_plant(plant.params, lod)
        _add_plant(spec, index, plant, mesh)
        plants_meta.append(
            {
                "index": index,
                "species": plant.species,
                "x_mm": plant.x_mm,
                "y_mm": plant.y_mm,
                "bounding_radius_mm": mesh.bounding_radius_m * 1000,
                "height_mm": mesh.height_m * 1000,
                "leaf_count": mesh.leaf_count,
                "triangles": len(mesh.faces),
            }
        )
    names = [f"{PLANT_PREFIX}{i}" for i in range(len(layout.plants))]
    metadata = {
        "plants": plants_meta,
        "bed": {"center_mm": list(layout.bed.center_mm), "size_mm": list(layout.bed.size_mm)},
        "triangles": sum(p["triangles"] for p in plants_meta),
        "layout": layout.to_dict(),
        "lod": lod,
        "distractors": add_distractors(spec, layout, names),
    }
    return compile_scene(spec, names, camera_height_m, metadata)


def load_scene(
    layout_path: str | Path | None = None,
    camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M,
    lod: str = DEFAULT_LOD,
) -> Scene:
    """The scene of the layout file at ``layout_path``; None means the shipped default bed."""
    path = asset_path(DEFAULT_BED) if layout_path is None else Path(layout_path)
    scene = build_scene(load_layout(path), camera_height_m, lod)
    scene.metadata["layout_path"] = str(path)
    return scene


def render_overview(scene: Scene, size_px: int = 768, mode: str = "rgb") -> np.ndarray:
    """Top-down orthographic view of the whole bed without the gantry.

    ``mode`` "rgb" gives (size, size, 3) uint8; "segmentation" gives (size, size) int32
    plant indices, -1 elsewhere. Map bed positions to pixels with :func:`overview_pixel`.
    """
    if mode not in ("rgb", "segmentation"):
        raise ValueError(f"mode={mode!r}; choose rgb or segmentation")
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    option = mujoco.MjvOption()
    option.geomgroup[GANTRY_GEOM_GROUP] = 0
    option.sitegroup[:] = 0  # the gantry's tool-tip site
    with mujoco.Renderer(model, size_px, size_px) as renderer:
        if mode == "segmentation":
            renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera=OVERVIEW_CAMERA, scene_option=option)
        image = renderer.render()
    return image if mode == "rgb" else scene.labels(image)


def overview_pixel(scene: Scene, points_mm: np.ndarray, size_px: int) -> np.ndarray:
    """(column, row) in a :func:`render_overview` image of bed points given in mm."""
    bed = scene.metadata["bed"]
    extent_mm = max(bed["size_mm"])
    scale = size_px / extent_mm
    offset = np.asarray(points_mm, float) - np.asarray(bed["center_mm"], float)
    return np.stack([size_px / 2 + offset[..., 0] * scale, size_px / 2 - offset[..., 1] * scale], -1)
