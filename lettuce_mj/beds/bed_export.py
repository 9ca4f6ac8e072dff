"""A bed's plants and soil as a glTF binary (.glb), PLY or SDFormat world (.sdf), for other tools.

glTF keeps the structure: one node per plant named ``plant_<index>`` (its layout index,
the segmentation label) with its species and layout fields in its mesh's extras, each
with its own textured material (white base colour, the texture carrying the colour;
leaves double-sided), and the soil as a textured quad named ``soil``, all under a root
node ``bed`` that turns the scene's z up into glTF's +Y up (bed x -> x, bed y -> -z). PLY
is one mesh with per-vertex colours (sampled from the textures) and a per-vertex ``plant``
attribute (the layout index, -1 for soil), z up. The SDF world is for Gazebo (see
:mod:`lettuce_mj.beds.bed_sdf`), z up. Units are metres, the workspace origin at (0, 0, 0),
as in the MuJoCo scene.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from lettuce_mj.beds.bed_mesh import BED_NODE, bed_scene_3d
from lettuce_mj.beds.bed_sdf import write_sdf_world
from lettuce_mj.beds.layout import Layout
from lettuce_mj.beds.plants import DEFAULT_LOD
from lettuce_mj.files import atomic_write

FORMATS = {".glb": "glb", ".ply": "ply", ".sdf": "sdf"}
# z up -> +Y up: a quarter turn about x (x stays, z becomes y, y becomes -z)
Z_UP_TO_Y_UP = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])


def _glb(scene: trimesh.Scene) -> bytes:
    scene.graph.update(frame_from=scene.graph.base_frame, frame_to=BED_NODE, matrix=Z_UP_TO_Y_UP)
    return scene.export(file_type="glb")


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
    """Write ``layout``'s bed to ``path`` (.glb, .ply or .sdf, chosen by the suffix) at level
    of detail ``lod``."""
    path = Path(path)
    kind = FORMATS.get(path.suffix.lower())
    if kind is None:
        raise ValueError(f"{path}: export to {', '.join(FORMATS)} (the suffix chooses the format)")
    scene = bed_scene_3d(layout, lod)
    if kind == "sdf":
        return write_sdf_world(scene, path, layout.name or path.stem)
    data = _glb(scene) if kind == "glb" else _ply(scene)
    return atomic_write(path, lambda stream: stream.write(data))
