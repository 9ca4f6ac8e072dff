"""Rerun recordings: real rerun files written by the sinks, read back with rerun's own reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rrd_reading import read_recording
from typer.testing import CliRunner

from lettuce_mj.beds.bed import load_scene
from lettuce_mj.cli.main import app
from lettuce_mj.sim.gantry import Gantry, GantryConfig
from lettuce_mj.viewing.recording import CHANNEL_ENTITIES, SceneLogger
from lettuce_mj.viewing.rerun_sink import RerunSink, open_recording, parse_sink


@pytest.fixture(scope="module")
def bed_scene():
    return load_scene()


@pytest.fixture(scope="module")
def layout_recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rerun") / "bed.rrd"
    result = CliRunner().invoke(app, ["view", "--rerun", f"save:{path}", str(_default_layout())])
    assert result.exit_code == 0, result.output
    return read_recording(path)


def _default_layout() -> Path:
    from lettuce_mj.resources import asset_path

    return asset_path("default_bed.json")


def test_layout_view_has_world_bed_plants_gantry_and_camera(layout_recording, bed_scene):
    entities = layout_recording
    assert {"ViewCoordinates", "AnnotationContext"} <= entities["world"].archetypes
    assert "Mesh3D" in entities["world/bed/bed"].archetypes
    assert "Boxes3D" in entities["world/gantry/x_carriage/carriage"].archetypes
    assert "Pinhole" in entities["world/camera/image"].archetypes
    assert "Pinhole" in entities["world/camera/rgb"].archetypes
    expected = {"gray": "Image", "rgb": "Image", "depth": "DepthImage", "segmentation": "SegmentationImage"}
    for channel, archetype in expected.items():
        assert archetype in entities[CHANNEL_ENTITIES[channel]].static
    for name in bed_scene.object_names:
        assert "Mesh3D" in entities[f"world/plants/{name}/{name}"].static
    # The camera hangs over the bed centre at the camera height, looking down (MuJoCo camera axes).
    centre_m = np.asarray(bed_scene.metadata["bed"]["center_mm"]) / 1000
    ((translation,),) = entities["world/camera"].columns["Transform3D:translation"]
    np.testing.assert_allclose(translation, [*centre_m, bed_scene.camera_height_m], atol=1e-6)
    ((quaternion,),) = entities["world/camera"].columns["Transform3D:quaternion"]
    np.testing.assert_allclose(np.abs(quaternion), [0, 0, 0, 1], atol=1e-6)


def test_plant_meshes_have_the_models_vertex_counts(layout_recording, bed_scene):
    model = bed_scene.model
    for geom in range(model.ngeom):
        if bed_scene.object_of_geom[geom] < 0:
            continue
        name = model.geom(geom).name
        body = model.body(model.geom_bodyid[geom]).name
        mesh = model.geom_dataid[geom]
        columns = layout_recording[f"world/plants/{body}/{name}"].columns
        (vertices,) = columns["Mesh3D:vertex_positions"]
        (triangles,) = columns["Mesh3D:triangle_indices"]
        assert len(vertices) == model.mesh_vertnum[mesh]
        assert len(triangles) == model.mesh_facenum[mesh]
        np.testing.assert_allclose(
            vertices, model.mesh_vert[model.mesh_vertadr[mesh] :][: len(vertices)], rtol=1e-6
        )


def test_annotation_context_names_every_plant(layout_recording, bed_scene):
    ((classes,),) = layout_recording["world"].columns["AnnotationContext:context"]
    labels = {entry["class_id"]: entry["class_description"]["info"]["label"] for entry in classes}
    assert labels[0] == "background"
    for index, name in enumerate(bed_scene.object_names):
        assert labels[index + 1] == f"{name} ({bed_scene.metadata['plants'][index]['species']})"


def test_moves_record_poses_per_sample_and_images_per_move(tmp_path, bed_scene):
    config = GantryConfig(mode="physics", sample_interval_s=0.1, channels=("gray", "depth", "segmentation"))
    path = tmp_path / "moves.rrd"
    moves = [(100.0, 100.0), (400.0, 300.0), (200.0, 600.0)]
    with open_recording(parse_sink(f"save:{path}"), "test") as recording, Gantry(bed_scene, config) as gantry:
        logger = SceneLogger(recording, bed_scene, config.gray_size)
        logger.log_static()
        sample_count = 0
        for iteration, target in enumerate(moves):
            samples = gantry.move_to(*target)
            logger.send_samples(samples.positions_mm, np.full(len(samples), iteration), samples.times_s)
            logger.log_sample_images(samples, iteration)
            sample_count += len(samples)
        assert not path.exists()  # streamed under a temporary name until the work is done
    entities = read_recording(path)
    camera = entities["world/camera"]
    assert camera.rows["Transform3D"] == sample_count
    assert camera.times["iteration"] == {0, 1, 2}
    assert len(camera.times["sim_time"]) == sample_count  # physics mode: simulated time advances
    assert entities["world/gantry/y_gantry"].rows["Transform3D"] == sample_count
    archetypes = {"gray": "Image", "depth": "DepthImage", "segmentation": "SegmentationImage"}
    for channel, archetype in archetypes.items():
        assert entities[CHANNEL_ENTITIES[channel]].rows[archetype] == len(moves)
    assert "world/camera/rgb" not in entities


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("spawned", "not a rerun sink"),
        ("serve:web", r"serve:web: PORT must be a whole number in 1\.\.65535"),
        ("serve:70000", r"serve:70000: PORT must be a whole number in 1\.\.65535"),
        ("save:", "needs a file name"),
        ("save:run.txt", "must end in .rrd"),
        ("save:/no/such/dir/run.rrd", "does not exist"),
    ],
)
def test_bad_sinks_are_refused_with_a_clear_message(text, message):
    with pytest.raises(ValueError, match=message):
        parse_sink(text)


def test_spawn_without_a_display_is_refused_instead_of_hanging(monkeypatch):
    import subprocess
    import sys

    for name in ("DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    with pytest.raises(ValueError, match="needs a display.*save:PATH.rrd or serve"):
        parse_sink("spawn")
    command = [
        sys.executable,
        "-c",
        "from lettuce_mj.cli.main import main; main()",
        "view",
        "assets/default_bed.json",
    ]
    result = subprocess.run(
        command, capture_output=True, text=True, timeout=120, cwd=Path(__file__).parents[1]
    )
    assert result.returncode == 2 and "needs a display" in result.stderr, result.stderr


def test_unwritable_and_directory_paths_are_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ValueError, match="does not exist"):
        parse_sink(f"save:{blocker}/run.rrd")  # the parent is a file
    (tmp_path / "dir.rrd").mkdir()
    with pytest.raises(ValueError, match="is a directory"):
        parse_sink(f"save:{tmp_path / 'dir.rrd'}")
    assert parse_sink(f"save:{tmp_path}/ok.rrd") == RerunSink("save", tmp_path / "ok.rrd")


def test_cli_refuses_a_bad_sink_before_any_work(tmp_path):
    result = CliRunner().invoke(app, ["view", "--rerun", "bogus", str(_default_layout())])
    assert result.exit_code != 0
    assert "not a rerun sink" in str(result.exception)
    result = CliRunner().invoke(app, ["view", "--rerun", f"save:{tmp_path}/x.rrd", str(tmp_path / "no.json")])
    assert isinstance(result.exception, FileNotFoundError)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_recording_leaves_no_file(tmp_path):
    path = tmp_path / "failed.rrd"
    with pytest.raises(RuntimeError), open_recording(parse_sink(f"save:{path}"), "test") as recording:
        recording.log("x", rr.Scalars(1.0))
        raise RuntimeError("the work failed")
    assert list(tmp_path.iterdir()) == []


def test_scan_view_makes_positions_and_images_scrubbable(tmp_path):
    from lettuce_mj.datasets.grid import Grid
    from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan

    config = ScanConfig(grid=Grid(250.0, 0.0, 750.0), channels=("gray", "segmentation"), chunk_len=6)
    dataset = scan(tmp_path / "bed.zarr", SceneSource.from_file(), config, progress=False)
    path = tmp_path / "scan.rrd"
    result = CliRunner().invoke(
        app, ["view", dataset.path.as_posix(), "-c", "gray,segmentation", "--rerun", f"save:{path}"]
    )
    assert result.exit_code == 0, result.output
    entities = read_recording(path)
    count = len(dataset)  # 4 x 4 positions, in chunks of 6
    assert entities["world/camera"].rows["Transform3D"] == count
    assert entities["world/camera"].times["sample"] == set(range(count))
    assert entities[CHANNEL_ENTITIES["gray"]].rows["Image"] == count
    assert entities[CHANNEL_ENTITIES["segmentation"]].rows["SegmentationImage"] == count
    (points,) = entities["world/scan_positions"].columns["Points3D:positions"]
    np.testing.assert_allclose(np.asarray(points)[:, :2] * 1000, dataset.positions_mm, atol=1e-3)
    result = CliRunner().invoke(app, ["view", dataset.path.as_posix(), "-c", "rgb", "--rerun", "save:x.rrd"])
    assert "holds gray, segmentation" in str(result.exception)


def test_serve_takes_a_port_and_a_bind_address_loopback_by_default():
    assert parse_sink("serve") == RerunSink("serve", port=9090, bind="127.0.0.1")
    assert parse_sink("serve:8123", bind="0.0.0.0") == RerunSink("serve", port=8123, bind="0.0.0.0")
    with pytest.raises(ValueError, match=r"--rerun-bind 'my-host': not an IP address; give 127\.0\.0\.1"):
        parse_sink("serve", bind="my-host")


def _free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


# A terminal's Ctrl-C reaches a command whose SIGINT is Python's handler; a command started in
# the background by a non-interactive shell (as a CI job may be) inherits SIGINT ignored, so the
# child is given Python's handler explicitly, as a terminal's shell would leave it.
TERMINAL_SIGINT = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "


@pytest.mark.parametrize("stop", ["SIGINT", "SIGTERM"])
def test_view_serve_listens_on_the_loopback_only_and_stops_its_server_on_ctrl_c_or_sigterm(stop):
    import queue
    import signal
    import subprocess
    import sys
    import threading

    import psutil

    port = _free_port()
    entry = TERMINAL_SIGINT + "from lettuce_mj.cli.main import main; main()"
    command = [sys.executable, "-X", "faulthandler", "-c", entry, "view"]
    command += ["assets/default_bed.json", "--rerun", f"serve:{port}"]
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, text=True, cwd=Path(__file__).parents[1], start_new_session=True
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in process.stdout], daemon=True).start()
    try:
        output = ""
        while "press Ctrl-C" not in output:
            output += lines.get(timeout=60)
        assert f"http://127.0.0.1:{port}/" in output
        tree = [psutil.Process(process.pid), *psutil.Process(process.pid).children(recursive=True)]
        listening = {
            c.laddr for p in tree for c in p.net_connections("tcp") if c.status == psutil.CONN_LISTEN
        }
        assert ("127.0.0.1", port) in listening and len(listening) >= 2, listening  # web viewer and gRPC
        assert {address.ip for address in listening} == {"127.0.0.1"}, listening
    finally:
        process.send_signal(getattr(signal, stop))
        try:
            process.wait(timeout=90)  # a loaded machine takes its time to shut the viewer down
        except subprocess.TimeoutExpired:
            process.send_signal(signal.SIGABRT)  # faulthandler prints where each thread is stuck
            process.wait(timeout=30)
            raise
    assert process.returncode == 0
    assert not any(p.is_running() and p.status() != psutil.STATUS_ZOMBIE for p in tree[1:]), "server left"


def test_sigterm_stops_the_served_recording_from_the_moment_the_prompt_is_shown(monkeypatch):
    """The prompt tells a script it may send SIGTERM: the handler must be in place by then (a
    loaded machine can run the script between the prompt and the next line)."""
    import signal

    from lettuce_mj.viewing import rerun_sink

    handlers = []

    def prompt(*_args: object, **_kwargs: object) -> None:
        handlers.append(signal.getsignal(signal.SIGTERM))
        raise KeyboardInterrupt  # the signal, arriving just after the prompt

    before = signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr(rerun_sink, "print", prompt, raising=False)
    rerun_sink._serve_until_interrupted()
    assert handlers == [rerun_sink._interrupt] and signal.getsignal(signal.SIGTERM) is before
