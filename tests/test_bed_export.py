"""Bed export: a glTF that is +Y up with white, texture-coloured materials, and an SDF world."""

import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import trimesh

from lettuce_mj.beds.layout import load_layout, save_layout
from lettuce_mj.beds.layout_generators import grid_layout
from lettuce_mj.cli.main import main


@pytest.fixture(scope="module")
def layout_path(tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("LETTUCE_MJ_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield save_layout(grid_layout(4, columns=2, rows=1), tmp_path_factory.mktemp("bed") / "bed.json")


def exported(layout_path, output, *options):
    argv = ["lettuce-mj", "layout", "export", str(layout_path), "-o", str(output), *options]
    with pytest.MonkeyPatch.context() as patch, pytest.raises(SystemExit) as exit_info:
        patch.setattr(sys, "argv", argv)
        main()
    assert exit_info.value.code in (0, None)
    return output


@pytest.fixture(scope="module")
def glb(layout_path, tmp_path_factory):
    return trimesh.load(exported(layout_path, tmp_path_factory.mktemp("glb") / "bed.glb"))


def test_the_glb_is_y_up_the_bed_normal_along_plus_y(glb, layout_path):
    transform, name = glb.graph["soil"]
    normal = transform[:3, :3] @ glb.geometry[name].face_normals[0]
    np.testing.assert_allclose(normal, [0.0, 1.0, 0.0], atol=1e-9)
    extents = glb.extents
    assert extents[1] < 0.3 * min(extents[0], extents[2]), f"thin in y: {extents}"
    for index, plant in enumerate(load_layout(layout_path).plants):
        transform, name = glb.graph[f"plant_{index}"]
        centre = trimesh.transform_points(glb.geometry[name].vertices, transform).mean(axis=0)
        # glTF's +Y up and +Z towards the viewer: the bed's (x, y) lies on (x, -z)
        assert np.hypot(centre[0] * 1000 - plant.x_mm, -centre[2] * 1000 - plant.y_mm) < 40
        assert centre[1] > 0, "plants grow up, along +y"


def test_the_glb_materials_are_white_with_the_texture_carrying_the_colour(glb):
    for name, geometry in glb.geometry.items():
        material = geometry.visual.material
        assert list(material.baseColorFactor) == [255, 255, 255, 255], name
        assert material.baseColorTexture is not None, name
        if name.startswith("plant_"):
            assert material.doubleSided, f"{name}: leaves are seen from both sides"


def test_the_lod_option_exports_the_high_detail_plants(layout_path, glb, tmp_path):
    high = trimesh.load(exported(layout_path, tmp_path / "high.glb", "--lod", "high"))
    faces = {name: len(g.faces) for name, g in glb.geometry.items() if name.startswith("plant_")}
    high_faces = {name: len(g.faces) for name, g in high.geometry.items() if name.startswith("plant_")}
    assert faces.keys() == high_faces.keys() and all(high_faces[n] > 2 * faces[n] for n in faces)


def test_an_unknown_lod_is_refused_naming_the_choices(layout_path, tmp_path, capsys):
    argv = [
        "lettuce-mj",
        "layout",
        "export",
        str(layout_path),
        "-o",
        str(tmp_path / "b.glb"),
        "--lod",
        "ultra",
    ]
    with pytest.MonkeyPatch.context() as patch, pytest.raises(SystemExit) as exit_info:
        patch.setattr(sys, "argv", argv)
        main()
    assert exit_info.value.code == 2 and "gantry" in capsys.readouterr().err


def test_the_sdf_world_references_meshes_that_load_where_the_plants_stand(layout_path, tmp_path):
    sdf = exported(layout_path, tmp_path / "world" / "bed.sdf")
    root = ET.parse(sdf).getroot()
    assert root.tag == "sdf" and root.get("version") == "1.9"
    world = root.find("world")
    models = {model.get("name"): model for model in world.findall("model")}
    plants = load_layout(layout_path).plants
    assert set(models) == {"soil", *(f"plant_{i}" for i in range(len(plants)))}
    assert world.find("light[@type='directional']") is not None
    for name, model in models.items():
        assert model.findtext("static") == "true"
        uri = model.findtext("link/visual/geometry/mesh/uri")
        mesh = trimesh.load(sdf.parent / uri, force="mesh")
        assert (
            isinstance(mesh.visual, trimesh.visual.TextureVisuals) and mesh.visual.material.image is not None
        )
        if name == "soil":
            assert np.ptp(mesh.vertices[:, 2]) == 0.0, "Gazebo is z up: the soil is flat in z"
            assert model.find("link/collision/geometry/mesh/uri").text == uri
        else:
            plant = plants[int(name.removeprefix("plant_"))]
            centre = mesh.vertices[:, :2].mean(axis=0) * 1000
            assert np.hypot(*(centre - [plant.x_mm, plant.y_mm])) < 40 and mesh.vertices[:, 2].max() > 0
