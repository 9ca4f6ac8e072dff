"""The Grbl driver (lettuce_mj.gantry_driver) against real ``lettuce-mj grbl`` processes over
the default bed: agent runs over the pseudo-terminal and over TCP (``socket://``) with the
MJPEG camera read by OpenCV, along-move positions against the emulator's joints, a killed
emulator and a resumed run, a scan through the driver against the rendered scan, and the
inputs, errors and alarms it stops on."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import serial
from grbl_client import RTF, unlocked_emulator
from killed_runs import lettuce_agent, run_arrays
from mjpeg_reader import PartReader

from agent.learner.motor import MotorSpace
from agent.runs.config import RunConfig, SimulatorConfig, to_toml, with_overrides
from agent.runs.data import render_grid, save_images
from agent.runs.run import load_run_checkpoint, start_run
from agent.runs.run_inputs import make_simulator
from lettuce_mj.datasets.replay import ReplaySimulator
from lettuce_mj.gantry_driver.config import DriverConfig, DriverError
from lettuce_mj.gantry_driver.gantry import GrblGantry, machine_spaces
from lettuce_mj.gantry_driver.link import GrblLink
from lettuce_mj.gantry_driver.reports import parse_status
from lettuce_mj.grbl.server import ServerConfig

RUN_RTF = 50.0  # the agent runs: moves of a few hundred mm in tens of milliseconds, on a
FAST = ("$110=30000", "$111=30000", "$120=3000", "$121=3000")  # machine 3x faster than an X-Carve
LETTUCE_MJ = [sys.executable, "-c", "from lettuce_mj.cli.main import main; main()"]


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class Emulator:
    """``lettuce-mj grbl`` over the default bed with TCP and a 64x64 camera, homed."""

    def __init__(
        self, rtf: float, tcp: int | None = None, camera: int | None = None, settings: tuple[str, ...] = ()
    ) -> None:
        self.tcp, self.camera = tcp or free_port(), camera or free_port()
        command = [*LETTUCE_MJ, "grbl", "--tcp", str(self.tcp), "--camera", str(self.camera)]
        self.process = subprocess.Popen(
            [*command, "--image-size", "64", "-r", str(rtf)], stdout=subprocess.PIPE, text=True
        )
        self.url = f"socket://127.0.0.1:{self.tcp}"
        try:
            lines = [self.process.stdout.readline() for _ in range(4)]
            assert lines[-1].startswith("ready"), lines
            self.stream = lines[2].split()[1]  # the camera URL the emulator prints is the driver's
            assert self.stream == f"http://127.0.0.1:{self.camera}/stream.mjpg", lines
            self.pty = lines[0].split()[1]
            self.home(settings)
        except BaseException:
            self.kill()
            raise

    def home(self, settings: tuple[str, ...] = ()) -> None:
        """``$H``, after ``settings`` (``$N=value`` lines); the boot banner may come first."""
        with serial.serial_for_url(self.url, timeout=30) as line:
            for command in (*settings, "$H"):
                line.write(command.encode() + b"\n")
                while (answer := line.readline().strip()) in (b"", b"Grbl 1.1h ['$' for help]") or (
                    answer.startswith(b"[MSG:")
                ):
                    pass
                assert answer == b"ok", (command, answer)

    def state(self) -> dict:
        with urllib.request.urlopen(f"http://127.0.0.1:{self.camera}/state.json", timeout=10) as answer:
            return json.loads(answer.read())

    def kill(self) -> None:
        self.process.kill()
        self.process.wait(10)

    def stop(self) -> None:
        self.process.send_signal(signal.SIGTERM)
        self.process.wait(10)


@pytest.fixture(scope="module")
def emulator():
    running = Emulator(RUN_RTF, settings=FAST)
    yield running
    running.stop()


@pytest.fixture(scope="module")
def image_set(tmp_path_factory):
    """The default bed rendered every 100 mm (64 images): goals and test images of the runs."""
    path = tmp_path_factory.mktemp("grbl-driver") / "images.npz"
    sim = make_simulator(SimulatorConfig(kind="live"))
    try:
        save_images(path, render_grid(sim, 100.0, progress=False))
    finally:
        sim.close()
    return path


def run_config(image_set: Path, port: str, camera: str, **overrides) -> RunConfig:
    """A short run on the driver: frozen random CAE weights (no training), memory of 2 batches."""
    values = {
        "simulator.kind": "grbl",
        "simulator.port": port,
        "simulator.camera": camera,
        "simulator.machine_space": "positive",
        "simulator.spacing_mm": 50.0,
        "data.images": str(image_set),
        "data.test_size": 20,
        "cae.start": "random",
        "memory.mem_size": 2,
        "loop.checkpoint_every": 50,
        "iterations": 200,
    }
    return with_overrides(RunConfig(), values | overrides)


def test_status_reports_give_machine_positions_from_mpos_wpos_and_inches():
    report = parse_status(
        "<Run|MPos:1.000,2.000,-3.000|FS:500,0|WCO:0.500,0.000,0.000>", 1.0, np.zeros(3), False
    )
    assert report.state == "Run" and not report.idle
    np.testing.assert_allclose(report.mpos_mm, [1, 2, -3])
    np.testing.assert_allclose(report.wco_mm, [0.5, 0, 0])
    offset = np.array([10.0, 20.0, 0.0])
    work = parse_status("<Idle|WPos:1.000,2.000,0.000|FS:0,0>", 2.0, offset, False)
    assert work.idle and work.wco_mm is None
    np.testing.assert_allclose(work.mpos_mm, [11, 22, 0])
    inches = parse_status("<Idle|MPos:1.0000,0.5000,0.0000|FS:0,0>", 3.0, offset, True)
    np.testing.assert_allclose(inches.mpos_mm, [25.4, 12.7, 0])


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"simulator.port": ""}, "simulator.port is empty"),
        ({"simulator.camera": ""}, "simulator.camera is empty"),
        ({"simulator.sampling": "sometimes"}, "simulator.sampling = 'sometimes'; choose one of"),
        ({"simulator.machine_space": "up"}, "simulator.machine_space = 'up'; choose one of"),
        ({"simulator.camera_crop": "1,2"}, "simulator.camera_crop = '1,2': give X,Y,WIDTH,HEIGHT"),
        ({"simulator.camera_gray": "cyan"}, "simulator.camera_gray = 'cyan'; choose one of"),
        ({"simulator.camera_latency_s": -1.0}, "simulator.camera_latency_s = -1.0: give a finite number"),
        ({"data.images": ""}, "simulator.kind = 'grbl' needs data.images"),
        ({"modality.use": "depth"}, "simulator.kind = 'grbl' gives gray camera images"),
    ],
)
def test_the_config_names_a_bad_grbl_field(overrides, message):
    base = {
        "simulator.kind": "grbl",
        "simulator.port": "/dev/ttyACM0",
        "simulator.camera": "0",
        "data.images": "bed.zarr",
    }
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(".", r"\.")):
        with_overrides(RunConfig(), base | overrides)
    assert (
        SimulatorConfig(kind="grbl", port="socket://h:1", camera="0").driver_config().port == "socket://h:1"
    )


def check_stop_and_shoot_run(run_dir: Path, summary: dict, config: RunConfig, emulator: Emulator) -> None:
    """200 iterations, each ending where it was sent (within 0.5 mm), the last where the
    emulator's joints are; metrics and the driver's report written."""
    arrays = run_arrays(run_dir / "metrics.npz")
    assert summary["iterations"] == 200 and len(arrays["it_command"]) == 200
    motor = MotorSpace(0.0, 750.0)
    last = np.cumsum(np.bincount(arrays["sample_iteration"])) - 1
    reached = arrays["sample_position_mm"][last]
    np.testing.assert_allclose(reached, motor.to_mm(arrays["it_command"]), atol=0.5)
    np.testing.assert_allclose(emulator.state()["mpos_mm"][:2], reached[-1], atol=0.5)
    report = summary["sampling_this_session"]
    assert report["moves"] >= 200 and report["settle_error_max_mm"] <= 0.5, report
    assert np.isfinite(arrays["eval_forward_mse"]).all()


def test_an_agent_run_over_the_pseudo_terminal_stops_and_shoots(image_set, emulator, tmp_path):
    config = run_config(image_set, emulator.pty, emulator.stream)
    started = time.monotonic()
    summary = start_run(config, tmp_path / "run", progress=False)
    seconds = time.monotonic() - started
    print(f"200 stop-and-shoot iterations in {seconds:.1f} s: {summary['sampling_this_session']}")
    check_stop_and_shoot_run(tmp_path / "run", summary, config, emulator)
    assert len(run_arrays(tmp_path / "run" / "metrics.npz")["sample_iteration"]) == 200  # one frame a move


def test_an_agent_run_over_tcp_samples_along_moves(image_set, emulator, tmp_path, capsys):
    config = run_config(image_set, emulator.url, emulator.stream, **{"simulator.sampling": "along-move"})
    summary = start_run(config, tmp_path / "run", progress=False)
    report = summary["sampling_this_session"]
    print(f"200 along-move iterations: {report}")
    check_stop_and_shoot_run(tmp_path / "run", summary, config, emulator)
    assert report["along_move_samples"] > 0 and report["samples"] == 200 + report["along_move_samples"] + 1
    assert 0 < report["along_move_bracket_mean_mm"] <= report["along_move_bracket_max_mm"]
    # at 50 times real speed the machine runs far between two reports: the summary and stderr say so
    assert report["along_move_bracket_mean_mm"] > report["along_move_bracket_bound_mm"]
    assert "lettuce-mj grbl -r 1" in report["along_move_warning"]
    assert capsys.readouterr().err.count("warning: along-move frames lie") == 1


def test_along_move_positions_against_the_emulators_joints():
    """At the real machine's speed (real-time factor 1): each frame taken while moving is
    matched to the stream part it was drawn from (the emulator's X-MPos: its joints then)."""
    emulator = Emulator(1.0)
    truth = PartReader(("127.0.0.1", emulator.camera)).start()
    config = DriverConfig(emulator.url, emulator.stream, "along-move", 0.5, machine_space="positive")
    wall = time.time() - time.monotonic()
    try:
        with GrblGantry(config) as gantry:
            moves = [gantry.move_to(*target) for target in [(300, 200), (100, 400), (450, 450)]]
            reports = list(gantry.link.reports)
            sampling = gantry.sampling_report()
    finally:
        parts = truth.stop()
        emulator.stop()
    drawn = np.array([float(part.headers["x-timestamp"]) for part in parts])
    part_gray = np.stack([part.bgr.astype(int) @ [0.114, 0.587, 0.299] for part in parts])
    errors, unrefined, latencies, frames = [], [], [], 0
    report_times = np.array([report.time_s for report in reports])
    for samples in moves:
        moving = zip(samples.positions_mm[:-1], samples.gray[:-1], samples.times_s[:-1], strict=True)
        for where, gray, at in moving:
            frames += 1
            arrived = at + wall
            window = np.flatnonzero((drawn <= arrived) & (drawn > arrived - 0.25))
            difference = np.abs(part_gray[window] - gray).mean(axis=(1, 2))
            if not len(window) or difference.min() >= 2.0:
                continue  # a part this reader missed: a busy emulator sends each watcher the newest
            shown = parts[window[np.argmin(difference)]]
            errors.append(np.hypot(*(where - shown.mpos_mm[:2])))
            before = reports[max(0, int(np.searchsorted(report_times, at)) - 1)]
            unrefined.append(np.hypot(*(before.mpos_mm[:2] - shown.mpos_mm[:2])))
            latencies.append(arrived - float(shown.headers["x-timestamp"]))
    errors = np.array(errors)
    print(
        f"along-move at real speed: {len(errors)} of {frames} frames matched, error mean "
        f"{errors.mean():.2f} mm, 95th percentile {np.percentile(errors, 95):.2f} mm, worst "
        f"{errors.max():.2f} mm (the last report before each frame: mean {np.mean(unrefined):.2f} mm); "
        f"frames arrived {1000 * np.mean(latencies):.1f} ms after drawing"
    )
    assert len(errors) >= max(100, 0.8 * frames)
    assert errors.mean() < min(np.mean(unrefined), 5.0)  # interpolating helps; within a pixel (5.2 mm)
    assert sampling["along_move_warning"] is None, sampling  # real speed: within the bracket bound


def test_killing_the_emulator_ends_the_run_in_one_line_and_resume_finishes_it(image_set, tmp_path):
    emulator = Emulator(RUN_RTF, settings=FAST)
    config = run_config(image_set, emulator.url, emulator.stream)
    (tmp_path / "config.toml").write_text(to_toml(config))
    run_dir = tmp_path / "run"
    process = lettuce_agent("run", "--config", str(tmp_path / "config.toml"), "-o", str(run_dir), "--quiet")
    try:
        deadline = time.monotonic() + 120
        while not (run_dir / "checkpoint.pt").exists():
            assert process.poll() is None and time.monotonic() < deadline, process.stderr.read().decode()
            time.sleep(0.02)
        emulator.kill()
        assert process.wait(60) == 2
        error = process.stderr.read().decode().strip().splitlines()
    finally:
        if process.poll() is None:
            process.kill()
    assert len(error) == 1 and error[0].startswith("error: lost the"), error
    assert load_run_checkpoint(run_dir / "checkpoint.pt")["state"]["iteration"] % 50 == 0
    assert not (run_dir / "summary.json").exists()
    emulator = Emulator(RUN_RTF, emulator.tcp, emulator.camera, FAST)  # back on the same ports, homed
    try:
        resumed = lettuce_agent("resume", str(run_dir), "--quiet")
        assert resumed.wait(300) == 0, resumed.stderr.read().decode()
    finally:
        emulator.stop()
    assert json.loads((run_dir / "summary.json").read_text())["iterations"] == 200
    assert len(run_arrays(run_dir / "metrics.npz")["it_command"]) == 200


def scan(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*LETTUCE_MJ, "scan", "run", *arguments, "--no-progress"], capture_output=True, text=True, timeout=120
    )


GRID = ["--spacing", "100", "--low", "200", "--high", "600"]  # 5 x 5 points


def test_a_scan_through_the_driver_equals_the_rendered_scan(emulator, tmp_path):
    import zarr

    shot = scan(
        str(tmp_path / "shot.zarr"),
        *GRID,
        "--grbl",
        emulator.url,
        "--camera",
        emulator.stream,
        "--machine-space",
        "positive",
    )
    assert shot.returncode == 0, shot.stderr
    rendered = scan(str(tmp_path / "rendered.zarr"), *GRID, "-j", "1")
    assert rendered.returncode == 0, rendered.stderr
    images = [
        zarr.open_array(str(tmp_path / name), path="gray")[:].astype(int)
        for name in ("shot.zarr", "rendered.zarr")
    ]
    assert images[0].shape == images[1].shape == (25, 64, 64)
    per_image = np.abs(images[0] - images[1]).mean(axis=(1, 2))
    print(
        f"5x5 scan through the driver vs rendered: mean |difference| {per_image.mean():.2f} gray levels, "
        f"worst image {per_image.max():.2f}"
    )
    neighbours = np.abs(images[0][1:] - images[1][:-1]).mean(axis=(1, 2))  # each against the next point's
    print(f"(a shot against the next point's render: at least {neighbours.min():.1f} gray levels)")
    assert per_image.max() < 3.0  # the stream's JPEG (quality 90) is all that differs
    assert neighbours.min() > 2 * per_image.max()
    replay = ReplaySimulator(tmp_path / "shot.zarr", mode="endpoint")  # the recorded bed, for the agent
    np.testing.assert_array_equal(replay.move_to(400, 300).gray[0], images[0][7])


def test_bad_port_camera_and_target_are_one_line_each_with_exit_2(emulator, tmp_path):
    nothing = f"http://127.0.0.1:{emulator.camera}/state.json"  # answers, but with no video
    cases = [
        (
            ["--grbl", "/dev/no-such-grbl", "--camera", emulator.stream],
            "Grbl port '/dev/no-such-grbl' does not open",
        ),
        (["--grbl", emulator.url, "--camera", nothing], f"camera '{nothing}' gives no frames"),
        (
            ["--grbl", emulator.url, "--camera", emulator.stream, "--high", "800"],
            "target 800,800 mm is outside",
        ),
    ]
    for index, (arguments, message) in enumerate(cases):
        args = ["--machine-space", "positive"] + arguments
        result = scan(str(tmp_path / f"bad{index}.zarr"), "--spacing", "500", "--low", "300", *args)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2 and len(lines) == 1 and message in lines[0], result.stderr
        assert not (tmp_path / f"bad{index}.zarr").exists()


@pytest.fixture
def small_emulator():
    """An emulator of its own (a thread, the one-marker bed) with TCP and a camera, unlocked."""
    config = ServerConfig(
        realtime_factor=RTF, tcp=("127.0.0.1", 0), camera=("127.0.0.1", 0), image_size=(48, 64)
    )
    with unlocked_emulator(config) as (client, server):
        yield client, server


def test_an_error_holds_the_machine_and_names_the_code_and_line(small_emulator):
    client, server = small_emulator
    link = GrblLink("socket://{}:{}".format(*server.tcp.address))
    try:
        with pytest.raises(DriverError, match=r"error:20 \(Unsupported command\) to 'G41 X10 Y10'"):
            link.send("G41 X10 Y10")  # cutter compensation: Grbl has none
            link.wait_answered()
    finally:
        link.close()
    time.sleep(0.1)
    client.port.reset_input_buffer()  # every link gets every answer: the link's reports too
    assert client.state_and_position()[0] == "Hold:0"  # the feed hold that followed


def test_an_alarm_holds_the_machine_and_names_the_alarm_and_line(small_emulator):
    """machine_space = 'negative' on the emulator (whose travel is positive): the driver sends
    a target the controller's soft limits refuse."""
    _, server = small_emulator
    host, port = server.camera.address
    config = DriverConfig(
        "socket://{}:{}".format(*server.tcp.address),
        f"http://{host}:{port}/stream.mjpg",
        machine_space="negative",
    )
    with GrblGantry(config) as gantry:
        assert gantry.workspace_mm == (-750.0, 0.0)
        with pytest.raises(
            DriverError, match=r"ALARM:2 \(Soft limit.*\) after 'G53 G0 X-100\.000 Y-50\.000'"
        ):
            gantry.move_to(-100, -50)
        with pytest.raises(DriverError, match="target 10,0 mm is outside the controller's travel"):
            gantry.move_to(10, 0)


def test_lines_stream_by_character_counting_without_overflowing_grbls_buffer(small_emulator):
    _, server = small_emulator
    link = GrblLink("socket://{}:{}".format(*server.tcp.address))
    try:
        lines = [f"G1 X{x / 4:.3f} Y{x / 8:.3f} F6000" for x in range(1, 81)]  # 80 lines, 2 kB
        for line in lines:
            link.send(line)
        link.send("G4 P0")
        link.wait_answered()
        np.testing.assert_allclose(link.status().mpos_mm, [20.0, 10.0, 0.0], atol=1e-3)
    finally:
        link.close()
    assert server.protocol.lost_bytes == 0  # never more than the receive buffer holds


def test_work_offsets_and_wpos_reports_move_the_workspace_and_clip_clamps_into_it(small_emulator):
    client, server = small_emulator
    client.send("G0 X50 Y20")
    client.wait_idle()
    client.send("G10 L20 P1 X0 Y0")  # work zero here: WCO = (50, 20)
    client.send("$10=0")  # report WPos instead of MPos
    host, port = server.camera.address
    config = DriverConfig(
        "socket://{}:{}".format(*server.tcp.address),
        f"http://{host}:{port}/stream.mjpg",
        machine_space="positive",
    )
    with GrblGantry(config) as gantry:
        assert gantry.workspace_mm == (-20.0, 700.0)  # in both x (-50..700) and y (-20..730)
        np.testing.assert_allclose(gantry.position(), [0.0, 0.0])
        samples = gantry.move_to(300, 100)
        np.testing.assert_allclose(samples.positions_mm, [[300.0, 100.0]], atol=1e-3)
        np.testing.assert_allclose(server.machine.axes.position_mm()[:2], [350.0, 120.0], atol=0.01)
        clipped = gantry.move_to(900, -100, clip=True)
        assert clipped.clipped and clipped.target_mm.tolist() == [700.0, -20.0]
        np.testing.assert_allclose(server.machine.axes.position_mm()[:2], [750.0, 0.0], atol=0.01)


def test_a_machine_outside_its_travel_or_locked_is_refused_at_connect(small_emulator):
    client, server = small_emulator
    host, port = server.camera.address
    url, stream = "socket://{}:{}".format(*server.tcp.address), f"http://{host}:{port}/stream.mjpg"
    client.send("G0 X300 Y300")
    client.wait_idle()
    outside = r"stands at 300,300 mm, outside its travel .*try machine_space = 'positive'"
    with pytest.raises(DriverError, match=outside):
        GrblGantry(DriverConfig(url, stream, machine_space="negative"))
    time.sleep(0.1)
    client.port.reset_input_buffer()  # the driver's answers, which every link gets
    client.send("G0 X0 Y0")
    client.port.write(b"\x18")  # a reset while moving: ALARM:3, locked
    time.sleep(0.2)
    with pytest.raises(DriverError, match=r"is in Alarm, not Idle; home it with \$H"):
        GrblGantry(DriverConfig(url, stream, machine_space="positive"))


def test_the_start_check_names_the_axis_whose_machine_space_is_off(small_emulator):
    """$23 = 1 on the emulator's option-Z build: x homes low (0..750), y high (-750..0); at
    300,300 only y is outside, and the hint is about y."""
    client, server = small_emulator
    host, port = server.camera.address
    client.send("$23=1")
    client.send("G0 X300 Y300")
    client.wait_idle()
    config = DriverConfig("socket://{}:{}".format(*server.tcp.address), f"http://{host}:{port}/stream.mjpg")
    hint = r"outside its travel .*: is y's machine space wrong \(y negative: try machine_space = 'positive'\)"
    with pytest.raises(DriverError, match=hint):
        GrblGantry(config)


@pytest.mark.parametrize(
    ("setting", "options", "homing_mask", "spaces"),
    [
        ("auto", "VNMHL", 3, ("negative", "negative")),  # stock Grbl 1.1: always [-$130, 0]
        ("auto", None, 0, ("negative", "negative")),  # no [OPT:] line (older firmware)
        ("auto", "VNMZL", 3, ("positive", "positive")),  # HOMING_FORCE_SET_ORIGIN, homes low
        ("auto", "VZ", 1, ("positive", "negative")),  # x homes low, y high
        ("positive", "VNM", 0, ("positive", "positive")),  # a setting overrides what $I says
        ("negative", "Z", 3, ("negative", "negative")),
    ],
)
def test_the_machine_space_follows_the_build_options_and_the_homing_directions(
    setting, options, homing_mask, spaces
):
    assert machine_spaces(setting, options, homing_mask) == spaces


def test_auto_reads_the_emulator_s_machine_space_from_its_build_options(small_emulator):
    """The emulator homes to 0 at the low ends ($23=3) and says so in $I (option Z): the
    default machine_space finds its positive travel without being told."""
    client, server = small_emulator
    options = next(line for line in client.send("$I") if line.startswith("[OPT:"))
    assert "Z" in options[5:].split(",")[0]
    host, port = server.camera.address
    config = DriverConfig("socket://{}:{}".format(*server.tcp.address), f"http://{host}:{port}/stream.mjpg")
    assert config.machine_space == "auto"
    with GrblGantry(config) as gantry:
        assert gantry.workspace_mm == (0.0, 750.0)
        assert gantry.machine_spaces == ("positive", "positive")
