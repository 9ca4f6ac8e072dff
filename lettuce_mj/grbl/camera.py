"""The camera side channel: the robot's camera is not on Grbl's serial line, so the current
image is served over HTTP, rendered at the gantry's position at the moment it is drawn.

``GET /image.png`` is the camera's RGB image (PNG); ``GET /stream.mjpg`` is the camera as an
MJPEG stream (``multipart/x-mixed-replace``, as webcam servers such as mjpg-streamer send
it: OpenCV's ``VideoCapture`` and browsers read it), :data:`STREAM_FPS` frames a second of the
view at that moment; ``GET /state.json`` is the machine state, its position in mm, the
simulated time and the bytes lost to a full receive buffer.

Requests never wait on the simulation's thread: one render thread of its own draws the images
(its OpenGL context stays on it), one frame for all the requests waiting when it starts, and
none for clients that have already gone. Stream frames are drawn while someone watches and
every stream client gets the same frames (a slow one skips to the newest); each part carries,
besides its JPEG, ``X-Timestamp`` (the wall-clock time it was drawn, as mjpg-streamer's) and
``X-MPos`` (the joints it shows, in mm: the truth a driver's positions can be measured
against).

Slow clients cannot starve the others: a request head (its line and headers) must arrive
whole within :data:`REQUEST_TIMEOUT_S` of the connection, however slowly it trickles, and a
connection still sending its head holds no answering slot. At most :data:`MAX_WAITING`
connections wait for their heads (beyond that, the one waiting longest is dropped) and at
most :data:`MAX_CLIENTS` requests are answered at once (more get 503); a stream client that
stops reading for :data:`REQUEST_TIMEOUT_S` is dropped.
"""

from __future__ import annotations

import contextlib
import http.client
import io
import json
import queue
import select
import socket
import sys
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Protocol

import cv2
import numpy as np

MAX_CLIENTS = 8  # requests answered at once (streams included)
MAX_WAITING = 64  # connections still sending their request heads
REQUEST_TIMEOUT_S = 2.0  # for a whole request head; for each write of an answer
MAX_HEAD_BYTES = 128 * 1024  # of a request head (a client's is a few hundred; a line, 64 KiB)
RENDER_TIMEOUT_S = 10.0
STREAM_FPS = 30.0
JPEG_QUALITY = 90
BOUNDARY = "frame"


class Renderer(Protocol):
    """Draws the camera's current view; both methods are called on the render thread only."""

    def render(self) -> np.ndarray: ...

    def close(self) -> None: ...


class _ImageRequest:
    def __init__(self, connection: socket.socket) -> None:
        self.connection = connection
        self.done = threading.Event()
        self.png: bytes | None = None  # stays None for a client that left before its frame

    def client_left(self) -> bool:
        """Whether the client closed its side (it will read no answer)."""
        poll = select.poll()  # not select(): it fails on descriptors past 1023
        poll.register(self.connection, select.POLLIN)
        if not poll.poll(0):
            return False
        try:
            return self.connection.recv(1, socket.MSG_PEEK) == b""
        except OSError:
            return True


class _Stream:
    """The newest stream part (headers and JPEG) for every watcher to take."""

    def __init__(self) -> None:
        self._changed = threading.Condition()
        self.watchers = 0
        self.number = 0  # parts published so far
        self.part = b""
        self.closed = False

    def watch(self, joined: bool) -> None:
        with self._changed:
            self.watchers += 1 if joined else -1

    def publish(self, part: bytes) -> None:
        with self._changed:
            self.number, self.part = self.number + 1, part
            self._changed.notify_all()

    def close(self) -> None:
        with self._changed:
            self.closed = True
            self._changed.notify_all()

    def after(self, number: int) -> tuple[int, bytes] | None:
        """The newest part after part ``number``; None once closed or when none comes in time."""
        with self._changed:
            self._changed.wait_for(lambda: self.closed or self.number > number, RENDER_TIMEOUT_S)
            return None if self.closed or self.number <= number else (self.number, self.part)


class _HeadReader(io.RawIOBase):
    """A connection's first :data:`MAX_HEAD_BYTES` until ``deadline`` (``time.monotonic()``):
    a socket timeout bounds each read only, so a client sending a byte a second would
    otherwise never be dropped."""

    def __init__(self, connection: socket.socket, deadline: float) -> None:
        self._connection = connection
        self._deadline = deadline
        self._left = MAX_HEAD_BYTES

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: memoryview) -> int:
        left_s = self._deadline - time.monotonic()
        if left_s <= 0:
            raise TimeoutError(f"no whole request head within {REQUEST_TIMEOUT_S} s")
        if not self._left:  # parse_request answers 431
            raise http.client.LineTooLong(f"a request head of over {MAX_HEAD_BYTES} bytes")
        self._connection.settimeout(left_s)
        try:
            received = self._connection.recv_into(memoryview(buffer)[: self._left])
            self._left -= received
            return received
        finally:
            self._connection.settimeout(REQUEST_TIMEOUT_S)  # the bound of each write again


class _BoundedServer(ThreadingHTTPServer):
    """One thread per connection: at most ``max_waiting`` still sending their request heads
    (a newcomer drops the one waiting longest), at most ``max_clients`` being answered (the
    handler answers 503 beyond); quiet about clients that leave."""

    daemon_threads = True

    def __init__(self, address: tuple[str, int], handler: type, max_clients: int, max_waiting: int) -> None:
        super().__init__(address, handler)
        self._answering = threading.BoundedSemaphore(max_clients)
        self._max_waiting = max_waiting
        self._lock = threading.Lock()
        self._waiting: dict[socket.socket, None] = {}  # still sending their heads, oldest first
        self._answered: set[socket.socket] = set()  # holding an answering slot

    def process_request(self, request: socket.socket, client_address: tuple) -> None:
        with self._lock:
            if len(self._waiting) >= self._max_waiting:
                oldest = next(iter(self._waiting))
                del self._waiting[oldest]
                with contextlib.suppress(OSError):  # gone already
                    oldest.shutdown(socket.SHUT_RDWR)  # its thread's read then ends
            self._waiting[request] = None
        try:
            super().process_request(request, client_address)
        except Exception:
            self._forget(request)
            raise

    def head_received(self, request: socket.socket) -> bool:
        """Whether the connection whose head just arrived may be answered now (a slot is free)."""
        with self._lock:
            if request not in self._waiting:  # dropped for a newcomer meanwhile
                return False
            del self._waiting[request]
            if not self._answering.acquire(blocking=False):
                return False
            self._answered.add(request)
            return True

    def process_request_thread(self, request: socket.socket, client_address: tuple) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._forget(request)

    def _forget(self, request: socket.socket) -> None:
        with self._lock:
            self._waiting.pop(request, None)
            if request in self._answered:
                self._answered.remove(request)
                self._answering.release()

    def handle_error(self, request: socket.socket, client_address: tuple) -> None:
        if not isinstance(sys.exc_info()[1], ConnectionError | TimeoutError):  # gone, or too slow
            super().handle_error(request, client_address)


class CameraChannel:
    """An HTTP server of ``renderer``'s images and ``state()`` (called on the server's threads,
    and on the render thread just before each stream frame is drawn: its ``mpos_mm``)."""

    def __init__(
        self,
        host: str,
        port: int,
        renderer: Renderer,
        state: Callable[[], dict],
        stream_fps: float = STREAM_FPS,
    ) -> None:
        self.rendered = 0  # frames drawn so far
        self._renderer = renderer
        self._state = state
        self._period_s = 1.0 / stream_fps
        self._images: queue.Queue[_ImageRequest | str | None] = queue.Queue()
        self._stream = _Stream()
        images, stream = self._images, self._stream

        class Handler(BaseHTTPRequestHandler):
            timeout = REQUEST_TIMEOUT_S

            def setup(self) -> None:
                super().setup()
                self.rfile = io.BufferedReader(_HeadReader(self.connection, time.monotonic() + self.timeout))

            def parse_request(self) -> bool:  # called once the request line is in; reads the headers
                if not super().parse_request():
                    return False
                if not server.head_received(self.connection):
                    self.send_error(503, f"{MAX_CLIENTS} clients are being answered; try again")
                    return False
                return True

            def do_GET(self) -> None:  # noqa: N802 (the name http.server calls)
                if self.path == "/state.json":
                    self._answer("application/json", json.dumps(state()).encode())
                elif self.path == "/image.png":
                    request = _ImageRequest(self.connection)
                    images.put(request)
                    if not request.done.wait(RENDER_TIMEOUT_S):
                        self.send_error(503, "the renderer did not answer")
                    elif request.png is not None:
                        self._answer("image/png", request.png)
                elif self.path == "/stream.mjpg":
                    self._stream_parts()
                else:
                    self.send_error(404, "use /image.png, /stream.mjpg or /state.json")

            def _answer(self, content_type: str, body: bytes) -> None:
                self.send_response(200)
                self.send_header("Content-Type", content_type)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def _stream_parts(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
                self.send_header("Cache-Control", "no-cache")
                self.end_headers()
                stream.watch(True)
                images.put("stream")  # wakes the render thread, idle while nobody watched
                try:
                    number = stream.number
                    while (newest := stream.after(number)) is not None:
                        number, part = newest
                        self.wfile.write(part)
                finally:
                    stream.watch(False)

            def log_message(self, *args: object) -> None:
                pass

        self.server = server = _BoundedServer((host, port), Handler, MAX_CLIENTS, MAX_WAITING)
        self.address = self.server.server_address[:2]
        self._threads = [
            threading.Thread(target=self.server.serve_forever, daemon=True),
            threading.Thread(target=self._render_loop, daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def _render_loop(self) -> None:
        try:
            frame_due = time.monotonic()
            while True:
                wait_s = max(0.0, frame_due - time.monotonic()) if self._stream.watchers else None
                try:
                    waiting = [self._images.get(timeout=wait_s)]
                except queue.Empty:
                    waiting = []
                while not self._images.empty():
                    waiting.append(self._images.get_nowait())
                if None in waiting:
                    return
                started = time.monotonic()
                stream_due = self._stream.watchers > 0 and started >= frame_due
                self._draw([request for request in waiting if isinstance(request, _ImageRequest)], stream_due)
                if stream_due:  # a period later; after a pause, a period from now
                    following = frame_due + self._period_s
                    frame_due = following if following > started else started + self._period_s
        finally:
            self._stream.close()
            self._renderer.close()

    def _draw(self, requests: list[_ImageRequest], stream_due: bool) -> None:
        """One frame for the requests whose clients are still there, and the stream when due."""
        wanted = [request for request in requests if not request.client_left()]
        if wanted or stream_due:
            position_mm = self._state()["mpos_mm"] if stream_due else None  # what the frame shows
            drawn_at = time.time()
            bgr = cv2.cvtColor(self._renderer.render(), cv2.COLOR_RGB2BGR)
            self.rendered += 1
            if wanted:
                png = cv2.imencode(".png", bgr)[1].tobytes()
                for request in wanted:
                    request.png = png
            if position_mm is not None:
                self._stream.publish(_part(bgr, drawn_at, position_mm))
        for request in requests:
            request.done.set()

    def close(self) -> None:
        self._images.put(None)
        self.server.shutdown()
        self.server.server_close()
        for thread in self._threads:
            thread.join(RENDER_TIMEOUT_S)


def _part(bgr: np.ndarray, drawn_at: float, position_mm: list[float]) -> bytes:
    """One part of the MJPEG stream: its boundary, headers and JPEG."""
    jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])[1].tobytes()
    headers = (
        f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n"
        f"X-Timestamp: {drawn_at:.6f}\r\nX-MPos: {','.join(f'{v:.3f}' for v in position_mm)}\r\n\r\n"
    )
    return headers.encode("ascii") + jpeg + b"\r\n"
