"""A bed as an SDFormat world for Gazebo: one static model per plant and the soil.

Each model's visual is a Wavefront OBJ (with its MTL and PNG texture, the formats every
Gazebo version loads) in ``<world>_meshes/<model>/``, referenced by a path relative to the
world file. Gazebo is z up like the MuJoCo scene, so the meshes keep its frame; the soil
mesh is also its collision.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import trimesh

from lettuce_mj.files import atomic_write, atomic_write_bytes

SDF_VERSION = "1.9"


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attributes: str) -> ET.Element:
    element = ET.SubElement(parent, tag, attributes)
    element.text = text
    return element


def _mesh_geometry(parent: ET.Element, tag: str, name: str, uri: str) -> None:
    geometry = _sub(_sub(parent, tag, name=name), "geometry")
    _sub(_sub(geometry, "mesh"), "uri", uri)


def _write_obj(geometry: trimesh.Trimesh, folder: Path, name: str) -> None:
    text, files = trimesh.exchange.obj.export_obj(geometry, return_texture=True, mtl_name=f"{name}.mtl")
    atomic_write(folder / f"{name}.obj", lambda stream: stream.write(text.encode()))
    for file_name, data in files.items():
        atomic_write_bytes(folder / file_name, data)


def write_sdf_world(scene: trimesh.Scene, path: Path, world_name: str) -> Path:
    """Write ``scene``'s meshes (bed frame, z up) as OBJ files and the world ``path`` over them."""
    meshes = Path(f"{path.stem}_meshes")
    sdf = ET.Element("sdf", version=SDF_VERSION)
    world = _sub(sdf, "world", name=world_name)
    sun = _sub(world, "light", type="directional", name="sun")
    _sub(sun, "direction", "-0.3 0.2 -1")
    _sub(sun, "diffuse", "1 1 1 1")
    _sub(sun, "cast_shadows", "true")
    for name, geometry in scene.geometry.items():
        _write_obj(geometry, path.parent / meshes / name, name)
        uri = (meshes / name / f"{name}.obj").as_posix()
        model = _sub(world, "model", name=name)
        _sub(model, "static", "true")
        link = _sub(model, "link", name="link")
        _mesh_geometry(link, "visual", "visual", uri)
        if name == "soil":
            _mesh_geometry(link, "collision", "collision", uri)
    ET.indent(sdf)
    document = ET.tostring(sdf, encoding="utf-8", xml_declaration=True)
    return atomic_write(path, lambda stream: stream.write(document))
