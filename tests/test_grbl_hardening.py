"""The Grbl emulator against hostile or careless input: over-long lines, dropped clients, many
connections, slow HTTP clients, out-of-range settings (the security review, issue 25)."""

import os
import resource
import socket
import struct
import subprocess
import threading
import time
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest
from grbl_client import CLI, RTF, Client, unlocked_emulator

from lettuce_mj.grbl.camera import MAX_CLIENTS, REQUEST_TIMEOUT_S
from lettuce_mj.grbl.server import ServerConfig
from lettuce_mj.grbl.transport import PtyLink


@pytest.mark.parametrize(
    "line, answer",
    [
        ("G0 X" + "1" * 150, "error:11"),  # longer than the 128-byte receive buffer
        ("G0 X5 (" + "a" * 150 + ")", "ok"),  # a long comment is stripped as it is read
        ("G0 X5 ; " + "b" * 200, "ok"),
    ],
)
def test_a_line_longer_than_the_receive_buffer_is_answered_and_the_next_line_runs(grbl, line, answer):
    assert grbl.send(line) == [answer]
    assert grbl.send("G0 Y7") == ["ok"]
    expected_x = 5.0 if answer == "ok" else 0.0
    assert grbl.wait_idle() == (expected_x, 7.0, 0.0)


def test_a_tcp_clients_half_line_is_dropped_when_it_disconnects(emulator, grbl):
    with socket.create_connection(emulator.tcp.address, timeout=5) as first:
        first.sendall(b"G0 X7")
        time.sleep(0.1)
    time.sleep(0.1)
    with socket.create_connection(emulator.tcp.address, timeout=5) as second:
        second.sendall(b"00 Y10\n")
        assert second.recv(64).startswith(b"error:1\r\n")  # "00Y10" alone: no command letter
    assert grbl.wait_idle() == (0.0, 0.0, 0.0)


def test_a_serial_clients_half_line_is_dropped_when_it_closes_the_port(emulator, grbl):
    grbl.close()
    first = Client(emulator.pty.path)
    first.port.write(b"G0 X7")
    time.sleep(0.1)
    first.close()
    time.sleep(0.1)
    grbl.port.open()
    assert grbl.send("00 Y10") == ["error:1"]
    assert grbl.wait_idle() == (0.0, 0.0, 0.0)


def test_short_moves_end_idle_exactly_at_their_targets(grbl):
    # the loop used to step on after a move had settled, so the carriage drifted off its
    # target while reporting Idle
    for y in [7.0, 0.0, 3.0, 11.0, 5.0, 0.5, 9.0, 1.0, 13.0, 2.0, 7.5, 0.0]:
        grbl.send(f"G0 Y{y}")
        assert grbl.wait_idle() == (0.0, y, 0.0)


def test_a_second_emulator_refuses_a_port_path_that_exists_and_leaves_it_alone(tmp_path):
    link = tmp_path / "ttyGRBL"
    first = PtyLink(link)
    try:
        with pytest.raises(FileExistsError, match="already exists"):
            PtyLink(link)
        assert os.readlink(link) == first.path
        link.unlink()
        link.symlink_to("/dev/null")  # someone else's link now: not the first emulator's to remove
    finally:
        first.close()
    assert os.readlink(link) == "/dev/null"


def test_the_cli_exits_with_an_error_when_the_port_path_exists(tmp_path):
    link = tmp_path / "ttyGRBL"
    link.symlink_to("/dev/null")
    result = subprocess.run([*CLI, "--port", str(link)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and f"--port {link} already exists" in result.stderr
    assert os.readlink(link) == "/dev/null"


@pytest.fixture
def many_descriptors():
    """Room for this process's 1,100 client sockets (the emulator under test shares it)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    wanted = 4096 if hard == resource.RLIM_INFINITY else min(4096, hard)
    if wanted < 2400:
        pytest.skip(f"the descriptor limit {hard} is too low for 1,100 connections")
    resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, wanted), hard))
    yield
    resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_connections_beyond_the_cap_are_closed_and_the_serial_line_answers(emulator, grbl, many_descriptors):
    clients = []
    try:
        for _ in range(1100):
            clients.append(socket.create_connection(emulator.tcp.address, timeout=5))
        assert grbl.status().startswith("<Idle")
        assert clients[-1].recv(1) == b""  # refused: closed as soon as accepted
        clients[0].sendall(b"?")
        assert clients[0].recv(64).startswith(b"<Idle")
    finally:
        for client in clients:
            client.close()
    time.sleep(0.1)
    with socket.create_connection(emulator.tcp.address, timeout=5) as late:
        late.sendall(b"?")
        assert late.recv(64).startswith(b"<Idle")  # the cap counts clients still connected


@pytest.mark.parametrize(
    "setting, code",
    [
        ("$110=-1", 4),  # what Grbl 1.1h refuses (it takes any rate >= 0: no step-rate check)
        ("$100=-40", 4),
        ("$0=2", 6),  # step pulses are at least 3 us
        ("$0=256", 6),  # Grbl keeps one byte: 0
        ("$999=1", 3),
        ("$1=x", 2),
    ],
)
def test_out_of_range_settings_are_refused_and_nothing_changes(grbl, setting, code):
    before = grbl.send("$$")
    assert grbl.send(setting) == [f"error:{code}"]
    assert grbl.send("$$") == before
    assert grbl.send("$H") == ["ok"]


def test_moves_at_the_highest_rate_and_any_acceleration_end_at_their_targets(grbl):
    try:
        for setting in ["$110=45000", "$111=45000", "$120=99999999999", "$121=99999999999"]:
            assert grbl.send(setting) == ["ok"]  # as Grbl takes them
        for x in [1.0, 301.0, 302.0, 0.5, 0.0]:  # 1 mm at 750 mm/s: planned in one step
            grbl.send(f"G0 X{x} Y{x / 2}")
            assert grbl.wait_idle() == (x, x / 2, 0.0)
    finally:
        for setting in ["$110=8000", "$111=8000", "$120=500", "$121=500"]:
            grbl.send(setting)


@pytest.fixture(scope="module")
def full_size_camera():
    """An emulator whose camera draws full-size (480 x 640) images, as the CLI's default."""
    with unlocked_emulator(ServerConfig(realtime_factor=RTF, camera=("127.0.0.1", 0))) as pair:
        yield pair


def test_a_render_in_progress_does_not_hold_up_the_serial_line(full_size_camera, monkeypatch):
    """While the camera is stuck drawing a frame, the serial line still answers and a whole
    move runs to its end: images never wait on the simulation's thread, nor it on them."""
    client, server = full_size_camera
    renderer = server.camera._renderer
    drawing, release = threading.Event(), threading.Event()
    draw = renderer.render

    def held_render():
        drawing.set()
        release.wait(60)
        return draw()

    monkeypatch.setattr(renderer, "render", held_render)
    url = "http://{}:{}/image.png".format(*server.camera.address)
    images = []
    fetcher = threading.Thread(target=lambda: images.append(urllib.request.urlopen(url, timeout=60).read()))
    fetcher.start()
    try:
        assert drawing.wait(30), "the image request never reached the renderer"
        start_x, y, z = client.wait_idle()
        target = 300.0 if start_x != 300.0 else 0.0
        assert client.status().startswith("<Idle")
        assert client.send(f"G0 X{target}") == ["ok"]
        assert client.wait_idle(timeout_s=60) == (target, y, z)
        assert fetcher.is_alive() and not images  # the frame is still being drawn
    finally:
        release.set()
        fetcher.join(60)
    image = cv2.imdecode(np.frombuffer(images[0], np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == (480, 640, 3)


def test_a_half_sent_http_request_is_dropped_after_the_timeout(emulator):
    with socket.create_connection(emulator.camera.address, timeout=10) as slow:
        slow.sendall(b"GET /image.png HTTP/1.1\r\nHost: localhost\r\n")  # no blank line: unfinished
        start = time.monotonic()
        assert slow.recv(1024) == b""
        assert time.monotonic() - start < REQUEST_TIMEOUT_S + 5.0  # dropped, before the 10 s recv timeout


def test_http_requests_beyond_the_cap_are_answered_503_at_once(emulator):
    """Streams watched hold the answering slots; connections still sending their heads hold
    none (tests/test_camera_slow_clients.py)."""
    held = [socket.create_connection(emulator.camera.address, timeout=10) for _ in range(MAX_CLIENTS)]
    url = "http://{}:{}/state.json".format(*emulator.camera.address)
    try:
        for stream in held:
            stream.sendall(b"GET /stream.mjpg HTTP/1.0\r\n\r\n")
            assert stream.recv(1024).startswith(b"HTTP/1.0 200")
        with pytest.raises(urllib.error.HTTPError, match="503"):
            urllib.request.urlopen(url, timeout=1)  # before the held ones' timeout
    finally:
        for connection in held:
            connection.close()
    deadline = time.monotonic() + 10.0  # a stream's thread sees its client gone at its next frame
    while True:
        try:
            assert b'"state"' in urllib.request.urlopen(url, timeout=10).read()
            break
        except urllib.error.HTTPError as error:
            assert error.code == 503 and time.monotonic() < deadline
            time.sleep(0.05)


def _frames_once_quiet(camera, quiet_s: float = 0.5, within_s: float = 10.0) -> int:
    """The camera's frame count once no frame was drawn for ``quiet_s``: an earlier test's
    stream clients are noticed gone only at their next frame."""
    deadline = time.monotonic() + within_s
    while True:
        before = camera.rendered
        time.sleep(quiet_s)
        if camera.rendered == before:
            return before
        assert time.monotonic() < deadline, "the camera kept drawing frames for no client"


def test_no_frame_is_drawn_for_a_client_that_left(emulator):
    drawn = _frames_once_quiet(emulator.camera)
    for _ in range(10):
        with socket.create_connection(emulator.camera.address, timeout=10) as gone:
            gone.setsockopt(socket.IPPROTO_TCP, socket.TCP_CORK, 1)  # the request leaves with the close
            gone.sendall(b"GET /image.png HTTP/1.0\r\n\r\n")
    time.sleep(0.5)
    assert emulator.camera.rendered == drawn
    url = "http://{}:{}/image.png".format(*emulator.camera.address)
    assert urllib.request.urlopen(url, timeout=10).read().startswith(b"\x89PNG")
    assert emulator.camera.rendered == drawn + 1


def test_clients_leaving_mid_answer_print_no_traceback(full_size_camera, capfd):
    _, server = full_size_camera
    for delay_s in [0.0, 0.002, 0.005, 0.01, 0.02, 0.04, 0.08]:
        with socket.create_connection(server.camera.address, timeout=10) as leaving:
            leaving.sendall(b"GET /image.png HTTP/1.0\r\n\r\n")
            time.sleep(delay_s)
            leaving.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # reset
    time.sleep(0.5)
    assert "Traceback" not in capfd.readouterr().err
