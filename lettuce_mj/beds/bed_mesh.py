"""A bed's plants and soil as one trimesh scene in the MuJoCo scene's frame (metres, z up).

Every mesh hangs from one node, ``bed``, whose transform the exporters set: the identity
for z-up formats, a rotation for glTF's +Y up. Materials are white with the texture
carrying the colour; the leaves are double-sided (both sides of a blade are seen).
"""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
import trimesh
from PIL import Image

from lettuce_mj.beds.bed import SOIL_TEXELS_PER_M, cached_plant, soil_texture
from lettuce_mj.beds.layout import Layout, Plant
from lettuce_mj.beds.plants import DEFAULT_LOD, PlantMesh

BED_NODE = "bed"
WHITE = [255, 255, 255, 255]


def _placed(plant: Plant, mesh: PlantMesh) -> np.ndarray:
    """The plant's vertices rotated about z by its rotation and moved to its position (m)."""
    angle = math.radians(plant.rotation_deg)
    rotation = np.array(
        [[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0], [0, 0, 1]]
    )
    return mesh.vertices @ rotation.T + [plant.x_mm / 1000, plant.y_mm / 1000, 0.0]


def _textured(
    name: str, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, image: np.ndarray, double_sided: bool
) -> trimesh.Trimesh:
    material = trimesh.visual.material.PBRMaterial(
        name=name,
        baseColorFactor=WHITE,
        baseColorTexture=Image.fromarray(image),
        metallicFactor=0.0,
        roughnessFactor=1.0,
        doubleSided=double_sided,
    )
    visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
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
    return _textured("soil", corners, np.array([[0, 1, 2], [0, 2, 3]]), uv, image, double_sided=False)


def bed_scene_3d(layout: Layout, lod: str = DEFAULT_LOD) -> trimesh.Scene:
    """The bed as a trimesh scene: the soil quad and one textured mesh per plant, under ``bed``."""
    scene = trimesh.Scene()
    scene.graph.update(frame_from=scene.graph.base_frame, frame_to=BED_NODE, matrix=np.eye(4))
    scene.add_geometry(_soil(layout), node_name="soil", geom_name="soil", parent_node_name=BED_NODE)
    for index, plant in enumerate(layout.plants):
        mesh = cached_plant(plant.params, lod)
        name = f"plant_{index}"
        geometry = _textured(
            name, _placed(plant, mesh), mesh.faces, mesh.texcoords, mesh.texture, double_sided=True
        )
        fields = {key: value for key, value in asdict(plant).items() if value is not None}
        geometry.metadata.update({"index": index, "species": plant.species, "layout": fields})
        scene.add_geometry(geometry, node_name=name, geom_name=name, parent_node_name=BED_NODE)
    return scene
