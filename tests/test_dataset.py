"""Scan stores: lazy reading, clear errors for damaged stores, the image-folder export and loader."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from lettuce_mj.beds.layout_generators import grid_layout
from lettuce_mj.datasets.dataset import DatasetError, create_dataset, open_dataset, verify_dataset
from lettuce_mj.datasets.export import ExportError, export_folder, load_image_folder
from lettuce_mj.datasets.grid import Grid
from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    source = SceneSource(grid_layout(5, columns=2, rows=2, spacing_mm=150.0).to_dict())
    path = tmp_path_factory.mktemp("store") / "scan.zarr"
    scan(
        path,
        source,
        ScanConfig(grid=Grid(20.0, 240.0, 340.0), channels=("gray", "depth"), chunk_len=10),
        progress=False,
    )
    return path


@pytest.fixture
def damaged(store, tmp_path):
    """A fresh copy of the store to break."""
    return shutil.copytree(store, tmp_path / "copy.zarr")


def tree_bytes(root):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_a_store_opens_lazily_and_verifies(store):
    dataset = open_dataset(store)
    assert dataset.channels == ("gray", "depth") and len(dataset) == 36 and dataset.complete
    assert dataset.gray.shape == (36, 64, 64) and dataset.gray.chunks == (10, 64, 64)
    assert dataset.images["depth"].dtype == np.float32
    loaded = dataset.load(("gray", "depth"))
    np.testing.assert_array_equal(loaded.gray[7], dataset.read("gray", np.array([7]))[0])
    assert 0.2 < float(loaded.images["depth"].min()) < 0.45  # metres to the bed or a plant
    assert dataset.layout_json() is not None and json.loads(dataset.layout_json())["plants"]
    assert {"mujoco", "numpy", "zarr", "python"} <= set(dataset.metadata["versions"])
    assert str(verify_dataset(store)).endswith("OK")


def test_a_missing_positions_array_is_named(damaged):
    shutil.rmtree(damaged / "positions_mm")
    with pytest.raises(DatasetError, match="'positions_mm' array is missing"):
        open_dataset(damaged)


def test_a_deleted_chunk_file_is_a_truncated_store(damaged):
    next(p for p in sorted((damaged / "gray" / "c").rglob("*")) if p.is_file()).unlink()
    with pytest.raises(DatasetError, match=r"chunk\(s\) marked done have no file.*'gray'.*truncated"):
        open_dataset(damaged)


def test_a_corrupted_chunk_fails_verify(damaged):
    chunk = next(p for p in sorted((damaged / "depth" / "c").rglob("*")) if p.is_file())
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    open_dataset(damaged)  # images are read lazily: opening still works
    with pytest.raises(DatasetError, match="reading array 'depth' failed"):
        verify_dataset(damaged)


def test_a_truncated_metadata_file_or_wrong_version_is_reported(damaged, tmp_path):
    root = damaged / "zarr.json"
    text = root.read_text()
    document = json.loads(text)
    document["attributes"]["lettuce_mj_scan"]["format_version"] = 99
    root.write_text(json.dumps(document))
    with pytest.raises(DatasetError, match="format version 99; this lettuce-mj reads version 1"):
        open_dataset(damaged)
    root.write_text(text[: len(text) // 2])
    with pytest.raises(DatasetError, match="zarr.json is unreadable|not a Zarr v3 store"):
        open_dataset(damaged)
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="not a Zarr v3 store"):
        open_dataset(tmp_path / "empty")
    with pytest.raises(DatasetError, match="not a directory"):
        open_dataset(tmp_path / "absent.zarr")


def test_an_unfinished_scan_is_refused_unless_asked_for(damaged):
    (damaged / "done" / "c" / "2").unlink()
    with pytest.raises(DatasetError, match=r"unfinished scan \(3 of 4 chunks done\).*--resume"):
        open_dataset(damaged)
    assert open_dataset(damaged, require_complete=False).done_chunks().tolist() == [True, True, False, True]


def test_the_folder_export_round_trips(store, tmp_path):
    dataset = open_dataset(store)
    output = export_folder(store, tmp_path / "images", progress=False)
    names = sorted(p.name for p in output.iterdir())
    assert len(names) == 36 and "x240_y260.jpeg" in names and "x340_y340.jpeg" in names

    loaded = load_image_folder(output)
    np.testing.assert_array_equal(loaded.positions_mm, dataset.positions_mm)
    error = np.abs(loaded.gray.astype(int) - dataset.read("gray", slice(None)).astype(int))
    assert error.mean() < 2.0 and error.max() <= 16  # JPEG quality 95 on textured soil: about 1.1 and 11
    assert load_image_folder(output, size=(32, 32)).gray.shape == (36, 32, 32)


def test_the_export_of_a_grid_off_whole_millimetres_names_its_spacing_and_origin(tmp_path):
    grid = Grid(12.5, 0.0, 25.0, 10.0, 35.0)  # 3 x 3, y from 10 mm
    dataset = create_dataset(tmp_path / "fine.zarr", grid, {"gray": (4, 4)}, {}, 9)
    dataset.write_chunk(0, grid.positions_mm(), {"gray": np.zeros((9, 4, 4), np.uint8)})
    with pytest.raises(ExportError, match=r"whole, non-negative mm .* spacing 12.5 mm from \(0.0, 10.0\) mm"):
        export_folder(open_dataset(dataset.path), tmp_path / "images", progress=False)
    assert not (tmp_path / "images").exists()


def test_the_export_refuses_to_replace_other_files(store, tmp_path):
    target = tmp_path / "images"
    target.mkdir()
    (target / "readme.txt").write_text("mine")
    before = tree_bytes(target)
    with pytest.raises(ExportError, match="not empty; pass --overwrite"):
        export_folder(store, target, progress=False)
    with pytest.raises(ExportError, match="refusing to overwrite"):
        export_folder(store, target, overwrite=True, progress=False)
    assert tree_bytes(target) == before
    assert not list(tmp_path.glob(".images.partial*"))


def test_an_export_removes_the_staging_folder_a_killed_export_left(store, tmp_path):
    stale = tmp_path / ".images.partial-4242"  # a killed export's half-written images
    stale.mkdir()
    (stale / "x000_y000.jpeg").write_bytes(b"half")
    export_folder(store, tmp_path / "images", progress=False)
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".images")]  # nor its lock


def test_verify_of_a_store_with_several_damaged_chunks_is_one_line(damaged):
    for chunk in sorted(p for p in (damaged / "gray" / "c").rglob("*") if p.is_file())[:3]:
        data = bytearray(chunk.read_bytes())
        data[len(data) // 2] ^= 0xFF
        chunk.write_bytes(bytes(data))
    command = [
        sys.executable,
        "-c",
        "from lettuce_mj.cli.main import main; main()",
        "scan",
        "verify",
        str(damaged),
    ]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "reading array 'gray' failed" in result.stderr and "--resume after deleting it" in result.stderr


def test_xarray_opens_a_scan_and_selects_images_by_position(store):
    xr = pytest.importorskip("xarray")
    ds = xr.open_zarr(store, consolidated=False).set_index(position=("y", "x"))
    dataset = open_dataset(store)
    index = int(np.flatnonzero((dataset.positions_mm == [300.0, 260.0]).all(axis=1))[0])
    np.testing.assert_array_equal(
        ds.gray.sel(x=300.0, y=260.0), dataset.read("gray", slice(index, index + 1))[0]
    )
    assert ds.depth.attrs["units"] == "m" and ds.x.attrs["units"] == "mm"
    assert ds.depth.mean("position").dims == ("row", "column")


def test_xarray_opens_a_fresh_store_without_a_warning(store):
    xr = pytest.importorskip("xarray")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = xr.open_zarr(store)
    assert ds.gray.shape[1:] == (64, 64)


def test_xarray_plots_a_camera_image_as_seen(store):
    xr = pytest.importorskip("xarray")
    import matplotlib

    matplotlib.use("Agg")
    image = xr.open_zarr(store).gray.isel(position=0)
    rows = image.row.values
    assert rows[0] == 0 and np.all(np.diff(rows) < 0)  # row 0, the image's top, has the largest value
    axes = image.plot()
    bottom, top = axes.axes.get_ylim()
    assert top > bottom and abs(top - rows[0]) < abs(bottom - rows[0])  # row 0 is drawn at the top


def test_the_nearest_image_to_a_position_is_one_documented_selection(store):
    xr = pytest.importorskip("xarray")
    ds = xr.open_zarr(store).set_index(position=("y", "x")).unstack("position")
    dataset = open_dataset(store)
    index = int(np.flatnonzero((dataset.positions_mm == [300.0, 260.0]).all(axis=1))[0])
    nearest = ds.gray.sel(x=303.0, y=257.0, method="nearest")
    np.testing.assert_array_equal(nearest, dataset.read("gray", slice(index, index + 1))[0])
