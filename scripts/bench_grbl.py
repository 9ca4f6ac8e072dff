"""Grbl emulator benchmark: lines/s streamed over the pseudo-terminal, status reports/s.

Run alone with ``python scripts/bench_grbl.py`` or through ``scripts/bench.py``. The emulator
runs on a thread of this process over the default bed; the client is pyserial, as a sender's.
"""

from __future__ import annotations

import threading
import time

import serial

from lettuce_mj.beds.bed import load_scene
from lettuce_mj.grbl.server import GrblServer, ServerConfig


def _start(realtime_factor: float) -> tuple[GrblServer, threading.Thread]:
    ready, box = threading.Event(), {}

    def serve() -> None:
        box["server"] = GrblServer(load_scene(), ServerConfig(realtime_factor=realtime_factor))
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


if __name__ == "__main__":
    for row in run():
        print(f"{row['benchmark']}: {row['value']:.4g} {row['unit']}")
