"""`lettuce-mj scan import`: recorded photos into a scan store (real files, OpenCV, Zarr, runs)."""

from __future__ import annotations

import csv
import json
import shutil
import struct
import subprocess
import sys
import tracemalloc
import warnings
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from lettuce_mj.beds.layout_generators import grid_layout
from lettuce_mj.cli.main import main
from lettuce_mj.datasets.dataset import create_dataset, open_dataset, verify_dataset
from lettuce_mj.datasets.export import export_folder, image_name
from lettuce_mj.datasets.grid import Grid
from lettuce_mj.datasets.import_photos import import_photos
from lettuce_mj.datasets.photo_grid import photo_grid
from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan

LETTUCE_MJ = [sys.executable, "-c", "from lettuce_mj.cli.main import main; main()"]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A 6 x 6 scan of a small bed, every 20 mm: gray 64x64."""
    source = SceneSource(grid_layout(5, columns=2, rows=2, spacing_mm=150.0).to_dict())
    path = tmp_path_factory.mktemp("store") / "scan.zarr"
    scan(path, source, ScanConfig(grid=Grid(20.0, 240.0, 340.0)), progress=False)
    return path


@pytest.fixture
def cli(capsys, monkeypatch):
    """Run ``lettuce-mj ARGS`` in this process (its real entry point): (exit status, stdout, stderr)."""

    def run(*args: object) -> tuple[int, str, str]:
        monkeypatch.setattr(sys, "argv", ["lettuce-mj", *map(str, args)])
        with pytest.raises(SystemExit) as exit:
            main()
        captured = capsys.readouterr()
        return exit.value.code, captured.out, captured.err

    return run


def png_folder(dataset_path: Path, folder: Path) -> Path:
    """The store's gray images as `scan export --image-format png` writes them (lossless)."""
    return export_folder(dataset_path, folder, image_format="png", progress=False)


def test_scan_export_then_import_gives_the_positions_and_the_exported_pixels(store, tmp_path, cli):
    exported, imported = tmp_path / "photos", tmp_path / "imported.zarr"
    assert cli("scan", "export", store, "-o", exported)[0] == 0
    status, out, _ = cli("scan", "import", exported, "-o", imported, "--no-progress")
    assert status == 0
    assert "36 photos (gray) on a 20 mm grid, 6 x 6 (x by y) over x 240..340 mm and y 240..340 mm" in out
    original, result = open_dataset(store), open_dataset(imported)
    np.testing.assert_array_equal(result.positions_mm, original.positions_mm)
    assert result.metadata["grid"] == original.metadata["grid"] and result.channels == ("gray",)
    gray = result.read("gray", slice(None))
    for (x, y), image in zip(result.positions_mm, gray, strict=True):  # exactly what the files hold
        np.testing.assert_array_equal(
            image, cv2.imread(str(exported / image_name(x, y)), cv2.IMREAD_GRAYSCALE)
        )
    error = np.abs(gray.astype(int) - original.read("gray", slice(None)).astype(int))
    assert error.mean() < 2.0 and error.max() <= 16  # the export's JPEG (quality 95), as test_dataset states
    assert str(verify_dataset(imported)).endswith("OK")


def test_a_png_folder_round_trips_a_store_exactly(store, tmp_path):
    imported = import_photos(
        png_folder(store, tmp_path / "photos"), tmp_path / "imported.zarr", progress=False
    )
    original = open_dataset(store)
    np.testing.assert_array_equal(imported.positions_mm, original.positions_mm)
    np.testing.assert_array_equal(imported.read("gray", slice(None)), original.read("gray", slice(None)))
    assert imported.grid == original.grid and imported.metadata["photos"]["count"] == 36


def test_a_replay_run_on_an_imported_store_gives_the_original_s_metrics(tmp_path):
    from agent.runs.config import RunConfig, with_overrides
    from agent.runs.run import start_run

    source = SceneSource(grid_layout(3, columns=3, rows=3, spacing_mm=220.0).to_dict())
    original = scan(tmp_path / "bed.zarr", source, ScanConfig(grid=Grid(50.0, 0.0, 750.0)), progress=False)
    imported = import_photos(
        png_folder(original.path, tmp_path / "photos"), tmp_path / "photos.zarr", progress=False
    )
    metrics = {}
    for dataset in (original, imported):
        values = {
            "simulator.kind": "replay",
            "simulator.dataset": str(dataset.path),
            "simulator.spacing_mm": 100.0,
            "cae.start": "random",  # seeded random weights: no CAE to train
            "iterations": 60,
        }
        run_dir = tmp_path / f"run-{dataset.path.stem}"
        start_run(with_overrides(RunConfig(), values), run_dir, progress=False)
        with np.load(run_dir / "metrics.npz") as data:
            metrics[dataset.path.stem] = {key: data[key] for key in data.files}
    first, second = metrics["bed"], metrics["photos"]
    assert first.keys() == second.keys() and len(first["eval_forward_mse"]) >= 2
    for key in first:
        np.testing.assert_array_equal(first[key], second[key], err_msg=key)


def rectangular_photos(folder: Path) -> dict[tuple[int, int], np.ndarray]:
    """Gray 64x64 PNGs named as `scan export` names them, every 100 mm over x 0..600 and y 0..300
    mm (7 x 4 positions), each its own noise: position -> image."""
    folder.mkdir()
    rng = np.random.default_rng(3)
    photos = {}
    for x in range(0, 601, 100):
        for y in range(0, 301, 100):
            photos[x, y] = rng.integers(0, 256, (64, 64), dtype=np.uint8)
            assert cv2.imwrite(str(folder / image_name(x, y, "png")), photos[x, y])
    return photos


def test_a_rectangular_photo_grid_imports_and_replays_the_nearest_photo_near_each_corner(tmp_path, cli):
    from lettuce_mj.datasets.replay import ReplaySimulator

    photos = rectangular_photos(tmp_path / "photos")
    output = tmp_path / "photos.zarr"
    status, out, err = cli("scan", "import", tmp_path / "photos", "-o", output, "--no-progress")
    assert status == 0, err
    assert "28 photos (gray) on a 100 mm grid, 7 x 4 (x by y) over x 0..600 mm and y 0..300 mm" in out
    dataset = open_dataset(output)
    assert dataset.grid == Grid(100.0, 0.0, 600.0, 0.0, 300.0) and dataset.grid.shape == (4, 7)
    np.testing.assert_array_equal(dataset.positions_mm, dataset.grid.positions_mm())
    assert str(verify_dataset(output)).endswith("OK")
    near_corners = {
        (4.0, 3.0): (0, 0),
        (596.0, 2.0): (600, 0),
        (3.0, 297.0): (0, 300),
        (598.0, 296.0): (600, 300),
    }
    with ReplaySimulator(output) as replay, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for position, corner in near_corners.items():
            np.testing.assert_array_equal(replay.render_at(*position).gray[0], photos[corner])
        np.testing.assert_array_equal(replay.render_at(690.0, 120.0).gray[0], photos[600, 100])
        assert not caught  # within one spacing of the recording on x: no warning
        np.testing.assert_array_equal(replay.render_at(290.0, 420.0).gray[0], photos[300, 300])
        assert replay.sampling_report()["outside_recording"] == 1
    assert len(caught) == 1 and "the recording covers x 0..600, y 0..300 mm" in str(caught[0].message)


def test_an_agent_run_replays_a_rectangular_import_and_counts_the_samples_beyond_it(tmp_path):
    from agent.runs.config import RunConfig, with_overrides
    from agent.runs.run import start_run

    rectangular_photos(tmp_path / "photos")
    dataset = import_photos(tmp_path / "photos", tmp_path / "photos.zarr", progress=False)
    values = {
        "simulator.kind": "replay",
        "simulator.dataset": str(dataset.path),
        "simulator.spacing_mm": 100.0,
        "cae.start": "random",
        "goals.count": 9,
        "data.test_size": 10,
        "iterations": 30,
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the moves past y = 300 mm: counted below
        start_run(with_overrides(RunConfig(), values), tmp_path / "run", progress=False)
    with np.load(tmp_path / "run" / "metrics.npz") as metrics:
        samples = metrics["sample_position_mm"]
    nearest = np.linalg.norm(samples[:, None] - dataset.positions_mm[None], axis=2).min(axis=1)
    beyond = int(np.count_nonzero(nearest > 100.0 + 1e-6))  # more than a spacing from every photo
    sampling = json.loads((tmp_path / "run" / "summary.json").read_text())["sampling_this_session"]
    assert sampling["grid_spacing_mm"] == 100.0 and beyond > 0
    assert sampling["outside_recording"] == beyond  # the start at home is inside


def test_a_rectangular_grid_keeps_the_origin_and_count_of_each_axis():
    x, y = np.meshgrid(100.0 + 20.0 * np.arange(4), 35.0 + 20.0 * np.arange(3))
    positions = np.stack([x.ravel(), y.ravel()], axis=1)
    positions[:, 1] += np.random.default_rng(0).uniform(-0.004, 0.004, len(positions))  # logged positions
    order = np.random.default_rng(1).permutation(len(positions))
    grid, photo_at = photo_grid(positions[order], [f"photo {i}" for i in order], tolerance_mm=0.01)
    assert grid == Grid(20.0, 100.0, 160.0, 35.0, 75.0) and grid.shape == (3, 4)
    np.testing.assert_array_equal(order[photo_at], np.arange(len(positions)))  # y-major, as taken


def test_a_csv_places_colour_jpegs_of_several_sizes_resized_with_gray_derived(tmp_path, cli):
    folder = tmp_path / "photos"
    folder.mkdir()
    rng = np.random.default_rng(0)
    sizes = [(90, 120), (120, 90), (48, 64), (200, 150)]
    rows, files = [], {}
    for index, (ix, iy) in enumerate((ix, iy) for iy in range(3) for ix in range(3)):
        height, width = sizes[index % len(sizes)]
        photo = cv2.GaussianBlur(rng.integers(0, 256, (height, width, 3), dtype=np.uint8), (9, 9), 3)
        name = f"IMG_{index:04d}.JPG"
        assert cv2.imwrite(str(folder / name), photo, [cv2.IMWRITE_JPEG_QUALITY, 90])
        x, y = 100 + 12.5 * ix, 100 + 12.5 * iy
        rows.append([name, f"{x + (0.004 if index == 4 else 0):.3f}", f"{y:.3f}"])  # within the tolerance
        files[(x, y)] = folder / name
    rng.shuffle(rows)
    positions = tmp_path / "positions.csv"
    with open(positions, "w", newline="") as stream:
        csv.writer(stream).writerows([["file", "x", "y"], *rows])
    output = tmp_path / "photos.zarr"
    sizes = ["--gray-size", 32, "--rgb-size", "24x40"]
    status, out, err = cli(
        "scan",
        "import",
        folder,
        "--positions",
        positions,
        "-o",
        output,
        *sizes,
        "--no-progress",
        "--mixed-sizes",
    )
    assert status == 0 and "9 photos (gray, rgb) on a 12.5 mm grid" in out, err
    dataset = open_dataset(output)
    assert dataset.channels == ("gray", "rgb") and dataset.metadata["grid"]["spacing_mm"] == 12.5
    assert dataset.gray.shape == (9, 32, 32) and dataset.images["rgb"].shape == (9, 24, 40, 3)
    np.testing.assert_array_equal(dataset.positions_mm, Grid(12.5, 100.0, 125.0).positions_mm())
    for index, (x, y) in enumerate(dataset.positions_mm):
        photo = cv2.imread(str(files[(x, y)]), cv2.IMREAD_COLOR)
        gray = cv2.resize(cv2.cvtColor(photo, cv2.COLOR_BGR2GRAY), (32, 32), interpolation=cv2.INTER_AREA)
        rgb = cv2.resize(cv2.cvtColor(photo, cv2.COLOR_BGR2RGB), (40, 24), interpolation=cv2.INTER_AREA)
        np.testing.assert_array_equal(dataset.read("gray", np.array([index]))[0], gray)
        np.testing.assert_array_equal(dataset.read("rgb", np.array([index]))[0], rgb)


def test_a_large_import_holds_a_few_chunks_of_images_at_a_time(store, tmp_path):
    """36 photos stored at 2048x2048 (144 MiB) in chunks of 2 (8 MiB): the import holds a few chunks."""
    photos = png_folder(store, tmp_path / "photos")
    tracemalloc.start()
    try:
        dataset = import_photos(photos, tmp_path / "large.zarr", gray_size=(2048, 2048), progress=False)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert dataset.nchunks == 18 and dataset.gray.shape == (36, 2048, 2048)
    assert peak < 144 * 2**20 / 4, f"peak {peak / 2**20:.1f} MiB"
    assert str(verify_dataset(dataset.path)).endswith("OK")


def write_csv(folder: Path, rows: list[list[str]]) -> list[str]:
    """``--positions`` of a CSV of ``rows`` beside ``folder``."""
    path = folder.parent / "positions.csv"
    with open(path, "w", newline="") as stream:
        csv.writer(stream).writerows(rows)
    return ["--positions", str(path)]


def named_rows(folder: Path) -> list[list[str]]:
    """file,x,y rows for the photos of ``folder`` (x{XXX}_y{YYY}.png), sorted by name."""
    return [[p.name, p.name[1:4], p.name[6:9]] for p in sorted(folder.iterdir())]


def a_csv_row_naming_a_missing_file(folder: Path) -> list[str]:
    return write_csv(folder, [*named_rows(folder), ["gone.png", "40", "0"]])


def two_files_at_one_position(folder: Path) -> list[str]:
    shutil.copy(folder / "x260_y280.png", folder / "x260_y280.jpeg")
    return []


def two_csv_rows_at_one_position(folder: Path) -> list[str]:
    rows = named_rows(folder)
    return write_csv(folder, [["file", "x", "y"], *rows[:-1], [rows[-1][0], "240", "240"]])


def a_corrupt_image(folder: Path) -> list[str]:
    (folder / "x280_y300.png").write_bytes(b"not an image")
    return []


def a_truncated_image_in_the_last_chunk(folder: Path) -> list[str]:
    path = folder / "x340_y340.png"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return ["--gray-size", "1024"]  # chunks of 8 photos: four chunks are written before it


def a_file_named_in_no_convention(folder: Path) -> list[str]:
    (folder / "notes.txt").write_text("taken on a sunny day")
    return []


def a_photo_off_the_grid(folder: Path) -> list[str]:
    shutil.copy(folder / "x260_y280.png", folder / "x270_y280.png")
    return []


def a_grid_point_without_a_photo(folder: Path) -> list[str]:
    (folder / "x300_y240.png").unlink()
    return []


def a_rectangle_without_a_corner(folder: Path) -> list[str]:
    for path in [*folder.glob("*_y340.png"), folder / "x340_y320.png"]:
        path.unlink()
    return []


def other_spacings_on_x_and_y(folder: Path) -> list[str]:
    for y in (260, 300, 340):
        for path in folder.glob(f"*_y{y}.png"):
            path.unlink()
    return []


def a_gray_photo_after_a_colour_one(folder: Path) -> list[str]:
    first = folder / "x240_y240.png"
    assert cv2.imwrite(str(first), cv2.imread(str(first), cv2.IMREAD_COLOR))  # gray levels, in colour
    return []


def a_csv_position_that_is_not_a_number(folder: Path) -> list[str]:
    return write_csv(folder, [["x240_y240.png", "24O", "240"]])


def png_claiming(width: int, height: int) -> bytes:
    """A small PNG file whose header claims a gray image of ``width`` x ``height`` (a bomb's header)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)  # 8-bit gray
    rows = zlib.compress(bytes(width + 1) * 4)  # the first rows of zeros; the rest missing
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", rows) + chunk(b"IEND", b"")


def a_photo_of_25000x25000_pixels(folder: Path) -> list[str]:
    (folder / "x280_y300.png").write_bytes(png_claiming(25000, 25000))
    return []


def photos_of_two_sizes(folder: Path) -> list[str]:
    assert cv2.imwrite(str(folder / "x300_y260.png"), np.zeros((48, 80), np.uint8))
    return []


def an_outside_photo(folder: Path) -> Path:
    """A copy of one of the photos in a folder beside ``folder``."""
    (folder.parent / "secret").mkdir(exist_ok=True)
    return shutil.copy(folder / "x340_y340.png", folder.parent / "secret" / "private.png")


def a_csv_row_leaving_the_folder(folder: Path) -> list[str]:
    an_outside_photo(folder)
    return write_csv(folder, [*named_rows(folder)[:-1], ["../secret/private.png", "340", "340"]])


def a_csv_row_with_an_absolute_path(folder: Path) -> list[str]:
    outside = an_outside_photo(folder)
    return write_csv(folder, [*named_rows(folder)[:-1], [str(outside), "340", "340"]])


def a_link_out_of_the_folder(folder: Path) -> list[str]:
    outside = an_outside_photo(folder)
    (folder / "x340_y340.png").unlink()
    (folder / "x340_y340.png").symlink_to(outside)
    return []


def a_latin1_csv(folder: Path) -> list[str]:
    rows = [",".join(row) for row in named_rows(folder)]
    rows[2] = "r\u00e9colte.png,280,240"  # in Latin-1: a byte that is not UTF-8
    path = folder.parent / "positions.csv"
    path.write_bytes("\n".join(rows).encode("latin-1"))
    return ["--positions", str(path)]


def a_csv_row_far_from_the_others(folder: Path) -> list[str]:
    rows = named_rows(folder)
    shutil.copy(folder / "x340_y340.png", folder / "stray.png")
    return write_csv(folder, [*rows, ["stray.png", "1e9", "240"]])  # a 50-million-point grid


# what breaks the input -> what the one line must name, and the fix it must give
BAD_INPUTS = {
    a_csv_row_naming_a_missing_file: (["positions.csv row 37", "gone.png"], "fix the file name in the CSV"),
    two_files_at_one_position: (["x260_y280.jpeg", "x260_y280.png"], "keep one of them"),
    two_csv_rows_at_one_position: (
        ["positions.csv row 2 (", "x240_y240.png", "positions.csv row 37 (", "x340_y340.png"],
        "keep one of them",
    ),
    a_corrupt_image: (["x280_y300.png", "not a readable image"], "replace it with an intact copy"),
    a_truncated_image_in_the_last_chunk: (["x340_y340.png", "not a readable image"], "intact copy"),
    a_file_named_in_no_convention: (["notes.txt", "matches no photo convention"], "--positions"),
    a_photo_off_the_grid: (["x270_y280.png", "off the 20 mm grid"], "fix its position or remove it"),
    a_grid_point_without_a_photo: (["no photo at (300, 240) mm"], "add the photos taken there"),
    a_rectangle_without_a_corner: (
        ["grid over x 240..340 mm and y 240..320 mm has no photo at (340, 320) mm"],
        "add the photos taken there",
    ),
    other_spacings_on_x_and_y: (["20 mm apart on x and 40 mm on y"], "import every other row or column"),
    a_gray_photo_after_a_colour_one: (["x260_y240.png is a gray photo"], "--channels gray"),
    a_csv_position_that_is_not_a_number: (["positions.csv row 1: x = '24O'"], "fix the row"),
    a_photo_of_25000x25000_pixels: (["x280_y300.png", "25000x25000 pixels", "50,000,000"], "--max-pixels"),
    photos_of_two_sizes: (["x300_y260.png is 80x48 pixels", "x240_y240.png", "64x64"], "--mixed-sizes"),
    a_csv_row_leaving_the_folder: (
        ["positions.csv row 36", "../secret/private.png", "outside the folder"],
        "copy the photo into the folder",
    ),
    a_csv_row_with_an_absolute_path: (
        ["positions.csv row 36", "secret/private.png", "outside the folder"],
        "copy the photo into the folder",
    ),
    a_link_out_of_the_folder: (["x340_y340.png", "outside the folder"], "copy the photo into the folder"),
    a_latin1_csv: (["positions.csv", "line 3", "not UTF-8"], "save it as UTF-8"),
    a_csv_row_far_from_the_others: (
        ["positions.csv row 37", "stray.png", "at (1e+09, 240) mm"],
        "fix its position or remove it",
    ),
}


@pytest.mark.parametrize("break_input", BAD_INPUTS, ids=lambda f: f.__name__)
def test_bad_input_is_one_line_naming_the_file_exit_2_and_no_store(store, tmp_path, cli, break_input):
    photos = png_folder(store, tmp_path / "photos")
    named, fix = BAD_INPUTS[break_input]
    extra = break_input(photos)
    output = tmp_path / "out.zarr"
    before = sorted(p.name for p in tmp_path.iterdir())
    status, out, err = cli("scan", "import", photos, "-o", output, "--no-progress", *extra)
    assert status == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert all(name in err for name in named) and fix in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no store, no lock file


@pytest.mark.parametrize(
    "leave_the_folder",
    [a_csv_row_leaving_the_folder, a_csv_row_with_an_absolute_path, a_link_out_of_the_folder],
)
def test_a_file_outside_the_folder_is_refused_alike_whether_it_exists_or_not(
    store, tmp_path, cli, leave_the_folder
):
    """The error must not tell a caller whether a file outside the folder exists."""
    photos = png_folder(store, tmp_path / "photos")
    extra = leave_the_folder(photos)
    errors = []
    for _ in range(2):
        status, _, err = cli("scan", "import", photos, "-o", tmp_path / "out.zarr", "--no-progress", *extra)
        assert status == 2 and "outside the folder" in err, err
        errors.append(err)
        (tmp_path / "secret" / "private.png").unlink(missing_ok=True)
    assert errors[0] == errors[1]


def test_the_pixel_bound_and_the_one_size_rule_give_way_to_their_options(store, tmp_path, cli):
    photos = png_folder(store, tmp_path / "photos")
    photos_of_two_sizes(photos)
    command = ["scan", "import", photos, "-o", tmp_path / "out.zarr", "--no-progress"]
    status, _, err = cli(*command, "--max-pixels", 4095)
    assert status == 2 and "x240_y240.png is 64x64 pixels (4,096), more than --max-pixels 4,095" in err, err
    status, _, err = cli(*command, "--max-pixels", 4096)
    assert status == 2 and "--mixed-sizes" in err, err
    status, out, err = cli(*command, "--max-pixels", 4096, "--mixed-sizes")
    assert status == 0 and "36 photos (gray)" in out, err
    assert open_dataset(tmp_path / "out.zarr").gray.shape == (36, 64, 64)


def test_an_existing_output_is_kept_without_overwrite_and_replaced_with_it(store, tmp_path):
    photos = png_folder(store, tmp_path / "photos")
    output = shutil.copytree(store, tmp_path / "out.zarr")
    before = {p: p.read_bytes() for p in output.rglob("*") if p.is_file()}
    result = subprocess.run(
        [*LETTUCE_MJ, "scan", "import", str(photos), "-o", str(output)], capture_output=True, text=True
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert f"output {output} exists; pass --overwrite" in result.stderr
    assert {p: p.read_bytes() for p in output.rglob("*") if p.is_file()} == before
    good = (photos / "x300_y300.png").read_bytes()
    (photos / "x300_y300.png").write_bytes(good[:100])
    with pytest.raises(ValueError, match="x300_y300.png is not a readable image"):
        import_photos(photos, output, overwrite=True, progress=False)
    assert {p: p.read_bytes() for p in output.rglob("*") if p.is_file()} == before  # the old store stays
    (photos / "x300_y300.png").write_bytes(good)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="refusing to overwrite .*other: it is not a scan store"):
        import_photos(photos, tmp_path / "other", overwrite=True, progress=False)
    replaced = import_photos(photos, output, gray_size=(32, 32), overwrite=True, progress=False)
    assert replaced.gray.shape == (36, 32, 32) and "photos" in open_dataset(output).metadata
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other", "out.zarr", "photos"]  # no lock files


def test_an_imported_store_opens_in_the_viewer_on_the_bare_gantry(store, tmp_path):
    from rrd_reading import read_recording
    from typer.testing import CliRunner

    from lettuce_mj.cli.main import app

    imported = import_photos(
        png_folder(store, tmp_path / "photos"), tmp_path / "imported.zarr", progress=False
    )
    path = tmp_path / "imported.rrd"
    result = CliRunner().invoke(app, ["view", imported.path.as_posix(), "--rerun", f"save:{path}"])
    assert result.exit_code == 0, result.output
    entities = read_recording(path)
    assert entities["world/camera"].rows["Transform3D"] == len(imported) == 36


def test_scan_run_takes_its_own_y_extent_and_the_store_replays_it(tmp_path, cli):
    """`scan run --y-low/--y-high`: a rendered 3 x 2 grid (x 0..200, y 400..500 mm), the same
    images as a square scan of those points."""
    output = tmp_path / "strip.zarr"
    grid = ("--spacing", 100, "--low", 0, "--high", 200, "--y-low", 400, "--y-high", 500)
    status, out, err = cli("scan", "run", output, *grid, "-j", "1", "--no-progress")
    assert status == 0, err
    dataset = open_dataset(output)
    assert dataset.grid == Grid(100.0, 0.0, 200.0, 400.0, 500.0) and dataset.grid.shape == (2, 3)
    np.testing.assert_array_equal(dataset.positions_mm, dataset.grid.positions_mm())
    square = tmp_path / "square.zarr"
    status, _, err = cli("scan", "run", square, "--spacing", 100, "--high", 500, "-j", "1", "--no-progress")
    assert status == 0, err
    full = open_dataset(square)
    rows = [int(np.flatnonzero(np.all(full.positions_mm == p, axis=1))[0]) for p in dataset.positions_mm]
    np.testing.assert_array_equal(dataset.read("gray", np.arange(6)), full.read("gray", np.array(rows)))


@pytest.mark.parametrize(
    "extension, parameters",
    [
        (".png", []),
        (".jpeg", []),
        (".jpeg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1]),
        (".jpeg", [cv2.IMWRITE_JPEG_RST_INTERVAL, 4]),
    ],
)
@pytest.mark.parametrize("shape", [(37, 91), (91, 37, 3)])
def test_the_size_read_from_a_photo_header_is_the_decoded_size(tmp_path, extension, parameters, shape):
    from lettuce_mj.datasets.photo_size import photo_size

    path = tmp_path / f"photo{extension}"
    assert cv2.imwrite(str(path), np.random.default_rng(0).integers(0, 256, shape, np.uint8), parameters)
    decoded = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert photo_size(path) == (decoded.shape[1], decoded.shape[0])
    data = path.read_bytes()
    path.write_bytes(data[:20])  # the header cut short
    assert photo_size(path) is None
    path.write_bytes(b"GIF89a" + data[6:])
    assert photo_size(path) is None


def test_a_jpeg_s_size_is_read_past_the_segments_before_its_frame_header(tmp_path):
    from lettuce_mj.datasets.photo_size import photo_size

    ok, jpeg = cv2.imencode(".jpg", np.zeros((30, 50, 3), np.uint8))
    exif = b"\xff\xe1" + (2 + 60000).to_bytes(2, "big") + bytes(60000)  # a large EXIF segment first
    path = tmp_path / "photo.jpg"
    path.write_bytes(jpeg.tobytes()[:2] + exif + b"\xff\xff" + jpeg.tobytes()[2:])  # and fill bytes
    assert ok and photo_size(path) == (50, 30)
    assert cv2.imread(str(path)).shape == (30, 50, 3)


def test_noisy_positions_of_a_large_scan_are_refused_without_a_quadratic_allocation():
    """24,964 positions logged with 2 mm of noise, beyond the 0.01 mm tolerance: nearly every
    one is a coordinate of its own, which a comparison of all pairs took 6.5 GB to place."""
    from lettuce_mj.datasets.photo_grid import PhotoGridError

    axis = 20.0 * np.arange(158)
    x, y = np.meshgrid(axis, axis)
    positions = np.stack([x.ravel(), y.ravel()], axis=1)
    positions += np.random.default_rng(0).uniform(-2.0, 2.0, positions.shape)
    tracemalloc.start()
    try:
        with pytest.raises(PhotoGridError, match="one spacing on both axes"):  # a grid it is not
            photo_grid(positions, [f"photo {i}" for i in range(len(positions))], tolerance_mm=0.01)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 100 * 2**20, f"peak {peak / 2**20:.0f} MiB"


@pytest.fixture
def colour_store(tmp_path):
    """A 2 x 2 store of known gray, rgb and depth images (one depth pixel missing)."""
    grid = Grid(100.0, 0.0, 100.0)
    rng = np.random.default_rng(8)
    images = {
        "gray": rng.integers(0, 256, (4, 8, 8), dtype=np.uint8),
        "rgb": rng.integers(0, 256, (4, 8, 8, 3), dtype=np.uint8),
        "depth": rng.uniform(0.2, 0.9, (4, 8, 8)).astype(np.float32),
    }
    images["depth"][0, 0, 0] = np.nan
    dataset = create_dataset(tmp_path / "colour.zarr", grid, dict.fromkeys(images, (8, 8)), {}, 4)
    dataset.write_chunk(0, grid.positions_mm(), images)
    return dataset.path, images


def test_scan_export_writes_the_colour_or_depth_channel_without_a_progress_bar(colour_store, tmp_path, cli):
    path, images = colour_store
    status, _, err = cli(
        "scan",
        "export",
        path,
        "-o",
        tmp_path / "rgb",
        "--channel",
        "rgb",
        "--image-format",
        "png",
        "--no-progress",
    )
    assert status == 0 and "img/s" not in err and "export rgb" not in err
    first = cv2.imread(str(tmp_path / "rgb" / "x000_y000.png"), cv2.IMREAD_COLOR)[..., ::-1]
    np.testing.assert_array_equal(first, images["rgb"][0])

    assert (
        cli(
            "scan",
            "export",
            path,
            "-o",
            tmp_path / "depth",
            "--channel",
            "depth",
            "--image-format",
            "png",
            "--no-progress",
        )[0]
        == 0
    )
    depth = cv2.imread(str(tmp_path / "depth" / "x000_y000.png"), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and depth[0, 0] == 0
    expected = np.round(images["depth"][0] * 1000)
    np.testing.assert_array_equal(depth.ravel()[1:], expected.ravel()[1:])


def test_scan_export_refuses_a_channel_it_cannot_write_naming_the_fix(colour_store, store, tmp_path, cli):
    path, _ = colour_store
    status, _, err = cli("scan", "export", path, "-o", tmp_path / "d", "--channel", "depth")
    assert status != 0 and "pass --image-format png" in err and not (tmp_path / "d").exists()
    status, _, err = cli("scan", "export", store, "-o", tmp_path / "r", "--channel", "rgb")
    assert status != 0 and "holds no rgb images" in err and "--channels gray,rgb" in err
    status, _, err = cli("scan", "export", store, "-o", tmp_path / "s", "--channel", "segmentation")
    assert status != 0 and "choose one of gray, rgb, depth" in err
