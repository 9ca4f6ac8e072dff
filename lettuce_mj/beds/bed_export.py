"""A bed's plants and soil as a glTF binary (.glb) or PLY file, for other 3D tools.

glTF keeps the structure: one node per plant named ``plant_<index>`` (its layout index,
the segmentation label) with its species and layout fields in its mesh's extras, each
with its own textured material, and the soil as a textured quad named ``soil``. PLY is one
mesh with per-vertex colours (sampled from the textures) and a per-vertex ``plant``
attribute (the layout index, -1 for soil). Units are metres, z up, the workspace origin at
(0, 0, 0), as in the MuJoCo scene.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image

from lettuce_mj.beds.bed import SOIL_TEXELS_PER_M, cached_plant, soil_texture
from lettuce_mj.beds.layout import Layout, Plant
from lettuce_mj.beds.plants import DEFAULT_LOD, PlantMesh
from lettuce_mj.files import atomic_write

FORMATS = {".glb": "glb", ".ply": "ply"}


def _placed(plant: Plant, mesh: PlantMesh) -> np.ndarray:
    """The plant's vertices rotated about z by its rotation and moved to its position (m)."""
    angle = math.radians(plant.rotation_deg)
    rotation = np.array(
        [[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0], [0, 0, 1]]
    )
    return mesh.vertices @ rotation.T + [plant.x_mm / 1000, plant.y_mm / 1000, 0.0]


def _textured(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, image: np.ndarray) -> trimesh.Trimesh:
    material = trimesh.visual.material.SimpleMaterial(image=Image.fromarray(image))
    visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(image), material=material)
    return trimesh.Trimesh(vertices, faces, visual=visual, process=False)


def _soil(layout: Layout) -> trimesh.Trimesh:
    (cx, cy), (w, h) = np.asarray(layout.bed.center_mm) / 1000, np.asarray(layout.bed.size_mm) / 1000
    corners = np.array(
        [[cx - w / 2, cy - h / 2, 0], [cx + w / 2, cy - h / 2, 0], [cx + w / 2, cy + h / 2, 0]]
    )
    corners = np.vstack([corners, [cx - w / 2, cy + h / 2, 0]])
    texels = np.clip(np.array([w, h]) * SOIL_TEXELS_PER_M, 64, 2048).astype(int)
    image = soil_texture(layout.soil, int(texels[0]), int(texels[1]))
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    return _textured(corners, np.array([[0, 1, 2], [0, 2, 3]]), uv, image)


def bed_scene_3d(layout: Layout, lod: str = DEFAULT_LOD) -> trimesh.Scene:
    """The bed as a trimesh scene: the soil quad and one textured mesh per plant."""
    scene = trimesh.Scene()
    scene.add_geometry(_soil(layout), node_name="soil", geom_name="soil")
    for index, plant in enumerate(layout.plants):
        mesh = cached_plant(plant.params, lod)
        name = f"plant_{index}"
        geometry = _textured(_placed(plant, mesh), mesh.faces, mesh.texcoords, mesh.texture)
        fields = {key: value for key, value in asdict(plant).items() if value is not None}
        geometry.metadata.update({"index": index, "species": plant.species, "layout": fields})
        scene.add_geometry(geometry, node_name=name, geom_name=name)
    return scene


def _ply(scene: trimesh.Scene) -> bytes:
    parts, labels = [], []
    for name, geometry in scene.geometry.items():
        colored = geometry.copy()
        colored.visual = geometry.visual.to_color()  # texture sampled at each vertex
        parts.append(colored)
        labels.append(np.full(len(geometry.vertices), -1 if name == "soil" else geometry.metadata["index"]))
    merged = trimesh.util.concatenate(parts)
    merged.vertex_attributes["plant"] = np.concatenate(labels).astype(np.int32)
    return merged.export(file_type="ply", include_attributes=True)


def export_bed(layout: Layout, path: str | Path, lod: str = DEFAULT_LOD) -> Path:
    """Write ``layout``'s bed to ``path`` (.glb or .ply, chosen by the suffix)."""
    path = Path(path)
    kind = FORMATS.get(path.suffix.lower())
    if kind is None:
        raise ValueError(f"{path}: export to {' or '.join(FORMATS)} (the suffix chooses the format)")
    scene = bed_scene_3d(layout, lod)
    data = scene.export(file_type="glb") if kind == "glb" else _ply(scene)
    return atomic_write(path, lambda stream: stream.write(data))
