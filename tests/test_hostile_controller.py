"""The Grbl driver against a controller and a camera that misbehave on purpose (issue 35).

Each mode is a scan of 16 points through :func:`lettuce_mj.gantry_driver.scan.driver_scan`
against the fakes of ``hostile_peers``, and one invariant holds in every mode:

- no motion target outside the travel the driver measured ($130 x $131, machine coordinates);
- every stored image was taken where the store says (the fake camera draws the carriage's
  position);
- within the mode's bound the scan either finishes, or ends with one DriverError line (how to
  resume included), after a feed hold (``!``) sent once the misbehaviour began (none when the
  machine stood Idle with every line answered: Grbl would stay held), leaving a store that a
  resumed scan on a well-behaved controller finishes.

The driver's timeouts are shortened here (:data:`SHORT`) so that each mode takes a few
seconds; each bound is that mode's timeout plus :data:`SLACK_S` for the scan itself on a
loaded machine.
"""

from __future__ import annotations

import _thread
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import zarr
from hostile_peers import TRAVEL_MM, Camera, Controller, FakeCamera, FakeGrbl, position_from_gray

from lettuce_mj.datasets.dataset import METADATA_KEY, open_dataset
from lettuce_mj.datasets.grid import Grid
from lettuce_mj.gantry_driver import frames, gantry, link
from lettuce_mj.gantry_driver.config import Calibration, DriverConfig, DriverError
from lettuce_mj.gantry_driver.gantry import GrblGantry
from lettuce_mj.gantry_driver.scan import driver_scan

GRID = Grid(100.0, 100.0, 400.0)  # 4 x 4 points
CHUNK = 4
LATENCY_S = 0.05
SLACK_S = 8.0  # a 16-point scan and a store on a loaded two-core machine, with room to spare
LETTUCE_MJ = [sys.executable, "-c", "from lettuce_mj.cli.main import main; main()"]
SHORT = {  # the driver's timeouts, shortened for the tests
    (link, "REPORT_TIMEOUT_S"): 1.0,
    (link, "ANSWER_TIMEOUT_S"): 0.5,
    (link, "CONNECT_TIMEOUT_S"): 1.5,
    (gantry, "MOVE_SLACK_S"): 1.0,
    (gantry, "ARRIVAL_TIMEOUT_S"): 0.5,
    (frames, "FRAME_TIMEOUT_S"): 1.0,
}


@pytest.fixture(autouse=True)
def short_timeouts(monkeypatch):
    for (module, name), value in SHORT.items():
        monkeypatch.setattr(module, name, value, raising=False)


@dataclass(frozen=True)
class Mode:
    """A misbehaviour, whether the scan finishes under it, what its error says, its bound (s)."""

    controller: Controller = field(default_factory=Controller)
    camera: Camera = field(default_factory=Camera)
    finishes: bool = True
    message: str = ""
    timeout_s: float = 0.0  # the driver's timeout that ends it (0: none)
    hold: bool | None = True  # a feed hold expected (False: none, None: either)

    @property
    def bound_s(self) -> float:
        return self.timeout_s + SLACK_S


MODES = {
    "well-behaved": Mode(),
    "slow replies (60 ms)": Mode(Controller(report_delay_s=0.06)),
    "WCO one report in ten, slow": Mode(
        Controller(report_delay_s=0.045, wco_every=10, wco_after_change=False)
    ),
    "boot banner on connect": Mode(Controller(banner_on_connect=True)),
    "doubled ok, 100 ms motion-start lag": Mode(Controller(double_ok=True, start_lag_s=0.1)),
    "offset changed mid-run": Mode(Controller(offset_change_mm=(420.0, 60.0), wco_mm=(50.0, 20.0, 0.0))),
    "WPos reports, offset changed mid-run": Mode(
        Controller(wpos=True, wco_every=10, offset_change_mm=(-30.0, 40.0), wco_mm=(50.0, 20.0, 0.0))
    ),
    "held 0.15 s at the machine, each move": Mode(Controller(operator_hold_s=0.15)),
    "missing ok": Mode(Controller(drop_ok=True), finishes=False, message="has not answered", timeout_s=0.5),
    "garbled ok": Mode(Controller(garble_ok=True), finishes=False, message="has not answered", timeout_s=0.5),
    "Alarm without ALARM: line": Mode(
        Controller(alarm_state=True), finishes=False, message="reports Alarm", timeout_s=0
    ),
    "NaN positions": Mode(
        Controller(position_text="nan,nan,0.000"),
        finishes=False,
        message="no status report it can read",
        timeout_s=1.0,
    ),
    "NaN positions from the start": Mode(
        Controller(position_text="nan,nan,0.000", after=-1),
        finishes=False,
        message="no status report it can read",
        timeout_s=1.5,
    ),
    "short positions": Mode(
        Controller(position_text="400.000"),
        finishes=False,
        message="no status report it can read",
        timeout_s=1.0,
    ),
    "port lost": Mode(
        Controller(hang_up=True), finishes=False, message="lost the Grbl port", timeout_s=0, hold=None
    ),
    "stalled controller": Mode(
        Controller(stall=True), finishes=False, message="stopped answering", timeout_s=1.0
    ),
    "moves answered, never run": Mode(
        Controller(ignore_moves=True), finishes=False, message="not at the target", timeout_s=0.5
    ),
    "move that never ends": Mode(
        Controller(run_forever=True), finishes=False, message="still Run", timeout_s=1.0
    ),
    "travel $130=inf": Mode(Controller(travel_text="inf"), finishes=False, message=r"\$130=inf", timeout_s=0),
    "a corrupt JPEG in ten": Mode(camera=Camera(corrupt_every=10)),
    "frames resized to 8x8": Mode(
        camera=Camera(resize_to=(8, 8)),
        finishes=False,
        message="frames changed size",
        timeout_s=0,
        hold=False,
    ),
    "stalled camera": Mode(
        camera=Camera(stall=True), finishes=False, message="no frame", timeout_s=1.0, hold=False
    ),
}


def run_in_thread(target, bound_s: float):
    """``target()``'s result or exception, and its time; None and the bound when still running."""
    outcome: list = []

    def call() -> None:
        try:
            outcome.append(("returned", target()))
        except BaseException as error:  # noqa: BLE001 (handed to the test)
            outcome.append(("raised", error))

    started = time.monotonic()
    worker = threading.Thread(target=call, daemon=True)
    worker.start()
    worker.join(bound_s)
    return (outcome[0] if outcome else None), time.monotonic() - started


def check_store(output: Path, wco_mm: np.ndarray) -> int:
    """Every chunk marked done holds the grid's positions and images taken there; its count."""
    dataset = open_dataset(output, require_complete=False)
    positions = GRID.positions_mm()
    done = np.flatnonzero(dataset.done_chunks())
    for chunk in done:
        where = dataset.chunk_slice(int(chunk))
        np.testing.assert_array_equal(dataset.positions_mm[where], positions[where])
        for point, gray in zip(positions[where], dataset.read("gray", where), strict=True):
            shown = position_from_gray(gray.astype(float))
            assert np.abs(shown - (point + wco_mm[:2])).max() < 10.0, (point, shown)
    return len(done)


@pytest.mark.parametrize("name", list(MODES))
def test_the_invariant_holds_under_a_hostile_controller_or_camera(name, tmp_path):
    mode = MODES[name]
    fake = FakeGrbl(mode.controller, start_mm=tuple(np.array(mode.controller.wco_mm[:2]) + 5.0))
    camera = FakeCamera(fake, mode.camera)
    output = tmp_path / "scan.zarr"
    config = driver_config(fake, camera)
    start_wco = np.array(mode.controller.wco_mm)
    try:
        outcome, seconds = run_in_thread(
            lambda: driver_scan(output, config, GRID, CHUNK, progress=False), mode.bound_s
        )
        assert outcome is not None, f"{name}: still running after its bound {mode.bound_s:g} s"
        print(f"{name}: {outcome[0]} in {seconds:.2f} s (bound {mode.bound_s:g} s)")
        for target in fake.targets_mm:
            assert np.all(np.isfinite(target[:2])), f"{name}: target {target}"
            assert np.all((target[:2] >= 0) & (target[:2] <= TRAVEL_MM)), (
                f"{name}: target {target} outside travel"
            )
        if mode.finishes:
            assert outcome[0] == "returned", f"{name}: {outcome[1]!r}"
            assert check_store(output, start_wco) == GRID.positions_mm().shape[0] // CHUNK
            return
        assert outcome[0] == "raised" and isinstance(outcome[1], DriverError), f"{name}: {outcome!r}"
        message = str(outcome[1])
        assert "\n" not in message and "lettuce-agent" not in message, message
        assert "--resume" in message or not fake.targets_mm, message  # it moved: how to go on
        assert re.search(mode.message, message), message
        if fake.targets_mm and mode.hold:  # it moved: the machine was held after the misbehaviour began
            assert fake.held_since(fake.fault_time or 0.0), name
        if mode.hold is False:  # it stood still, Idle: a hold would only keep it held for the next session
            assert not fake.held_since(0.0, timeout_s=0.2), name
        if output.exists():
            check_store(output, start_wco)
    finally:
        fake.close()
        camera.close()
    resume_on_a_good_controller(output, fake.position()[:2], start_wco, camera.port)


def driver_config(fake: FakeGrbl, camera: FakeCamera) -> DriverConfig:
    """The fakes' driver; frames are timed a little before they arrive (FFmpeg reads ahead)."""
    return DriverConfig(fake.url, camera.url, calibration=Calibration(latency_s=LATENCY_S))


def resume_on_a_good_controller(output: Path, where_mm: np.ndarray, wco_mm: np.ndarray, port: int) -> None:
    """The scan in ``output`` resumed (or begun) on a well-behaved controller and camera (on
    the camera's port: it is part of the store's identity) finishes, every image in place."""
    fake = FakeGrbl(Controller(wco_mm=tuple(wco_mm)), start_mm=tuple(np.clip(where_mm, 0, TRAVEL_MM)))
    camera = FakeCamera(fake, port=port)
    try:
        driver_scan(output, driver_config(fake, camera), GRID, CHUNK, resume=output.exists(), progress=False)
    finally:
        fake.close()
        camera.close()
    assert check_store(output, wco_mm) == GRID.positions_mm().shape[0] // CHUNK


def test_a_resumed_scan_under_another_work_offset_shoots_where_it_began(tmp_path):
    """Resumed with the work offset shifted by 100, 50 mm: the missing points are shot at
    the machine positions of the first session, and the store says which offset."""
    output = tmp_path / "scan.zarr"
    fake = FakeGrbl(Controller(stall=True, after=9), start_mm=(10.0, 10.0))
    camera = FakeCamera(fake)
    try:
        with pytest.raises(DriverError, match="--resume"):
            driver_scan(output, driver_config(fake, camera), GRID, CHUNK, progress=False)
    finally:
        fake.close()
        camera.close()
    assert 0 < check_store(output, np.zeros(3)) < 4
    fake = FakeGrbl(Controller(wco_mm=(100.0, 50.0, 0.0)), start_mm=(10.0, 10.0))
    camera = FakeCamera(fake, port=camera.port)
    try:
        driver_scan(output, driver_config(fake, camera), GRID, CHUNK, resume=True, progress=False)
    finally:
        fake.close()
        camera.close()
    assert check_store(output, np.zeros(3)) == 4
    assert open_dataset(output).metadata["grbl"]["wco_mm"] == [0.0, 0.0, 0.0]


def test_ctrl_c_during_a_hung_wait_holds_the_machine(monkeypatch):
    """As the agent drives it (no ``with``): Ctrl-C while a dwell's ok never comes."""
    for module, name in [(link, "ANSWER_TIMEOUT_S"), (gantry, "MOVE_SLACK_S")]:
        monkeypatch.setattr(module, name, 120.0, raising=False)  # Ctrl-C comes first, always
    fake = FakeGrbl(Controller(drop_ok=True, after=0))
    camera = FakeCamera(fake)
    timer = threading.Timer(0.5, _thread.interrupt_main)
    driven = GrblGantry(DriverConfig(fake.url, camera.url))
    try:
        started = time.monotonic()
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            driven.move_to(200, 300)
        assert fake.held_since(started), "no feed hold after Ctrl-C"
    finally:
        timer.cancel()
        driven.close()
        fake.close()
        camera.close()


@pytest.mark.parametrize("target", [(5300.0, 10.0), (10.0, -5300.0), (float("nan"), 10.0)])
def test_a_target_outside_the_travel_is_refused_and_nothing_is_sent(target):
    fake = FakeGrbl()
    camera = FakeCamera(fake)
    try:
        refused = pytest.raises(ValueError, match="outside the controller's travel|not finite")
        with GrblGantry(DriverConfig(fake.url, camera.url)) as driven, refused:
            driven.move_to(*target)
    finally:
        fake.close()
        camera.close()
    assert fake.targets_mm == []


def scan_cli(output: Path, fake: FakeGrbl, camera: FakeCamera, *more: str) -> subprocess.Popen:
    grid = ["--spacing", "100", "--low", "100", "--high", "400", "--chunk-len", str(CHUNK)]
    command = [*LETTUCE_MJ, "scan", "run", str(output), *grid, "--grbl", fake.url, "--camera", camera.url]
    return subprocess.Popen([*command, "--no-progress", *more], stderr=subprocess.PIPE, text=True)


def test_the_scan_command_ends_a_lost_controller_in_one_line_that_says_resume(tmp_path):
    fake = FakeGrbl(Controller(hang_up=True, after=6))
    camera = FakeCamera(fake)
    try:
        process = scan_cli(tmp_path / "scan.zarr", fake, camera)
        _, error = process.communicate(timeout=60)
    finally:
        fake.close()
        camera.close()
    lines = error.strip().splitlines()
    assert process.returncode == 2 and len(lines) == 1, error
    assert lines[0].startswith("error: lost the Grbl port") and "--resume" in lines[0], lines
    assert "lettuce-agent" not in lines[0]
    assert 0 < check_store(tmp_path / "scan.zarr", np.zeros(3)) < 4


def test_ctrl_c_on_the_scan_command_holds_the_machine(tmp_path):
    fake = FakeGrbl(Controller(run_forever=True, after=2))
    camera = FakeCamera(fake)
    try:
        process = scan_cli(tmp_path / "scan.zarr", fake, camera)
        deadline = time.monotonic() + 60
        while fake.fault_time is None:  # the move that never ends has begun
            assert process.poll() is None and time.monotonic() < deadline, process.stderr.read()
            time.sleep(0.02)
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=30)
    finally:
        fake.close()
        camera.close()
    assert process.returncode != 0
    assert fake.held_since(fake.fault_time)


@pytest.mark.parametrize("rate", [float("inf"), float("nan"), 0.0, -5.0])
def test_a_move_is_bounded_in_time_whatever_rates_grbl_reports(rate):
    fake = FakeGrbl()
    camera = FakeCamera(fake)
    try:
        with GrblGantry(DriverConfig(fake.url, camera.url)) as driven:
            for number in (110, 111, 120, 121):
                driven.link.settings[number] = rate
            bound = driven.move_bound_s(np.zeros(2), np.array([800.0, 800.0]))
    finally:
        fake.close()
        camera.close()
    assert (
        gantry.MOVE_SLACK_S
        < bound
        < 2 * (1132 / (gantry.FALLBACK_RATE_MM_MIN / 60) + 10) + gantry.MOVE_SLACK_S
    )


@pytest.mark.parametrize("stored", [None, [1.0, 2.0], "abc", [float("nan"), 0.0, 0.0]])
def test_resuming_a_store_without_a_usable_work_offset_names_it(tmp_path, stored):
    output = tmp_path / "scan.zarr"
    fake = FakeGrbl(Controller(stall=True, after=5))
    camera = FakeCamera(fake)
    try:
        with pytest.raises(DriverError):
            driver_scan(output, driver_config(fake, camera), GRID, CHUNK, progress=False)
    finally:
        fake.close()
        camera.close()
    group = zarr.open_group(str(output), mode="r+")
    metadata = dict(group.attrs[METADATA_KEY])
    metadata["grbl"] = {**metadata["grbl"], "wco_mm": stored}
    group.attrs[METADATA_KEY] = metadata
    with pytest.raises(ValueError, match=r"holds a scan without a work offset \(grbl\.wco_mm is"):
        driver_scan(
            output, DriverConfig("socket://127.0.0.1:1", "0"), GRID, CHUNK, resume=True, progress=False
        )
