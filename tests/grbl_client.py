"""The Grbl emulator in a background thread, and a small pyserial client of its port."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import serial

from lettuce_mj.grbl.server import GrblServer, ServerConfig
from lettuce_mj.sim.scene import Marker, marker_scene

RTF = 20.0  # simulated seconds per wall-clock second in the emulator tests
CLI = [sys.executable, "-c", "from lettuce_mj.cli.main import main; main()", "grbl"]


class ServerThread:
    """A :class:`GrblServer` over a one-marker bed, built and run on its own thread (which owns GL)."""

    def __init__(self, config: ServerConfig) -> None:
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(config,), daemon=True)
        self._thread.start()
        if not self._ready.wait(60):
            raise RuntimeError("the Grbl emulator did not start")

    def _run(self, config: ServerConfig) -> None:
        self.server = GrblServer(marker_scene([Marker(300.0, 400.0)]), config)
        self._ready.set()
        try:
            self.server.serve()
        finally:
            self.server.close()

    def stop(self) -> None:
        self.server.stop()
        self._thread.join(10)


class Client:
    """Grbl's serial line as a sender sees it: lines out, ``ok``/``error:N``/reports back."""

    def __init__(self, path: str) -> None:
        self.port = serial.Serial(path, 115200, timeout=5)
        self.port.reset_input_buffer()

    def readline(self) -> str:
        line = self.port.readline()
        if not line.endswith(b"\n"):
            raise TimeoutError(f"no answer from the emulator (read {line!r})")
        return line.decode("ascii").strip()

    def send(self, line: str) -> list[str]:
        """One line, send-response style: the lines answered up to its ``ok`` or ``error:N``."""
        self.port.write(line.encode("ascii") + b"\n")
        answer = []
        while not answer or not (answer[-1] == "ok" or answer[-1].startswith(("error:", "ALARM:"))):
            answer.append(self.readline())
        return answer

    def status(self) -> str:
        self.port.write(b"?")
        while not (line := self.readline()).startswith("<"):
            pass
        return line

    def state_and_position(self) -> tuple[str, tuple[float, ...]]:
        fields = self.status().strip("<>").split("|")
        return fields[0], tuple(float(v) for v in fields[1].removeprefix("MPos:").split(","))

    def reset(self) -> list[str]:
        """Ctrl-X; the lines up to the banner's end (the unlock hint when in alarm)."""
        self.port.write(b"\x18")
        lines = []
        while not lines or not lines[-1].startswith("Grbl "):
            lines.append(self.readline())
        time.sleep(0.05)
        while self.port.in_waiting:
            lines.append(self.readline())
        return lines

    def wait_idle(self, timeout_s: float = 20.0) -> tuple[float, ...]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            state, position = self.state_and_position()
            if state == "Idle":
                return position
            time.sleep(0.02)
        raise TimeoutError(f"still {state} after {timeout_s} s")

    def close(self) -> None:
        self.port.close()


@contextmanager
def unlocked_emulator(config: ServerConfig) -> Iterator[tuple[Client, GrblServer]]:
    """An emulator of its own on ``config``, and a client that reset and unlocked it."""
    thread = ServerThread(config)
    client = Client(thread.server.pty.path)
    try:
        client.reset()
        client.send("$X")
        yield client, thread.server
    finally:
        client.close()
        thread.stop()
