"""The Grbl v1.1 emulator driven over a real pseudo-terminal with pyserial, as a sender does."""

import signal
import socket
import subprocess
import time
import urllib.request

import cv2
import numpy as np
import pytest
from grbl_client import CLI, RTF, Client


def test_boot_banner_and_homing_lock(grbl):
    grbl.send("G0 X10")
    assert grbl.wait_idle() == (10.0, 0.0, 0.0)
    lines = grbl.reset()
    assert "Grbl 1.1h ['$' for help]" in lines
    assert grbl.send("$X") == ["ok"]  # not in alarm: nothing to unlock
    assert grbl.send("$$")[-1] == "ok"


def test_a_program_streams_to_completion_by_character_counting(grbl):
    program = [
        "G21 G90 (millimetres, absolute)",
        "G1 X100 Y50 F6000",
        "G4 P0.5",
        "G0 X300 Y300",
        "G91 G1 X-50 Y25 F3000 ; relative",
        "G90 G20 G1 X4 Y8 (inches)",
        "G21 G28.1",
        "G0 X500 Y500",
        "G4 P0.2",
        "G28",
        "G0 X120.5 Y333.25",
    ]
    sent, answers, unanswered = 0, [], []
    start = time.monotonic()
    while len(answers) < len(program):
        while sent < len(program) and sum(unanswered) + len(program[sent]) + 1 <= 128:
            grbl.port.write(program[sent].encode() + b"\n")
            unanswered.append(len(program[sent]) + 1)
            sent += 1
        line = grbl.readline()
        if line in ("ok",) or line.startswith("error:"):
            answers.append(line)
            unanswered.pop(0)
    assert answers == ["ok"] * len(program)
    assert grbl.wait_idle() == (120.5, 333.25, 0.0)
    # 0.7 s of dwell and >2 m of travel at <= 8000 mm/min take > 2 s simulated
    assert time.monotonic() - start > 2.0 / RTF


def test_status_polling_during_a_move(grbl):
    grbl.send("G1 X600 Y450 F6000")  # 750 mm at 100 mm/s: 7.5 s simulated
    reports = []
    while not reports or reports[-1][0] != "Idle":
        reports.append(grbl.state_and_position())
        time.sleep(0.01)
    states = [state for state, _ in reports]
    x = np.array([position[0] for _, position in reports])
    assert states.count("Run") >= 10 and states[-1] == "Idle"
    assert np.all(np.diff(x) >= -0.25)  # forward along the path (the servo overshoots by < 0.25 mm)
    # on the straight line to the target, within the servo's overshoot at the end of the move
    np.testing.assert_allclose([position[1] for _, position in reports], x * 0.75, atol=0.25)
    assert reports[-1][1] == (600.0, 450.0, 0.0)
    grbl.send("G1 X0 F6000")
    time.sleep(1.0 / RTF * 2)
    assert "|FS:6000," in grbl.status()


def test_feed_hold_stops_and_resume_finishes_the_move(grbl):
    grbl.send("G1 X700 F3000")  # 14 s simulated
    time.sleep(2.0 / RTF)
    grbl.port.write(b"!")
    first = grbl.status()
    assert first.startswith(("<Hold:1", "<Hold:0"))
    while not grbl.status().startswith("<Hold:0"):
        time.sleep(0.01)
    _, held = grbl.state_and_position()
    time.sleep(1.0 / RTF * 5)
    state, still = grbl.state_and_position()
    assert state == "Hold:0" and still == held and 0 < held[0] < 700
    grbl.port.write(b"~")
    assert grbl.status().startswith("<Run")
    assert grbl.wait_idle() == (700.0, 0.0, 0.0)


def test_an_out_of_limits_move_alarms_and_locks_until_reset_and_unlock(grbl):
    grbl.send("G0 X200 Y100")
    assert grbl.wait_idle() == (200.0, 100.0, 0.0)
    grbl.port.write(b"G0 X760\n")
    assert [grbl.readline(), grbl.readline()] == ["ALARM:2", "[MSG:Reset to continue]"]
    grbl.port.write(b"G0 X10\n")  # ignored until a reset: no answer
    time.sleep(0.2)
    assert grbl.port.in_waiting == 0
    assert "[MSG:'$H'|'$X' to unlock]" in grbl.reset()
    assert grbl.state_and_position() == ("Alarm", (200.0, 100.0, 0.0))
    assert grbl.send("G0 X10") == ["error:9"]
    assert grbl.send("$X") == ["[MSG:Caution: Unlocked]", "ok"]
    grbl.send("G0 X10")
    assert grbl.wait_idle() == (10.0, 100.0, 0.0)


def test_soft_limit_during_motion_stops_under_control_and_keeps_position(grbl):
    grbl.send("G1 X500 F6000")
    time.sleep(1.0 / RTF)
    grbl.port.write(b"G1 Y-1\n")
    assert [grbl.readline(), grbl.readline()] == ["ALARM:2", "[MSG:Reset to continue]"]
    grbl.reset()
    state, position = grbl.state_and_position()
    assert state == "Alarm" and 0 < position[0] < 500
    time.sleep(0.1)
    assert grbl.state_and_position()[1] == position


@pytest.mark.parametrize(
    "line, code",
    [
        ("G1 X", 2),
        ("10 X1", 1),
        ("X10 X20", 25),
        ("G0 G1 X1", 24),  # two motion commands: Grbl's axis-command conflict
        ("G0 G80", 21),
        ("G2 X10 Y10 I5", 22),  # an arc, without a feed rate
        ("G1 X10 Y10", 22),  # no feed rate set since the reset
        ("G4", 28),
        ("G0 X1 P2", 36),
        ("G1 X5 F-100", 4),
        ("G0 X1 Q2", 20),
        ("M7", 20),
        ("N99999999 G0 X1", 27),
        ("G80 X10", 31),
        ("$Q", 2),
        ("$GX", 3),
        ("$20=1 $22=0", 3),
        ("G0 X" + "1" * 90, 11),
    ],
)
def test_malformed_lines_get_grbls_error_codes_and_nothing_moves(grbl, line, code):
    assert grbl.send(line) == [f"error:{code}"]
    assert grbl.state_and_position() == ("Idle", (0.0, 0.0, 0.0))


def test_settings_parameters_and_parser_state(grbl):
    settings = dict(line.split("=") for line in grbl.send("$$")[:-1])
    assert settings["$130"] == "750.000" and settings["$131"] == "750.000"
    assert settings["$110"] == "8000.000" and settings["$120"] == "500.000"
    assert settings["$20"] == "1" and settings["$22"] == "1"
    assert grbl.send("$20=0") == ["ok"]
    assert grbl.send("$22=0") == ["ok"]
    assert grbl.send("$20=1") == ["error:10"]  # soft limits need homing
    assert grbl.send("$22=1") == ["ok"] and grbl.send("$20=1") == ["ok"]
    assert grbl.send("$10=3") == ["ok"]
    assert "|Bf:15,128|" in grbl.status()
    assert grbl.send("$10=1") == ["ok"]
    grbl.send("G20 G91 G1 F10")
    assert grbl.send("$G") == ["[GC:G1 G54 G17 G20 G91 G94 M5 M9 T0 F254 S0]", "ok"]  # F in mm/min
    parameters = grbl.send("$#")
    assert parameters[0] == "[G54:0.000,0.000,0.000]" and parameters[-1] == "ok"
    assert "[TLO:0.000]" in parameters


def test_homing_returns_to_the_origin(grbl):
    grbl.send("G0 X40 Y30")
    grbl.wait_idle()
    assert grbl.send("$H") == ["ok"]  # answered once homed
    assert grbl.state_and_position() == ("Idle", (0.0, 0.0, 0.0))


def test_tcp_clients_and_the_camera_side_channel(emulator, grbl):
    with socket.create_connection(emulator.tcp.address, timeout=5) as tcp:
        tcp.sendall(b"G0 X300 Y400\n")
        assert tcp.recv(64).startswith(b"ok\r\n")
    assert grbl.wait_idle() == (300.0, 400.0, 0.0)
    host, port = emulator.camera.address
    over_marker = urllib.request.urlopen(f"http://{host}:{port}/image.png", timeout=10).read()
    state = urllib.request.urlopen(f"http://{host}:{port}/state.json", timeout=10).read()
    assert b'"mpos_mm": [300.0, 400.0, 0.0]' in state
    grbl.send("G0 X100 Y100")
    grbl.wait_idle()
    elsewhere = urllib.request.urlopen(f"http://{host}:{port}/image.png", timeout=10).read()
    images = [
        cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR) for png in (over_marker, elsewhere)
    ]
    assert images[0].shape == (48, 64, 3)
    centre = images[0][20:28, 28:36].astype(int)
    assert centre[..., 1].mean() > centre[..., 2].mean() + 40  # the green marker under the camera
    assert not np.array_equal(images[0], images[1])


def test_the_cli_serves_the_port_at_the_given_path_until_sigterm(tmp_path):
    link = tmp_path / "ttyGRBL"
    process = subprocess.Popen([*CLI, "--port", str(link), "-r", "5"], stdout=subprocess.PIPE, text=True)
    try:
        lines = [process.stdout.readline() for _ in range(2)]
        assert lines[0].startswith("serial: /dev/pts/") and lines[1].startswith("ready")
        client = Client(str(link))
        assert "Grbl 1.1h ['$' for help]" in client.reset()
        assert client.state_and_position() == ("Alarm", (0.0, 0.0, 0.0))  # homing enabled: locked
        client.close()
    finally:
        process.send_signal(signal.SIGTERM)
        assert process.wait(10) == 0
    assert not link.exists()


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--tcp", "localhost:http"], "--tcp 'localhost:http': give PORT or HOST:PORT"),
        (["--realtime-factor", "0"], "--realtime-factor 0: give a number > 0"),
        (["--layout", "missing.json"], "--layout missing.json does not exist"),
    ],
)
def test_the_cli_names_bad_options(arguments, message):
    result = subprocess.run([*CLI, *arguments], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and message in result.stderr
