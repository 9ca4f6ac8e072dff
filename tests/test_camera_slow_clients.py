"""The emulator's HTTP camera against slow clients (slowloris): a request head has one deadline
as a whole, and connections trickling their heads never keep a real client from an answer
(issue 35). Real sockets on 127.0.0.1, a camera channel of a flat renderer."""

import json
import socket
import threading
import time
import urllib.request

import numpy as np
import pytest

from lettuce_mj.grbl.camera import MAX_CLIENTS, MAX_HEAD_BYTES, MAX_WAITING, REQUEST_TIMEOUT_S, CameraChannel

TRICKLE_S = 0.2  # one byte this often: each read is quick, the head never ends


class FlatRenderer:
    def render(self) -> np.ndarray:
        return np.zeros((48, 64, 3), np.uint8)

    def close(self) -> None:
        pass


@pytest.fixture
def camera():
    channel = CameraChannel(
        "127.0.0.1", 0, FlatRenderer(), lambda: {"state": "Idle", "mpos_mm": [1.0, 2.0, 0.0]}
    )
    yield channel
    channel.close()


def trickle(address: tuple[str, int], stop: threading.Event, connected: threading.Semaphore) -> None:
    """A slowloris connection: a request head one byte at a time, reconnecting when dropped."""
    while not stop.is_set():
        try:
            with socket.create_connection(address, timeout=5) as slow:
                slow.sendall(b"GET /state.json HTTP/1.1\r\nX-Slow: ")
                connected.release()
                while not stop.wait(TRICKLE_S):
                    slow.sendall(b"a")
        except OSError:
            pass  # dropped: again


def connections(address: tuple[str, int], count: int) -> list[socket.socket]:
    """``count`` connections that send nothing, opened at a pace the server accepts them at
    (a burst would overflow its listen queue: the kernel would delay them by seconds)."""
    opened = []
    for _ in range(count):
        opened.append(socket.create_connection(address, timeout=10))
        time.sleep(0.002)
    return opened


def state_within(camera: CameraChannel, timeout_s: float) -> float:
    """Seconds a real client waits for ``/state.json`` (its answer checked)."""
    url = "http://{}:{}/state.json".format(*camera.address)
    start = time.monotonic()
    with urllib.request.urlopen(url, timeout=timeout_s) as answer:
        assert json.loads(answer.read())["mpos_mm"] == [1.0, 2.0, 0.0]
    return time.monotonic() - start


def test_a_request_head_trickling_in_is_dropped_at_one_deadline_for_the_whole_head(camera):
    with socket.create_connection(camera.address, timeout=5) as slow:
        slow.sendall(b"GET /state.json HTTP/1.1\r\n")
        start, answer = time.monotonic(), None
        try:
            while time.monotonic() - start < REQUEST_TIMEOUT_S + 5.0:
                slow.sendall(b"X")  # well within the timeout of each read
                slow.settimeout(TRICKLE_S)
                try:
                    answer = slow.recv(1024)
                    break
                except TimeoutError:
                    continue
        except OSError:  # reset while sending: dropped too
            answer = b""
        elapsed = time.monotonic() - start
    assert answer == b"" and elapsed < REQUEST_TIMEOUT_S + 5.0, (answer, elapsed)


@pytest.mark.parametrize("slow_clients", [MAX_CLIENTS, 2 * MAX_CLIENTS])
def test_slow_clients_holding_connections_never_keep_a_real_client_from_its_state(camera, slow_clients):
    stop, connected = threading.Event(), threading.Semaphore(0)
    attackers = [
        threading.Thread(target=trickle, args=(camera.address, stop, connected)) for _ in range(slow_clients)
    ]
    for attacker in attackers:
        attacker.start()
    try:
        assert all(connected.acquire(timeout=10) for _ in attackers)
        time.sleep(0.3)  # every one of them trickling
        waits = [state_within(camera, timeout_s=10.0) for _ in range(5)]
        time.sleep(0.3)
        waits.append(state_within(camera, timeout_s=10.0))
    finally:
        stop.set()
        for attacker in attackers:
            attacker.join(10)
    assert max(waits) < 3.0, waits  # each within a bound, while the slow ones trickle on


def test_connections_beyond_the_waiting_cap_drop_the_one_waiting_longest(camera):
    held = connections(camera.address, MAX_WAITING)
    try:
        with socket.create_connection(camera.address, timeout=10) as newest:
            held[0].settimeout(1.0)
            assert held[0].recv(1024) == b""  # the oldest, at once: before the head deadline
            newest.sendall(b"GET /state.json HTTP/1.0\r\n\r\n")
            answer = b"".join(iter(lambda: newest.recv(4096), b""))  # until the server closes
            assert answer.startswith(b"HTTP/1.0 200") and b'"mpos_mm"' in answer
    finally:
        for connection in held:
            connection.close()


def test_a_request_head_longer_than_the_bound_is_answered_431_without_waiting_for_its_end(camera):
    pad = b"".join(b"X-Pad-%02d: %s\r\n" % (i, b"a" * 3000) for i in range(60))
    head = (b"GET /state.json HTTP/1.0\r\n" + pad)[:MAX_HEAD_BYTES]  # exactly the bound, no blank line
    with socket.create_connection(camera.address, timeout=10) as client:
        start = time.monotonic()
        client.sendall(head)
        answer = b"".join(iter(lambda: client.recv(4096), b""))
        elapsed = time.monotonic() - start
    assert answer.startswith(b"HTTP/1.0 431") and elapsed < REQUEST_TIMEOUT_S, (answer[:80], elapsed)
