"""An MJPEG stream read part by part, headers and all (what OpenCV's capture does not show)."""

from __future__ import annotations

import http.client
import threading
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Part:
    headers: dict[str, str]
    jpeg: bytes

    @property
    def bgr(self) -> np.ndarray:
        return cv2.imdecode(np.frombuffer(self.jpeg, np.uint8), cv2.IMREAD_COLOR)

    @property
    def mpos_mm(self) -> np.ndarray:
        return np.array([float(v) for v in self.headers["x-mpos"].split(",")])


class PartReader:
    """``GET /stream.mjpg`` on ``address``: :meth:`next` gives the parts one at a time; with
    :meth:`start`, a thread collects them into :attr:`parts` until :meth:`stop`."""

    def __init__(self, address: tuple[str, int]) -> None:
        self.connection = http.client.HTTPConnection(*address, timeout=10)
        self.connection.request("GET", "/stream.mjpg")
        self.response = self.connection.getresponse()
        self.content_type = self.response.getheader("Content-Type")
        self.parts: list[Part] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._collect, daemon=True)

    def next(self) -> Part:
        stream = self.response
        boundary = stream.readline().strip()
        assert boundary == b"--frame", boundary
        headers = {}
        while line := stream.readline().strip():
            name, _, value = line.decode("ascii").partition(":")
            headers[name.strip().lower()] = value.strip()
        jpeg = stream.read(int(headers["content-length"]))
        assert stream.read(2) == b"\r\n"
        return Part(headers, jpeg)

    def start(self) -> PartReader:
        self._thread.start()
        return self

    def _collect(self) -> None:
        while not self._stop.is_set():
            self.parts.append(self.next())

    def stop(self) -> list[Part]:
        self._stop.set()
        self._thread.join(5)
        self.close()
        return self.parts

    def close(self) -> None:
        self.response.close()  # it holds the socket too
        self.connection.close()
