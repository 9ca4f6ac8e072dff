"""Grid scans: expected positions, images equal to live renders, resume after SIGKILL,
parallel and Ray scans byte-identical to serial, and refusals that leave data untouched."""

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from lettuce_mj.beds.layout import LayoutError, save_layout
from lettuce_mj.beds.layout_generators import grid_layout
from lettuce_mj.datasets.dataset import DatasetError, create_dataset, open_dataset, verify_dataset
from lettuce_mj.datasets.grid import Grid
from lettuce_mj.datasets.scan import ScanConfig, ScanError, SceneSource, scan
from lettuce_mj.files import exclusive_lock
from lettuce_mj.sim.gantry import Gantry, GantryConfig

LETTUCE_MJ = [sys.executable, "-c", "from lettuce_mj.cli.main import main; main()"]  # the CLI

SMALL = ScanConfig(grid=Grid(20.0, 260.0, 360.0), chunk_len=8)  # 6 x 6 positions, 5 chunks


def tree_bytes(root):
    """Every file under ``root`` (relative path -> bytes)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def layout_file(tmp_path_factory):
    return save_layout(
        grid_layout(3, columns=2, rows=2, spacing_mm=150.0), tmp_path_factory.mktemp("layout") / "bed.json"
    )


@pytest.fixture(scope="module")
def source(layout_file):
    return SceneSource.from_file(layout_file)


@pytest.fixture(scope="module")
def serial_store(tmp_path_factory, source):
    path = tmp_path_factory.mktemp("serial") / "scan.zarr"
    scan(path, source, SMALL, progress=False)
    return path


def test_small_scan_has_the_grid_positions_and_the_live_images(tmp_path, source, layout_file):
    channels = ("gray", "rgb", "depth", "segmentation")
    config = ScanConfig(grid=Grid(20.0, 260.0, 360.0), channels=channels, rgb_size=(48, 40), chunk_len=8)
    dataset = scan(tmp_path / "all.zarr", source, config, progress=False)

    axis = np.arange(260.0, 361.0, 20.0)
    expected = np.array([(x, y) for y in axis for x in axis])
    np.testing.assert_array_equal(dataset.positions_mm, expected)
    assert len(dataset) == 36 and dataset.nchunks == 5
    assert dataset.metadata["layout"]["json"] == source.layout
    assert dataset.metadata["layout"]["path"] == str(layout_file)
    assert dataset.metadata["camera"]["intrinsics"]["rgb"]["height"] == 48
    assert dataset.metadata["format_version"] == 1

    config = GantryConfig(channels=channels, rgb_size=(48, 40))
    with Gantry(source.build(), config) as gantry:
        for index, position in enumerate(expected):
            live = gantry.render_at(position)
            for channel in channels:
                stored = dataset.read(channel, slice(index, index + 1))[0]
                np.testing.assert_array_equal(
                    stored, live.images[channel][0], err_msg=f"{channel} at {position}"
                )
    labels = dataset.read("segmentation", slice(None))
    assert labels.min() == -1 and labels.max() >= 0  # soil and at least one plant seen


def test_grid_points_past_the_soft_limit_are_rendered_there(tmp_path, source):
    dataset = scan(tmp_path / "edge.zarr", source, ScanConfig(grid=Grid(35.0, 750.0, 785.0)), progress=False)
    np.testing.assert_array_equal(dataset.positions_mm, [[750, 750], [785, 750], [750, 785], [785, 785]])
    gray = dataset.read("gray", slice(None))
    assert not np.array_equal(gray[0], gray[3])  # the camera moved on past 750 mm
    np.testing.assert_array_equal(np.asarray(Grid().shape), [158, 158])
    assert len(Grid()) == 24_964 and Grid().x_axis_mm[-1] == Grid().y_axis_mm[-1] == 785.0


def test_a_grid_whose_views_leave_the_soil_bed_is_refused_before_anything_is_written(tmp_path):
    output = tmp_path / "void.zarr"
    result = subprocess.run(
        [*LETTUCE_MJ, "scan", "run", str(output), "--high", "2000", "--spacing", "100"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "keep --low and --high within x -117..867 mm" in result.stderr, result.stderr
    assert not output.exists()
    with pytest.raises(ScanError, match=r"keep --y-low and --y-high within y -117\.\.867 mm"):
        scan(
            tmp_path / "y.zarr",
            SceneSource.from_file(),
            ScanConfig(grid=Grid(100.0, 0.0, 700.0, -300.0, 700.0)),
        )
    assert not (tmp_path / "y.zarr").exists()


def test_a_rectangular_grid_scans_y_major_and_round_trips_through_the_store(tmp_path, source):
    grid = Grid(20.0, 260.0, 340.0, 300.0, 345.0)  # 5 on x, 3 on y (the last y point at 340)
    assert Grid.from_json(grid.to_json()) == grid and grid.to_json()["y_extent_mm"] == [300.0, 345.0]
    assert Grid(20.0, 260.0, 340.0) == Grid(20.0, 260.0, 340.0, 260.0, 340.0)  # square by default
    dataset = scan(tmp_path / "rect.zarr", source, ScanConfig(grid=grid, chunk_len=4), progress=False)
    assert dataset.grid == grid and dataset.grid.shape == (3, 5) and len(dataset) == 15
    expected = [(x, y) for y in (300.0, 320.0, 340.0) for x in (260.0, 280.0, 300.0, 320.0, 340.0)]
    np.testing.assert_array_equal(dataset.positions_mm, expected)
    assert verify_dataset(dataset.path).positions == 15
    with Gantry(source.build()) as gantry:
        for index in (0, 4, 10, 14):  # the corners
            live = gantry.render_at(dataset.positions_mm[index]).gray[0]
            np.testing.assert_array_equal(dataset.read("gray", slice(index, index + 1))[0], live)


def test_a_store_written_before_grids_had_a_y_extent_opens_square_and_resumes(tmp_path, source, serial_store):
    copy = shutil.copytree(serial_store, tmp_path / "old.zarr")
    root = json.loads((copy / "zarr.json").read_text())
    del root["attributes"]["lettuce_mj_scan"]["grid"]["y_extent_mm"]  # the grid metadata as written then
    (copy / "zarr.json").write_text(json.dumps(root))
    assert open_dataset(copy).grid == SMALL.grid
    (copy / "gray" / "c" / "2" / "0" / "0").unlink()
    scan(copy, source, SMALL, resume=True, progress=False)
    assert verify_dataset(copy).positions == 36
    np.testing.assert_array_equal(open_dataset(copy).gray[:], open_dataset(serial_store).gray[:])


def test_parallel_and_ray_scans_are_byte_identical_to_serial(tmp_path, source, serial_store, ray_session):
    reference = tree_bytes(serial_store)
    parallel = scan(tmp_path / "parallel.zarr", source, SMALL, workers=2, progress=False)
    assert tree_bytes(parallel.path) == reference
    on_ray = scan(tmp_path / "ray.zarr", source, SMALL, use_ray=True, progress=False)
    assert tree_bytes(on_ray.path) == reference


@pytest.fixture(scope="module")
def ray_session():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_a_scan_killed_with_sigkill_resumes_without_gaps_or_duplicates(tmp_path, source, layout_file):
    output = tmp_path / "killed.zarr"
    config = ScanConfig(grid=Grid(10.0, 100.0, 400.0), chunk_len=32)  # 961 positions, 31 chunks
    command = [
        *LETTUCE_MJ,
        "scan",
        "run",
        str(output),
        "--layout",
        str(layout_file),
        "--spacing",
        "10",
        "--low",
        "100",
        "--high",
        "400",
        "--chunk-len",
        "32",
        "--workers",
        "1",
        "--no-progress",
    ]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    markers = output / "done" / "c"
    deadline = time.monotonic() + 60
    while not (markers.is_dir() and len(list(markers.iterdir())) >= 3):
        assert process.poll() is None, process.stderr.read().decode()
        assert time.monotonic() < deadline, "the scan never wrote three chunks"
        time.sleep(0.01)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    process.stderr.close()

    with pytest.raises(ValueError, match="unfinished scan"):
        open_dataset(output)
    done_before = open_dataset(output, require_complete=False).done_chunks()
    assert 3 <= done_before.sum() < len(done_before)

    dataset = scan(output, source, config, resume=True, progress=False)
    assert verify_dataset(output).positions == 961
    np.testing.assert_array_equal(dataset.positions_mm, config.grid.positions_mm())
    assert not list(output.rglob("*.partial"))
    with Gantry(source.build()) as gantry:
        for index in (0, 31 * 2 + 5, 480, 960):  # before and after the kill
            live = gantry.render_at(dataset.positions_mm[index]).gray[0]
            np.testing.assert_array_equal(dataset.read("gray", slice(index, index + 1))[0], live)


def test_a_non_empty_output_is_refused_without_resume_or_overwrite(tmp_path, source, serial_store):
    before = tree_bytes(serial_store)
    with pytest.raises(ScanError, match="not empty; pass --resume"):
        scan(serial_store, source, SMALL, progress=False)
    other = ScanConfig(grid=Grid(25.0, 260.0, 360.0), chunk_len=8)
    with pytest.raises(ScanError, match="other grid settings"):
        scan(serial_store, source, other, resume=True, progress=False)
    assert tree_bytes(serial_store) == before

    stranger = tmp_path / "notes"
    stranger.mkdir()
    (stranger / "todo.txt").write_text("keep me")
    with pytest.raises(ScanError, match="not a scan store"):
        scan(stranger, source, SMALL, overwrite=True, progress=False)
    assert (stranger / "todo.txt").read_text() == "keep me"


def test_a_resume_with_another_camera_height_is_refused(serial_store, source):
    """The camera height changes every pixel, so it is part of a scan's identity."""
    before = tree_bytes(serial_store)
    higher = dataclasses.replace(SMALL, camera_height_m=SMALL.camera_height_m + 0.1)
    with pytest.raises(
        ScanError, match=r"other camera settings than this one \(camera.height_m: store 0.4, now 0.5"
    ):
        scan(serial_store, source, higher, resume=True, progress=False)
    assert tree_bytes(serial_store) == before


def test_a_resume_of_a_finished_scan_renders_nothing(serial_store, source):
    before = tree_bytes(serial_store)
    scan(serial_store, source, SMALL, resume=True, progress=False)
    assert tree_bytes(serial_store) == before


def test_a_wrong_layout_file_is_a_clear_error_before_anything_is_written(tmp_path):
    broken = tmp_path / "broken.json"
    broken.write_text('{"schema": "lettuce-mj/layout", "version": 1, "plants": [{"species": "cactus"}]}')
    with pytest.raises(LayoutError, match="broken.json"):
        SceneSource.from_file(broken)
    with pytest.raises(ScanError, match="does not exist"):
        SceneSource.from_file(tmp_path / "missing.json")

    output = tmp_path / "out.zarr"
    result = subprocess.run(
        [
            *LETTUCE_MJ,
            "scan",
            "run",
            str(output),
            "--layout",
            str(broken),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "broken.json" in result.stderr and "Traceback" not in result.stderr
    assert not output.exists()


def test_a_segmentation_scan_of_bare_soil_is_complete(tmp_path, source):
    """Chunks that hold only the fill value (-1: no plant in view) are written and counted."""
    config = ScanConfig(grid=Grid(20.0, 0.0, 40.0), channels=("gray", "segmentation"), chunk_len=3)
    dataset = scan(tmp_path / "bare.zarr", source, config, progress=False)
    assert (dataset.read("segmentation", slice(None)) == -1).all()  # nothing but soil in view
    assert verify_dataset(dataset.path).positions == 9


def test_a_resume_renders_again_a_chunk_whose_file_was_deleted(tmp_path, source, serial_store):
    """A done marker is not trusted over a missing chunk file: delete it, resume, and it is back."""
    copy = shutil.copytree(serial_store, tmp_path / "copy.zarr")
    victim = copy / "gray" / "c" / "2" / "0" / "0"
    victim.unlink()
    with pytest.raises(DatasetError, match=r"chunk 2 .*'gray'.*--resume"):
        open_dataset(copy)
    scan(copy, source, SMALL, resume=True, progress=False)
    assert tree_bytes(copy) == tree_bytes(serial_store)


def test_a_store_killed_while_being_created_can_be_overwritten(tmp_path, source):
    output = tmp_path / "half.zarr"
    create_dataset(output, SMALL.grid, SMALL.channel_sizes(), {}, 8)
    shutil.rmtree(output / "gray")  # killed before the last array was written
    dataset = scan(output, source, SMALL, overwrite=True, progress=False)
    assert verify_dataset(dataset.path).positions == 36


def test_a_second_writer_of_a_store_is_refused(source, serial_store, layout_file):
    before = tree_bytes(serial_store)
    with exclusive_lock(serial_store, "scan store"):
        command = [*LETTUCE_MJ, "scan", "run"]
        result = subprocess.run(
            [*command, str(serial_store), "-l", str(layout_file), "--chunk-len", "8", "--resume"],
            capture_output=True,
            text=True,
        )
    assert result.returncode == 2
    assert "in use by process" in result.stderr and "Traceback" not in result.stderr
    assert tree_bytes(serial_store) == before


def test_a_chunk_too_big_to_hold_in_memory_is_refused_in_one_line(tmp_path):
    output = tmp_path / "huge.zarr"
    command = [
        *LETTUCE_MJ,
        "scan",
        "run",
        str(output),
    ]
    result = subprocess.run([*command, "--chunk-len", "100000000"], capture_output=True, text=True)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "chunk_len=100000000 makes chunks of 381.5 GiB" in result.stderr
    assert not output.exists()
    with pytest.raises(ScanError, match=r"gray_size=\(0, 64\)"):
        ScanConfig(gray_size=(0, 64))


def test_an_overwrite_keeps_foreign_files_inside_the_store(tmp_path, source, serial_store):
    copy = shutil.copytree(serial_store, tmp_path / "copy.zarr")
    (copy / "notes.txt").write_text("keep me")
    before = tree_bytes(copy)
    with pytest.raises(ScanError, match=r"holds files that are not the store's \(notes.txt\)"):
        scan(copy, source, SMALL, overwrite=True, progress=False)
    assert tree_bytes(copy) == before
