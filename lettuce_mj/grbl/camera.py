"""The camera side channel: the robot's camera is not on Grbl's serial line, so the current
image is served over HTTP, rendered at the gantry's position at the moment of the request.

``GET /image.png`` is the camera's RGB image (PNG); ``GET /state.json`` is the machine state,
its position in mm, the simulated time and the bytes lost to a full receive buffer. Requests
never wait on the simulation's thread: one render thread of its own draws the images (its
OpenGL context stays on it), one frame for all the requests waiting when it starts, and none
for clients that have already gone. At most :data:`MAX_CLIENTS` connections are served at
once (more are closed at once), and a client silent for :data:`REQUEST_TIMEOUT_S` mid-request
is dropped.
"""

from __future__ import annotations

import json
import queue
import select
import socket
import sys
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Protocol

import cv2
import numpy as np

MAX_CLIENTS = 8
REQUEST_TIMEOUT_S = 2.0
RENDER_TIMEOUT_S = 10.0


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


class _BoundedServer(ThreadingHTTPServer):
    """One thread per connection, at most ``max_clients`` of them; quiet about clients that leave."""

    daemon_threads = True

    def __init__(self, address: tuple[str, int], handler: type, max_clients: int) -> None:
        super().__init__(address, handler)
        self._slots = threading.BoundedSemaphore(max_clients)

    def process_request(self, request: socket.socket, client_address: tuple) -> None:
        if not self._slots.acquire(blocking=False):
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except Exception:
            self._slots.release()
            raise

    def process_request_thread(self, request: socket.socket, client_address: tuple) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._slots.release()

    def handle_error(self, request: socket.socket, client_address: tuple) -> None:
        if not isinstance(sys.exc_info()[1], ConnectionError | TimeoutError):  # gone, or too slow
            super().handle_error(request, client_address)


class CameraChannel:
    """An HTTP server of ``renderer``'s images and ``state()`` (called on the server's threads)."""

    def __init__(self, host: str, port: int, renderer: Renderer, state: Callable[[], dict]) -> None:
        self.rendered = 0  # frames drawn so far
        self._renderer = renderer
        self._images: queue.Queue[_ImageRequest | None] = queue.Queue()
        images = self._images

        class Handler(BaseHTTPRequestHandler):
            timeout = REQUEST_TIMEOUT_S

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
                else:
                    self.send_error(404, "use /image.png or /state.json")

            def _answer(self, content_type: str, body: bytes) -> None:
                self.send_response(200)
                self.send_header("Content-Type", content_type)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args: object) -> None:
                pass

        self.server = _BoundedServer((host, port), Handler, MAX_CLIENTS)
        self.address = self.server.server_address[:2]
        self._threads = [
            threading.Thread(target=self.server.serve_forever, daemon=True),
            threading.Thread(target=self._render_loop, daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def _render_loop(self) -> None:
        try:
            while True:
                waiting = [self._images.get()]
                while not self._images.empty():
                    waiting.append(self._images.get_nowait())
                self._draw([request for request in waiting if request is not None])
                if None in waiting:
                    return
        finally:
            self._renderer.close()

    def _draw(self, requests: list[_ImageRequest]) -> None:
        """One frame for the requests whose clients are still there."""
        wanted = [request for request in requests if not request.client_left()]
        if wanted:
            _, png = cv2.imencode(".png", cv2.cvtColor(self._renderer.render(), cv2.COLOR_RGB2BGR))
            self.rendered += 1
            for request in wanted:
                request.png = png.tobytes()
        for request in requests:
            request.done.set()

    def close(self) -> None:
        self._images.put(None)
        self.server.shutdown()
        self.server.server_close()
        for thread in self._threads:
            thread.join(RENDER_TIMEOUT_S)
