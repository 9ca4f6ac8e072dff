"""Layouts: JSON round trips, seeded generators, and one rejection test per kind of bad input."""

import json
import math
import sys
from dataclasses import replace

import numpy as np
import pytest

from lettuce_mj.beds.layout import (
    SCHEMA_VERSION,
    Layout,
    LayoutError,
    Plant,
    check_overlaps,
    layout_from_dict,
    load_layout,
    save_layout,
)
from lettuce_mj.beds.layout_generators import PlantMix, grid_layout, random_layout, rows_layout
from lettuce_mj.cli.main import main
from lettuce_mj.resources import asset_path


def small_layout() -> dict:
    """Three well-separated plants, as the JSON document would hold them."""
    plants = [
        Plant("butterhead", 150.0, 150.0, seed=1, age_days=30.0),
        Plant("romaine", 400.0, 400.0, seed=2, rotation_deg=45.0, leaf_count=12),
        Plant("oakleaf", 650.0, 600.0, seed=3, ruffle=0.3, color=(0.5, 0.2, 0.1)),
    ]
    return Layout(tuple(plants)).to_dict()


@pytest.mark.parametrize(
    "make",
    [lambda: grid_layout(seed=1), lambda: rows_layout(seed=2), lambda: random_layout(seed=3)],
    ids=["grid", "rows", "random"],
)
def test_generated_layouts_round_trip(make, tmp_path):
    layout = make()
    path = save_layout(layout, tmp_path / "bed.json")
    loaded = load_layout(path)
    assert loaded == layout
    again = save_layout(loaded, tmp_path / "again.json")
    assert again.read_text() == path.read_text()
    assert json.loads(path.read_text())["version"] == SCHEMA_VERSION


def test_generators_are_seeded():
    assert rows_layout(seed=4) == rows_layout(seed=4)
    assert rows_layout(seed=4) != rows_layout(seed=5)
    assert random_layout(seed=4) == random_layout(seed=4)


def test_random_layout_keeps_the_minimum_spacing():
    layout = random_layout(seed=9, count=30, min_spacing_mm=110.0)
    points = [(p.x_mm, p.y_mm) for p in layout.plants]
    assert len(points) >= 20
    closest = min(math.dist(a, b) for i, a in enumerate(points) for b in points[i + 1 :])
    assert closest >= 110.0 - 0.1  # positions are rounded to 0.1 mm


def test_rows_layout_has_rows_gaps_and_jitter():
    full = rows_layout(seed=1, rows=3, gap_probability=0.0, jitter_mm=0.0)
    assert len({p.y_mm for p in full.plants}) == 3
    gappy = rows_layout(seed=1, rows=3, gap_probability=0.5, jitter_mm=0.0)
    assert len(gappy.plants) < len(full.plants)
    jittered = rows_layout(seed=1, rows=3, gap_probability=0.0, jitter_mm=15.0)
    shifts = [abs(a.x_mm - b.x_mm) for a, b in zip(full.plants, jittered.plants, strict=True)]
    assert 0 < max(shifts) <= 15.0 + 0.1


def test_generators_shrink_plants_to_fit_the_spacing():
    layout = grid_layout(seed=0, spacing_mm=100.0, mix=PlantMix(species=("brassica",), age_days=(60, 60)))
    assert all(p.radius_mm <= 50.0 + 1e-6 for p in layout.plants)


def test_default_bed_is_valid_and_covers_the_workspace():
    layout = load_layout(asset_path("default_bed.json"))
    assert 20 <= len(layout.plants) <= 30
    assert len({p.species for p in layout.plants}) >= 4
    xs, ys = [p.x_mm for p in layout.plants], [p.y_mm for p in layout.plants]
    assert min(xs) < 150 and max(xs) > 600 and min(ys) < 150 and max(ys) > 600
    # The bed extends past the workspace by more than half the ~330 mm camera footprint.
    (cx, cy), (w, h) = layout.bed.center_mm, layout.bed.size_mm
    assert cx - w / 2 <= -165 and cx + w / 2 >= 750 + 165 and cy - h / 2 <= -165 and cy + h / 2 >= 915


def test_layout_error_is_a_value_error():
    assert issubclass(LayoutError, ValueError)


def rejected(document: dict, match: str) -> None:
    with pytest.raises(LayoutError, match=match):
        layout_from_dict(document)


def test_rejects_unknown_species():
    document = small_layout()
    document["plants"][2]["species"] = "kale"
    rejected(document, r"plants\[2\]\.species: unknown species 'kale'")


def test_rejects_plant_outside_the_bed():
    document = small_layout()
    document["plants"][1]["x_mm"] = 2000.0
    rejected(document, r"plants\[1\]\.x_mm/y_mm: .* outside the bed")


def test_rejects_overlapping_plants_unless_allowed():
    document = small_layout()
    document["plants"][1].update(x_mm=160.0, y_mm=160.0)
    rejected(document, r"plants\[1\]\.x_mm/y_mm: canopy .* overlaps plants\[0\]")
    document["allow_overlap"] = True
    assert len(layout_from_dict(document).plants) == 3


def test_rejects_negative_size():
    document = small_layout()
    document["plants"][0]["size"] = -1.0
    rejected(document, r"plants\[0\]\.size: -1\.0 is outside")


def test_rejects_negative_age_and_bed_size():
    document = small_layout()
    document["plants"][2]["age_days"] = -3
    rejected(document, r"plants\[2\]\.age_days")
    document = small_layout()
    document["bed"]["size_mm"] = [-100.0, 900.0]
    rejected(document, r"bed\.size_mm\[0\]")


def test_rejects_unknown_keys():
    document = small_layout()
    document["plants"][1]["colour"] = [0.1, 0.2, 0.3]
    rejected(document, r"plants\[1\]: unknown key 'colour'")
    document = small_layout()
    document["sky"] = "blue"
    rejected(document, r"layout: unknown key 'sky'")


def test_rejects_wrong_types():
    document = small_layout()
    document["plants"][0]["x_mm"] = "150"
    rejected(document, r"plants\[0\]\.x_mm: expected a finite number, got '150'")
    document = small_layout()
    document["plants"][1]["leaf_count"] = 12.5
    rejected(document, r"plants\[1\]\.leaf_count: expected an integer")
    document = small_layout()
    document["plants"][2]["color"] = [0.5, 0.2]
    rejected(document, r"plants\[2\]\.color: expected a list of 3 numbers")
    document = small_layout()
    document["allow_overlap"] = "yes"
    rejected(document, r"allow_overlap: expected true or false")


def test_rejects_missing_fields_and_other_versions():
    document = small_layout()
    del document["plants"][0]["y_mm"]
    rejected(document, r"plants\[0\]: missing required key 'y_mm'")
    document = small_layout()
    document["version"] = SCHEMA_VERSION + 1
    rejected(document, r"layout\.version")


def test_load_names_the_file_and_rejects_bad_json(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text("{not json")
    with pytest.raises(LayoutError, match="broken.json: not valid JSON"):
        load_layout(path)
    document = small_layout()
    document["plants"][0]["species"] = "kale"
    path.write_text(json.dumps(document))
    with pytest.raises(LayoutError, match=r"broken.json: plants\[0\]\.species"):
        load_layout(path)


def test_save_refuses_an_invalid_layout_and_leaves_no_file(tmp_path):
    good = layout_from_dict(small_layout())
    bad = replace(good, plants=(replace(good.plants[0], species="kale"),))
    with pytest.raises(LayoutError):
        save_layout(bad, tmp_path / "bed.json")
    assert list(tmp_path.iterdir()) == []


def lettuce_mj(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    """Run the real console entry point in this process; return (exit status, stderr)."""
    monkeypatch.setattr(sys, "argv", ["lettuce-mj", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    return exit_info.value.code or 0, capsys.readouterr().err


def test_cli_new_writes_a_valid_layout_and_rejects_bad_input(tmp_path, monkeypatch, capsys):
    output = tmp_path / "bed.json"
    args = ("layout", "new", "--kind", "random", "--seed", "3", "--count", "12", "-o", str(output))
    status, err = lettuce_mj(monkeypatch, capsys, *args)
    assert status == 0, err
    assert len(load_layout(output).plants) == 12

    status, err = lettuce_mj(monkeypatch, capsys, *args)
    assert status == 2 and "--overwrite" in err

    bad = tmp_path / "bad.json"
    args = ("layout", "new", "--species", "butterhead,kale", "-o", str(bad))
    status, err = lettuce_mj(monkeypatch, capsys, *args)
    assert status == 2
    assert "kale" in err and err.count("\n") == 1
    assert not bad.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bed.json"]

    document = json.loads(output.read_text())
    document["plants"][3]["size"] = -2
    bad.write_text(json.dumps(document))
    status, err = lettuce_mj(monkeypatch, capsys, "layout", "check", str(bad))
    assert status == 2 and "plants[3].size" in err


def test_generators_refuse_a_spacing_no_plant_fits():
    with pytest.raises(LayoutError, match="does not fit in 30 mm"):
        grid_layout(seed=0, spacing_mm=30.0)


def test_missing_layout_file_names_the_fix(tmp_path):
    from lettuce_mj.beds.layout import LayoutError, load_layout

    with pytest.raises(LayoutError, match="does not exist; make one with `lettuce-mj layout new"):
        load_layout(tmp_path / "nope.json")


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: random_layout(0, min_spacing_mm=0), "min_spacing_mm=0: must be a finite number > 0"),
        (lambda: random_layout(0, min_spacing_mm=-5), "min_spacing_mm=-5: must be"),
        (lambda: rows_layout(0, jitter_mm=float("nan")), "jitter_mm=nan: must be a finite number >= 0"),
        (lambda: grid_layout(0, spacing_mm=float("inf")), "spacing_mm=inf"),
        (lambda: grid_layout(0, columns=0), "columns=0"),
    ],
)
def test_generators_reject_degenerate_arguments(make, message):
    with pytest.raises(LayoutError, match=message):
        make()


def test_overlaps_of_a_quarter_million_plants_are_checked_in_bounded_memory():
    """The pairwise check was O(n^2) in memory: 250k plants needed 500 GB."""
    side = 500
    plants = tuple(
        Plant("butterhead", x_mm=float(x), y_mm=float(y), age_days=10.0, size=0.85)
        for x in range(0, 300 * side, 300)
        for y in range(0, 300 * side, 300)
    )
    check_overlaps(plants)  # 300 mm apart: none touch
    moved = replace(plants[7], x_mm=plants[6].x_mm + 10.0, y_mm=plants[6].y_mm)
    clash = (*plants[:7], moved, *plants[8:])
    with pytest.raises(LayoutError, match=r"plants\[7\].*overlaps plants\[6\]"):
        check_overlaps(clash)


@pytest.mark.parametrize("version", [True, 1.0, "1"])
def test_the_schema_version_must_be_the_integer(version):
    document = small_layout()
    document["version"] = version
    rejected(document, "layout.version: this lettuce-mj reads version 1")


def test_a_bed_too_large_to_render_is_rejected_by_check():
    document = small_layout()
    document["bed"] = {"size_mm": [200_000.0, 1150.0]}
    rejected(document, r"bed.size_mm\[0\]: 200000.0 is outside \[1, 100000\]")


def test_unreadable_layout_paths_name_the_problem(tmp_path):
    (tmp_path / "latin1.json").write_bytes('{"name": "Gärtnerei"}'.encode("latin-1"))
    with pytest.raises(LayoutError, match=r"latin1.json: not a UTF-8 text file"):
        load_layout(tmp_path / "latin1.json")
    with pytest.raises(LayoutError, match="is a folder; give the path of a layout .json file"):
        load_layout(tmp_path)


@pytest.mark.parametrize("suffix", [".glb", ".ply"])
def test_a_bed_exports_to_glb_and_ply_with_every_plant(tmp_path, suffix, monkeypatch, capsys):
    import trimesh

    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    layout = save_layout(grid_layout(4, columns=3, rows=2), tmp_path / "bed.json")
    output = tmp_path / f"bed{suffix}"
    monkeypatch.setattr(sys, "argv", ["lettuce-mj", "layout", "export", str(layout), "-o", str(output)])
    with pytest.raises(SystemExit) as exit_info:
        main()
    assert exit_info.value.code in (0, None), capsys.readouterr().err
    loaded = load_layout(layout)
    if suffix == ".glb":
        scene = trimesh.load(output)
        plants = sorted(name for name in scene.geometry if name.startswith("plant_"))
        assert plants == [f"plant_{i}" for i in range(6)] and "soil" in scene.geometry
        for index, plant in enumerate(loaded.plants):
            geometry = scene.geometry[f"plant_{index}"]
            assert geometry.metadata["species"] == plant.species
            centre = geometry.vertices[:, :2].mean(axis=0) * 1000
            assert np.hypot(*(centre - [plant.x_mm, plant.y_mm])) < 40  # the rosette around its stem
    else:
        vertices = trimesh.load(output, process=False).metadata["_ply_raw"]["vertex"]["data"]
        assert sorted(set(vertices["plant"].tolist())) == [-1, 0, 1, 2, 3, 4, 5]


def test_a_bed_export_refuses_another_format(tmp_path):
    from lettuce_mj.beds.bed_export import export_bed

    with pytest.raises(ValueError, match=r"bed.obj: export to .glb, .ply, .sdf"):
        export_bed(
            load_layout(save_layout(grid_layout(1, columns=1, rows=1), tmp_path / "b.json")),
            tmp_path / "bed.obj",
        )
    assert not (tmp_path / "bed.obj").exists()
