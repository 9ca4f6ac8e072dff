"""Scenes built from layouts: compile, render, segmentation labels, positions, cache, soil."""

import json
import sys

import cv2
import numpy as np
import pytest

from lettuce_mj.beds.bed import (
    build_scene,
    cache_dir,
    load_scene,
    overview_pixel,
    render_overview,
    soil_texture,
)
from lettuce_mj.beds.layout import Layout, Lighting, Plant, Soil, load_layout, save_layout
from lettuce_mj.cli.main import main
from lettuce_mj.resources import asset_path
from lettuce_mj.sim.gantry import Gantry, GantryConfig

OVERVIEW_PX = 512


@pytest.fixture(scope="module")
def default_scene(tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("LETTUCE_MJ_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield load_scene()


def test_default_scene_compiles_and_carries_plant_metadata(default_scene):
    layout = load_layout(asset_path("default_bed.json"))
    plants = default_scene.metadata["plants"]
    assert default_scene.object_names == [f"plant_{i}" for i in range(len(layout.plants))]
    assert len(plants) == len(layout.plants)
    for meta, plant in zip(plants, layout.plants, strict=True):
        assert (meta["x_mm"], meta["y_mm"], meta["species"]) == (plant.x_mm, plant.y_mm, plant.species)
        assert meta["bounding_radius_mm"] == pytest.approx(plant.radius_mm, rel=1e-3)
        assert 0 < meta["height_mm"] < 300 and meta["leaf_count"] >= 3
    assert default_scene.metadata["triangles"] == sum(p["triangles"] for p in plants)


def test_camera_sees_plants_on_textured_soil(default_scene):
    config = GantryConfig(channels=("gray", "rgb", "depth"), rgb_size=(64, 64))
    with Gantry(default_scene, config) as gantry:
        plant = default_scene.metadata["plants"][0]
        sample = gantry.render_at(np.clip([plant["x_mm"], plant["y_mm"]], 0, 750))
        bare = gantry.render_at(0.0, 0.0)
    gray = sample.gray[0]
    assert gray.shape == (64, 64) and gray.std() > 5
    green = sample.images["rgb"][0][..., 1].astype(int) - sample.images["rgb"][0][..., 0]
    assert (green > 20).mean() > 0.02  # some leaves are green
    assert sample.images["depth"][0].min() < 0.4 - 0.01  # plants stand above the bed
    assert bare.gray[0].std() > 2  # soil is textured, not flat


def test_segmentation_over_a_plant_returns_its_index(default_scene):
    plants = default_scene.metadata["plants"]
    inside = [p for p in plants if 0 <= p["x_mm"] <= 750 and 0 <= p["y_mm"] <= 750]
    config = GantryConfig(channels=("segmentation",), gray_size=(64, 64))
    with Gantry(default_scene, config) as gantry:
        for plant in inside[:6]:
            labels = gantry.render_at(plant["x_mm"], plant["y_mm"]).images["segmentation"][0]
            centre = labels[29:35, 29:35]
            seen = set(np.unique(centre)) - {-1}
            assert seen == {plant["index"]}, plant


def test_overview_positions_match_the_layout(default_scene):
    labels = render_overview(default_scene, OVERVIEW_PX, mode="segmentation")
    plants = default_scene.metadata["plants"]
    assert set(np.unique(labels)) == {-1, *range(len(plants))}
    expected = overview_pixel(default_scene, np.array([[p["x_mm"], p["y_mm"]] for p in plants]), OVERVIEW_PX)
    rows, columns = np.indices(labels.shape)
    for index, pixel in enumerate(expected):
        mask = labels == index
        centroid = np.array([columns[mask].mean(), rows[mask].mean()]) + 0.5
        assert np.abs(centroid - pixel).max() < 4.0, (index, centroid, pixel)


def test_overview_rgb_shows_the_bed(default_scene):
    image = render_overview(default_scene, 128)
    assert image.shape == (128, 128, 3) and image.std() > 5


def test_plant_meshes_are_cached_by_content(tmp_path, monkeypatch):
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path))
    layout = Layout((Plant("butterhead", 300.0, 300.0, seed=4), Plant("romaine", 500.0, 500.0, seed=4)))
    first = build_scene(layout)
    entries = sorted((cache_dir() / "plants").glob("*.npz"))
    assert cache_dir() == tmp_path and len(entries) == 2
    stamps = [entry.stat().st_mtime_ns for entry in entries]
    second = build_scene(layout)
    assert [entry.stat().st_mtime_ns for entry in entries] == stamps  # read, not rewritten
    np.testing.assert_array_equal(first.model.mesh_vert, second.model.mesh_vert)
    entries[0].write_bytes(b"corrupt")
    third = build_scene(layout)  # a corrupt entry is regenerated
    np.testing.assert_array_equal(first.model.mesh_vert, third.model.mesh_vert)


@pytest.mark.parametrize("damage", ["flip", "truncate", "foreign"])
def test_a_damaged_or_foreign_mesh_cache_entry_is_regenerated(tmp_path, monkeypatch, damage):
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path))
    layout = Layout((Plant("butterhead", 300.0, 300.0, seed=4), Plant("romaine", 500.0, 500.0, seed=4)))
    first = build_scene(layout)
    entry, other = sorted((cache_dir() / "plants").glob("*.npz"))
    data = bytearray(entry.read_bytes())
    if damage == "flip":
        data[len(data) // 2] ^= 0xFF
    elif damage == "truncate":
        data = data[: len(data) - 100]
    else:  # a valid entry, but another plant's
        data = bytearray(other.read_bytes())
    entry.write_bytes(bytes(data))
    again = build_scene(layout)
    np.testing.assert_array_equal(first.model.mesh_vert, again.model.mesh_vert)
    np.testing.assert_array_equal(first.model.mesh_face, again.model.mesh_face)
    assert entry.read_bytes() != bytes(data)  # rewritten


def test_soil_texture_is_seeded_and_not_flat():
    soil = Soil(seed=3)
    image = soil_texture(soil, 128, 96)
    assert image.shape == (96, 128, 3) and image.std() > 5
    np.testing.assert_array_equal(image, soil_texture(soil, 128, 96))
    assert not np.array_equal(image, soil_texture(Soil(seed=4), 128, 96))


def test_lighting_changes_the_image(tmp_path, monkeypatch):
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path))
    plants = (Plant("brassica", 375.0, 375.0, age_days=50.0),)
    means = []
    for intensity in (0.2, 1.0):
        scene = build_scene(Layout(plants, lighting=Lighting(intensity=intensity)))
        with Gantry(scene) as gantry:
            means.append(gantry.render_at(375.0, 375.0).gray[0].mean())
    assert means[1] > means[0] + 10


def test_cli_show_writes_overview_and_strip_or_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    layout = tmp_path / "bed.json"
    save_layout(Layout((Plant("oakleaf", 300.0, 300.0), Plant("butterhead", 500.0, 450.0))), layout)
    overview, strip = tmp_path / "bed.png", tmp_path / "strip.png"

    def lettuce_mj(*args):
        monkeypatch.setattr(sys, "argv", ["lettuce-mj", *args])
        with pytest.raises(SystemExit) as exit_info:
            main()
        return exit_info.value.code or 0, capsys.readouterr().err

    status, err = lettuce_mj(
        "layout",
        "show",
        str(layout),
        "-o",
        str(overview),
        "--strip",
        str(strip),
        "--size",
        "256",
        "--views",
        "3",
    )
    assert status == 0, err
    assert cv2.imread(str(overview)).shape == (256, 256, 3)
    assert cv2.imread(str(strip)).shape == (384, 3 * 196, 3)

    document = json.loads(layout.read_text())
    document["plants"][1]["species"] = "kale"
    layout.write_text(json.dumps(document))
    status, err = lettuce_mj("layout", "show", str(layout), "-o", str(tmp_path / "bad.png"))
    assert status == 2 and "plants[1].species" in err
    assert not (tmp_path / "bad.png").exists()


def test_an_unwritable_cache_only_warns(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(blocker))
    with pytest.warns(UserWarning, match="not writable"):
        scene = build_scene(Layout((Plant("dandelion", 300.0, 300.0),)))
    assert scene.object_names == ["plant_0"]
