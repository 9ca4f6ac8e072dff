"""Scripted fakes of the driver's peers, each able to misbehave on purpose: a Grbl 1.1
controller over TCP (the driver reaches it as ``socket://127.0.0.1:PORT``) and an MJPEG
camera over HTTP whose frames show where the fake controller's carriage is.

The controller keeps a positive machine space ($130 x $131 mm, 0 where it homes) and moves
each target in a few milliseconds. It records every motion target in machine coordinates
(:attr:`FakeGrbl.targets_mm`) and when a feed hold (``!``) came, so that a test can check
what the driver asked of it. The camera draws the carriage's machine x and y as the gray
levels of the frame's left and right halves (:func:`position_from_gray`), so that a stored
image says where it was taken."""

from __future__ import annotations

import contextlib
import re
import socket
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np

TRAVEL_MM = 800.0
SPEED_MM_S = 20_000.0  # a fake carriage: 800 mm in 40 ms
MM_PER_LEVEL = 4.0  # the camera's gray level per mm of machine position
BANNER = "Grbl 1.1h ['$' for help]"
BOUNDARY = "frame"
FRAME_SHAPE = (48, 64)
_MOTION = re.compile(r"(G53 ?)?G0?[01](?![0-9.])")
_AXIS = re.compile(r"([XYZ])(-?[0-9.]+|nan|inf)", re.IGNORECASE)


@dataclass
class Controller:
    """How the fake Grbl behaves; each misbehaviour starts at motion line ``after`` (0: the first)."""

    report_delay_s: float = 0.0  # '?' answered this late
    wco_every: int = 1  # WCO in one report in this many (real Grbl: one in 10 to 30, and after a change)
    wco_after_change: bool = True  # WCO in the report right after an offset change, as Grbl 1.1 sends it
    banner_on_connect: bool = False  # an Arduino resetting when its port opens
    after: int = 3
    drop_ok: bool = False  # the dwell's ok never comes (Idle reported)
    garble_ok: bool = False  # the dwell's ok comes as noise
    double_ok: bool = False  # every motion line answered twice...
    start_lag_s: float = 0.0  # ...and its motion starts this late
    alarm_state: bool = False  # Alarm reported, without an ALARM:N line
    position_text: str | None = None  # e.g. "nan,nan,0" or "400": what MPos says instead
    offset_change_mm: tuple[float, float] | None = None  # G92-like shift of WCO at the machine
    stall: bool = False  # nothing answered any more, the port open
    hang_up: bool = False  # the connection closed (a bridge or cable gone)
    wpos: bool = False  # reports WPos (MPos less WCO), as with $10=0
    run_forever: bool = False  # Run reported, the move never ends
    ignore_moves: bool = False  # motion lines answered ok, nothing moves (Idle where it was)
    operator_hold_s: float = 0.0  # each move held (Hold:0) this long at its start, then resumed
    travel_text: str = f"{TRAVEL_MM:g}"  # what $130 and $131 say
    wco_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class _Motion:
    start_mm: np.ndarray
    end_mm: np.ndarray
    begins_s: float
    ends_s: float


class FakeGrbl:
    """A fake Grbl 1.1 on 127.0.0.1 (one client at a time), behaving as ``controller`` says."""

    def __init__(
        self, controller: Controller | None = None, start_mm: tuple[float, float] = (0.0, 0.0)
    ) -> None:
        self.controller = controller or Controller()
        self.lock = threading.Lock()
        self.mpos_mm = np.array([*start_mm, 0.0])
        self.wco_mm = np.array(self.controller.wco_mm, dtype=float)
        self.targets_mm: list[np.ndarray] = []  # every motion target, in machine coordinates
        self.received: list[str] = []  # every line, as it came
        self.hold_times: list[float] = []  # when each '!' came
        self.fault_time: float | None = None  # when the misbehaviour began
        self.motion: _Motion | None = None
        self.wco_due = True
        self._reports = 0
        self._motion_lines = 0
        self._stop = threading.Event()
        self._listener = socket.create_server(("127.0.0.1", 0))
        self._listener.settimeout(0.1)
        self.url = f"socket://127.0.0.1:{self._listener.getsockname()[1]}"
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    # -- the carriage ---------------------------------------------------------------------
    def position(self, now: float | None = None) -> np.ndarray:
        """The machine position now (mm), the move in progress interpolated."""
        with self.lock:
            return self._position(time.monotonic() if now is None else now)

    def _position(self, now: float) -> np.ndarray:
        motion = self.motion
        if motion is None:
            return self.mpos_mm.copy()
        if self.hold_times:
            now = min(now, self.hold_times[0])  # held: stopped where it was
        share = np.clip((now - motion.begins_s) / max(motion.ends_s - motion.begins_s, 1e-9), 0.0, 1.0)
        return motion.start_mm + share * (motion.end_mm - motion.start_mm)

    def _moving(self, now: float) -> bool:
        forever = self.controller.run_forever and self._faulty()
        return self.motion is not None and (now < self.motion.ends_s or forever)

    def _faulty(self) -> bool:
        return self._motion_lines > self.controller.after

    def held_since(self, since_s: float, timeout_s: float = 5.0) -> bool:
        """Whether a feed hold came after ``since_s`` (waiting up to ``timeout_s`` for it to be read)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if self.hold_times and self.hold_times[-1] >= since_s:
                    return True
            time.sleep(0.01)
        return False

    # -- the line -------------------------------------------------------------------------
    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self._listener.accept()
            except TimeoutError:
                continue
            with client:
                self._talk(client)

    def _talk(self, client: socket.socket) -> None:
        client.settimeout(0.002)
        out: list[tuple[float, bytes]] = []  # (when due, bytes)
        lines: list[str] = []  # received, not yet run
        if self.controller.banner_on_connect:
            out.append((time.monotonic(), f"\r\n{BANNER}\r\n".encode()))
        buffer = b""
        while not self._stop.is_set():
            try:
                chunk = client.recv(4096)
                if not chunk:
                    return
            except TimeoutError:
                chunk = b""
            except OSError:
                return
            now = time.monotonic()
            for byte in chunk:
                if byte == ord("?"):
                    out.append((now + self.controller.report_delay_s, b""))  # drawn when due
                elif byte == ord("!"):
                    with self.lock:
                        self.hold_times.append(now)
                elif byte == ord("~") or byte > 0x7F:
                    pass
                elif byte == ord("\n"):
                    lines.append(buffer.decode("ascii", "replace").strip())
                    buffer = b""
                else:
                    buffer += bytes([byte])
            while lines and self._ready_for(lines[0], now):
                out.extend((now, text.encode()) for text in self._run(lines.pop(0), now))
            due = [item for item in out if item[0] <= now]
            out = [item for item in out if item[0] > now]
            if self.controller.stall and self._faulty():
                continue  # heard, never answered
            if self.controller.hang_up and self._faulty():
                return
            data = b"".join(payload or self._report(now).encode() for _, payload in due)
            if data:
                try:
                    client.sendall(data)
                except OSError:
                    return

    def _ready_for(self, line: str, now: float) -> bool:
        """Grbl's planner runs a dwell (and the next move) once the motion before it has ended."""
        with self.lock:
            if self.hold_times and self.motion is not None:
                return False  # held: nothing more runs
            return not self._moving(now)

    def _run(self, line: str, now: float) -> list[str]:
        controller = self.controller
        self.received.append(line)
        if line == "$$":
            travel = controller.travel_text
            settings = {110: 20000, 111: 20000, 120: 5000, 121: 5000, 23: 3, 27: 1, 130: travel, 131: travel}
            return [f"${n}={v}\r\n" for n, v in settings.items()] + ["ok\r\n"]
        if line == "$I":
            return ["[VER:1.1h.20190830:]\r\n", "[OPT:VZL,15,128]\r\n", "ok\r\n"]
        words = line.upper()
        if _MOTION.match(words):
            return self._motion_line(words, now)
        if words.startswith("G4"):
            if self._faulty() and controller.drop_ok:
                return []
            if self._faulty() and controller.garble_ok:
                return ["o\x00k\r\n"]
        return ["ok\r\n"]

    def _motion_line(self, words: str, now: float) -> list[str]:
        controller = self.controller
        self._motion_lines += 1
        if self._faulty() and self.fault_time is None:
            self.fault_time = now
            if controller.offset_change_mm is not None:
                with self.lock:
                    self.wco_mm[:2] += controller.offset_change_mm
                    self.wco_due = True
        axes = {name.upper(): float(value) for name, value in _AXIS.findall(words.split("F")[0])}
        with self.lock:
            start = self._position(now)
            offset = np.zeros(3) if "G53" in words else self.wco_mm
            end = start.copy()
            for index, name in enumerate("XY"):
                if name in axes:
                    end[index] = axes[name] + offset[index]
            self.targets_mm.append(end.copy())
            if controller.ignore_moves and self._faulty():
                return ["ok\r\n"]
            if not np.all(np.isfinite(end[:2]) & (end[:2] >= 0) & (end[:2] <= TRAVEL_MM)):
                return ["error:15\r\n"]  # soft limits would refuse it; the test's invariant sees it
            lag = controller.start_lag_s if controller.double_ok else 0.0
            if self._faulty():
                lag += controller.operator_hold_s
            distance = float(np.hypot(*(end - start)[:2]))
            begins = now + lag
            self.mpos_mm = end
            self.motion = _Motion(start, end, begins, begins + 0.002 + distance / SPEED_MM_S)
        return ["ok\r\n", "ok\r\n"] if controller.double_ok else ["ok\r\n"]

    def _report(self, now: float) -> str:
        controller = self.controller
        with self.lock:
            moving = self._moving(now) and not (self.motion is not None and now < self.motion.begins_s)
            position = self._position(now)
            state = "Run" if moving else "Idle"
            if controller.operator_hold_s and self.motion is not None and now < self.motion.begins_s:
                state = "Hold:0"
            if self.hold_times and self.motion is not None:
                state = "Hold:0"
            if controller.alarm_state and self._faulty():
                state = "Alarm"
            self._reports += 1
            wco = ""
            if (controller.wco_after_change and self.wco_due) or self._reports % controller.wco_every == 0:
                wco = "|WCO:{:.3f},{:.3f},{:.3f}".format(*self.wco_mm)
                self.wco_due = False
        shown = position - self.wco_mm if controller.wpos else position
        text = "{:.3f},{:.3f},{:.3f}".format(*shown)
        if controller.position_text is not None and self._faulty():
            text = controller.position_text
        kind = "WPos" if controller.wpos else "MPos"
        return f"<{state}|{kind}:{text}|FS:0,0{wco}>\r\n"

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self._listener.close()


def position_from_gray(gray: np.ndarray) -> np.ndarray:
    """The machine x and y (mm) a :class:`FakeCamera` frame shows (to about 2 levels: 8 mm)."""
    width = gray.shape[1]
    return np.array([gray[:, : width // 2 - 4].mean(), gray[:, width // 2 + 4 :].mean()]) * MM_PER_LEVEL


@dataclass
class Camera:
    """How the fake camera behaves; each misbehaviour starts at frame ``after``."""

    after: int = 20
    corrupt_every: int = 0  # every n-th frame from ``after`` on is not a JPEG
    resize_to: tuple[int, int] | None = None  # (height, width) of the frames from ``after`` on
    stall: bool = False  # no frames from ``after`` on, the connection open
    frames_s: float = 0.01


@dataclass
class FakeCamera:
    """An MJPEG camera on 127.0.0.1 over ``grbl``'s carriage (:attr:`url`)."""

    grbl: FakeGrbl
    camera: Camera = field(default_factory=Camera)
    port: int = 0  # 0: any free one

    def __post_init__(self) -> None:
        fake = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                self.send_response(200)
                self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
                self.end_headers()
                with contextlib.suppress(OSError):  # the driver closed it
                    fake._stream(self.wfile)

            def log_message(self, *args: object) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        self.server.daemon_threads = True
        self.port = self.server.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}/stream.mjpg"
        self.sent = 0
        self._thread = threading.Thread(target=self.server.serve_forever, args=(0.05,), daemon=True)
        self._thread.start()

    def _stream(self, out) -> None:  # type: ignore[no-untyped-def]
        camera = self.camera
        while True:
            index, self.sent = self.sent, self.sent + 1
            late = index >= camera.after
            if late and camera.stall:
                time.sleep(30)
                return
            x, y = self.grbl.position()[:2] / MM_PER_LEVEL
            height, width = camera.resize_to if late and camera.resize_to else FRAME_SHAPE
            image = np.zeros((height, width, 3), np.uint8)
            image[:, : width // 2] = np.clip(x, 0, 255)
            image[:, width // 2 :] = np.clip(y, 0, 255)
            jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()
            if late and camera.corrupt_every and (index - camera.after) % camera.corrupt_every == 0:
                jpeg = b"\xff\xd8" + bytes(range(256)) * 4 + b"\xff\xd9"  # a JPEG's markers, nothing inside
            head = f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n"
            out.write(head.encode() + jpeg + b"\r\n")
            out.flush()
            time.sleep(camera.frames_s)

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
