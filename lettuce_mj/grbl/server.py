"""The emulator's loop: serial bytes in, MuJoCo steps in simulated time, answers out.

One thread steps MuJoCo and speaks the protocol; the camera's images are drawn on a thread
of their own (:mod:`lettuce_mj.grbl.view`), so that no render holds up the serial line.
Simulated time follows the wall clock times ``realtime_factor``: 1 moves like the real
machine; higher values run moves faster for tests and batch scripts. When the loop cannot
keep up (stepping costs about 30 us of CPU per 2 ms step), it runs as fast as it can.
"""

from __future__ import annotations

import selectors
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lettuce_mj.grbl.camera import CameraChannel
from lettuce_mj.grbl.machine import Machine
from lettuce_mj.grbl.motion import Axes
from lettuce_mj.grbl.protocol import Protocol
from lettuce_mj.grbl.transport import MAX_TCP_CLIENTS, Link, PtyLink, TcpListener
from lettuce_mj.grbl.view import CameraView
from lettuce_mj.sim.gantry import Gantry, GantryConfig
from lettuce_mj.sim.scene import Scene

MAX_STEPS_PER_TURN = 200  # physics steps between two writes of the answers (a few ms)
IDLE_POLL_S = 0.02


@dataclass(frozen=True)
class ServerConfig:
    """Where the emulator listens and how fast simulated time runs."""

    realtime_factor: float = 1.0
    port_link: Path | None = None
    tcp: tuple[str, int] | None = None
    camera: tuple[str, int] | None = None
    image_size: tuple[int, int] = (480, 640)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.realtime_factor) and self.realtime_factor > 0):
            raise ValueError(
                f"realtime_factor={self.realtime_factor}; give a number > 0 (1 = wall-clock speed)"
            )


class GrblServer:
    """A :class:`Machine` over a scene's gantry, on a pseudo-terminal (and TCP, and HTTP)."""

    def __init__(self, scene: Scene, config: ServerConfig | None = None) -> None:
        self.config = config or ServerConfig()
        self.gantry = Gantry(scene, GantryConfig(channels=("rgb",), rgb_size=self.config.image_size))
        self.machine = Machine(Axes(self.gantry.model, self.gantry.data))
        self.protocol = Protocol(self.machine)
        self.pty = PtyLink(self.config.port_link)
        self.links: list[Link] = [self.pty]
        self.tcp = TcpListener(*self.config.tcp) if self.config.tcp else None
        self._selector = selectors.DefaultSelector()  # epoll: no limit on descriptor numbers
        if self.tcp:
            self._selector.register(self.tcp, selectors.EVENT_READ)
        self.camera = (
            CameraChannel(*self.config.camera, renderer=CameraView(self.gantry), state=self._state)
            if self.config.camera
            else None
        )
        self._stop = threading.Event()

    def serve(self) -> None:
        """Run until :meth:`stop` (from any thread)."""
        model, data = self.gantry.model, self.gantry.data
        step_wall_s = model.opt.timestep / self.config.realtime_factor
        clock_wall, clock_sim = time.monotonic(), data.time
        wait_s = IDLE_POLL_S
        while not self._stop.is_set():
            moving = self.machine.needs_time
            self._read(timeout=wait_s if not moving else min(wait_s, step_wall_s))
            self.protocol.run_lines()
            wait_s = IDLE_POLL_S
            if self.machine.needs_time:
                if not moving:  # starting to move: simulated time starts from the wall clock now
                    clock_wall, clock_sim = time.monotonic(), data.time
                due = clock_sim + (time.monotonic() - clock_wall) * self.config.realtime_factor
                steps = int((due - data.time) / model.opt.timestep)
                if steps > MAX_STEPS_PER_TURN:  # behind: run flat out, do not try to catch up later
                    steps = MAX_STEPS_PER_TURN
                    clock_wall, clock_sim = time.monotonic(), data.time + steps * model.opt.timestep
                for _ in range(steps):
                    if not self.machine.needs_time:  # settled: stepping on would let it drift
                        break
                    self.machine.step()
                    self._read(timeout=0)  # real-time commands act before the next step
                    self.protocol.run_lines()
                # until the next step is due, wait for bytes from the line instead of sleeping
                wait_s = max(0.0, (data.time + model.opt.timestep - due) / self.config.realtime_factor)
            self._write()

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        for link in self.links:
            link.close()
        if self.tcp:
            self.tcp.close()
        if self.camera:
            self.camera.close()
        self._selector.close()
        self.gantry.close()

    def _read(self, timeout: float) -> None:
        if self.pty.reopened():
            self._selector.register(self.pty, selectors.EVENT_READ)
        for key, _ in self._selector.select(timeout):
            if key.fileobj is self.tcp:
                self._accept()
                continue
            link = key.fileobj
            self.protocol.receive(link.read())
            if link.closed:
                self._selector.unregister(link)
                self.protocol.drop_partial_line()
                if link is not self.pty:  # the terminal stays, for the next sender
                    link.close()
                    self.links.remove(link)

    def _accept(self) -> None:
        while (client := self.tcp.accept()) is not None:
            if len(self.links) - 1 >= MAX_TCP_CLIENTS:
                client.close()
                continue
            self.links.append(client)
            self._selector.register(client, selectors.EVENT_READ)

    def _write(self) -> None:
        if self.machine.out:
            data = "".join(f"{line}\r\n" for line in self.machine.out).encode("ascii")
            self.machine.out.clear()
            for link in self.links:
                link.write(data)
        else:
            for link in self.links:
                link.flush()

    def _state(self) -> dict:
        return {
            "state": self.machine.state.value,
            "mpos_mm": self.machine.axes.position_mm().round(3).tolist(),
            "time_s": self.gantry.time_s,
            "lost_bytes": self.protocol.lost_bytes,  # received while the 128-byte buffer was full
        }
