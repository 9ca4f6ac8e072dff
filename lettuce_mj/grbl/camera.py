"""The camera side channel: the robot's camera is not on Grbl's serial line, so the current
image is served over HTTP, rendered at the gantry's position at the moment of the request.

``GET /image.png`` is the camera's RGB image (PNG); ``GET /state.json`` is the machine state,
its position in mm, the simulated time and the bytes lost to a full receive buffer. The HTTP
server runs in its own thread; renders happen on the simulation's thread (which owns the
OpenGL context) via :meth:`serve_pending`.
"""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np

RENDER_TIMEOUT_S = 10.0


class _Request:
    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.done = threading.Event()
        self.body = b""


class CameraChannel:
    """An HTTP server whose requests are answered by ``render()`` and ``state()`` on the loop's thread."""

    def __init__(
        self, host: str, port: int, render: Callable[[], np.ndarray], state: Callable[[], dict]
    ) -> None:
        self._render, self._state = render, state
        self._requests: queue.Queue[_Request] = queue.Queue()
        requests = self._requests

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 (the name http.server calls)
                kinds = {"/image.png": ("image", "image/png"), "/state.json": ("state", "application/json")}
                if self.path not in kinds:
                    self.send_error(404, "use /image.png or /state.json")
                    return
                kind, content_type = kinds[self.path]
                request = _Request(kind)
                requests.put(request)
                if not request.done.wait(RENDER_TIMEOUT_S):
                    self.send_error(503, "the simulation did not answer")
                    return
                self.send_response(200)
                self.send_header("Content-Type", content_type)
                self.send_header("Content-Length", str(len(request.body)))
                self.end_headers()
                self.wfile.write(request.body)

            def log_message(self, *args: object) -> None:
                pass

        self.server = ThreadingHTTPServer((host, port), Handler)
        self.address = self.server.server_address[:2]
        self._thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self._thread.start()

    def serve_pending(self) -> None:
        """Answer the waiting requests (call from the thread that renders)."""
        while True:
            try:
                request = self._requests.get_nowait()
            except queue.Empty:
                return
            if request.kind == "image":
                _, png = cv2.imencode(".png", cv2.cvtColor(self._render(), cv2.COLOR_RGB2BGR))
                request.body = png.tobytes()
            else:
                request.body = json.dumps(self._state()).encode()
            request.done.set()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
