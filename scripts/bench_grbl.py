"""Grbl emulator benchmark: lines/s streamed over the pseudo-terminal, status reports/s.

Run alone with ``python scripts/bench_grbl.py`` or through ``scripts/bench.py``. The emulator
runs on a thread of this process over the default bed; the client is pyserial, as a sender's.
``python scripts/bench_grbl.py --soak [SECONDS]`` is a soak instead: 10 TCP clients polling
status and 4 clients polling the camera's image for 60 s (or SECONDS) at wall-clock speed,
while the pseudo-terminal streams moves; it prints the status rate, the worst ``?`` latency,
and the process's memory and threads at the start and the end.
"""

from __future__ import annotations

import socket
import sys
import threading
import time
import urllib.request
from pathlib import Path

import serial

from lettuce_mj.beds.bed import load_scene
from lettuce_mj.grbl.server import GrblServer, ServerConfig


def _start(realtime_factor: float, **listen: tuple[str, int]) -> tuple[GrblServer, threading.Thread]:
    ready, box = threading.Event(), {}

    def serve() -> None:
        box["server"] = GrblServer(load_scene(), ServerConfig(realtime_factor=realtime_factor, **listen))
        ready.set()
        box["server"].serve()
        box["server"].close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    ready.wait(60)
    return box["server"], thread


def _answer(port: serial.Serial) -> bytes:
    while True:
        line = port.readline()
        if line.startswith((b"ok", b"error")):
            return line


def _counted(port: serial.Serial, lines: list[bytes]) -> float:
    """Lines/s with character counting (at most 128 bytes unanswered)."""
    sent, answered, unanswered = 0, 0, []
    start = time.perf_counter()
    while answered < len(lines):
        while sent < len(lines) and sum(unanswered) + len(lines[sent]) <= 128:
            port.write(lines[sent])
            unanswered.append(len(lines[sent]))
            sent += 1
        _answer(port)
        unanswered.pop(0)
        answered += 1
    return len(lines) / (time.perf_counter() - start)


def _one_by_one(port: serial.Serial, lines: list[bytes]) -> float:
    """Lines/s send-response: one line, wait for its ok."""
    start = time.perf_counter()
    for line in lines:
        port.write(line)
        _answer(port)
    return len(lines) / (time.perf_counter() - start)


def _status_rate(port: serial.Serial, reports: int) -> float:
    start = time.perf_counter()
    for _ in range(reports):
        port.write(b"?")
        while not port.readline().startswith(b"<"):
            pass
    return reports / (time.perf_counter() - start)


def run(quick: bool = False) -> list[dict]:
    count = 300 if quick else 2000
    server, thread = _start(realtime_factor=1.0)
    port = serial.Serial(server.pty.path, 115200, timeout=10)
    try:
        port.write(b"\x18$X\n")
        _answer(port)
        modal = [b"G21 G90 G94 F3000\n"] * count  # parsed, nothing to move
        # short feed moves: 15 planned ahead, each 0.5 mm at 3000 mm/min takes ~70 ms to run
        moves = [f"G1 X{0.5 * (i % 2 + 1):.1f} F3000\n".encode() for i in range(count // 20)]
        rows = [
            {
                "benchmark": "G-code lines, character counting",
                "value": _counted(port, modal),
                "unit": "lines/s",
            },
            {
                "benchmark": "G-code lines, send-response",
                "value": _one_by_one(port, modal),
                "unit": "lines/s",
            },
            {"benchmark": "status reports, idle", "value": _status_rate(port, count), "unit": "reports/s"},
        ]
        port.write(b"G1 X700 F600\n")  # 70 s at wall-clock speed: reports while moving
        _answer(port)
        rows.append(
            {"benchmark": "status reports, moving", "value": _status_rate(port, count), "unit": "reports/s"}
        )
        port.write(b"\x18$X\n")
        _answer(port)
        rows.append(
            {
                "benchmark": "0.5 mm feed moves, character counting",
                "value": _counted(port, moves),
                "unit": "lines/s",
            }
        )
    finally:
        port.close()
        server.stop()
        thread.join(10)
    return rows


def _process() -> str:
    lines = Path("/proc/self/status").read_text().splitlines()
    status = dict(line.split(":", 1) for line in lines)
    return f"RSS {status['VmRSS'].strip()}, {threading.active_count()} threads"


def _status_poller(address: tuple[str, int], stop: threading.Event, latencies: list[float]) -> None:
    """Polls ``?`` over TCP every 50 ms; every link hears every answer, so the first report
    after each ``?`` times it."""
    with socket.create_connection(address, timeout=30) as connection:
        reader = connection.makefile("rb")
        while not stop.is_set():
            start = time.perf_counter()
            connection.sendall(b"?")
            while not reader.readline().startswith(b"<"):
                pass
            latencies.append(time.perf_counter() - start)
            time.sleep(0.05)


def _image_poller(url: str, stop: threading.Event, images: list[int]) -> None:
    while not stop.is_set():
        images.append(len(urllib.request.urlopen(url, timeout=30).read()))


def soak(seconds: float = 60.0) -> None:
    listen = {"tcp": ("127.0.0.1", 0), "camera": ("127.0.0.1", 0)}
    server, thread = _start(realtime_factor=1.0, **listen)
    print(f"start: {_process()}")
    port = serial.Serial(server.pty.path, 115200, timeout=30)
    stop, latencies, images = threading.Event(), [], []
    url = "http://{}:{}/image.png".format(*server.camera.address)
    clients = [
        *(
            threading.Thread(target=_status_poller, args=(server.tcp.address, stop, latencies))
            for _ in range(10)
        ),
        *(threading.Thread(target=_image_poller, args=(url, stop, images)) for _ in range(4)),
    ]
    try:
        port.write(b"\x18$X\n")
        _answer(port)
        for client in clients:
            client.start()
        print(f"clients connected: {_process()}")
        start, moves = time.perf_counter(), 0
        while time.perf_counter() - start < seconds:
            port.write(f"G1 X{300 * (moves % 2 + 1)} Y{100 * (moves % 3)} F8000\n".encode())
            _answer(port)
            moves += 1
            time.sleep(0.5)
        elapsed = time.perf_counter() - start
        end = _process()
    finally:
        stop.set()
        for client in clients:
            client.join(30)
        port.close()
        server.stop()
        thread.join(10)
    print(f"{seconds:g} s, 10 TCP status pollers, 4 image pollers, {moves} moves planned")
    print(f"status reports: {len(latencies) / elapsed:.1f}/s, worst ? latency {max(latencies) * 1000:.1f} ms")
    print(f"images: {len(images) / elapsed:.1f}/s")
    print(f"end: {end}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--soak"]:
        soak(*(float(arg) for arg in sys.argv[2:3]))
    else:
        for row in run():
            print(f"{row['benchmark']}: {row['value']:.4g} {row['unit']}")
