"""The camera, read on a thread of its own: every frame timed as it arrives, the newest kept.

Reading all the time means no frame waits in a buffer (OpenCV's, the driver's or the
network's) to be taken later for a newer one: a frame asked for after a move has settled is
one that arrived after it (:meth:`FrameSource.frame_after`), and the frames of a move are those
that arrived during it (:meth:`FrameSource.frames_between`). A camera is an OpenCV
``VideoCapture``: a device index, a video file or a stream URL such as an MJPEG server's.
An MJPEG stream's JPEGs are decoded here, not by FFmpeg (which scales every frame to the
first one's size and hides a corrupt one): a frame that does not decode is passed over (the
camera is lost only after :data:`FRAME_TIMEOUT_S` without one that does); a frame of another
size than the first ends the run, since the crop and calibration are for that size.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from lettuce_mj.gantry_driver.config import AGENT_RESUME_HINT, Calibration, DriverError

# FFmpeg (OpenCV's stream reader) prints its own complaints on stderr, e.g. when a stream
# ends; the driver says what went wrong in one line. Read once, before the first capture.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

OPEN_TIMEOUT_S = 5.0
FRAME_TIMEOUT_S = 5.0  # no new frame this long: the camera is gone
KEPT_FRAMES = 600  # about 20 s of a 30 frames/s camera: longer than any move's frames are needed
RETRY_S = 0.01  # after a read that gave no frame


@dataclass(frozen=True)
class Frame:
    """A camera frame (BGR, as OpenCV reads it) and when it was exposed, on the driver's clock."""

    image: np.ndarray
    time_s: float


class FrameSource:
    """The camera ``source`` (``"0"``: device 0; else a file or URL), read until :meth:`close`;
    frames are timed ``latency_s`` before they arrive. ``resume_hint`` ends the error that
    stops a run: how to continue it."""

    def __init__(self, source: str, latency_s: float = 0.0, resume_hint: str = AGENT_RESUME_HINT) -> None:
        self.source = source
        self._latency_s = latency_s
        self._resume_hint = resume_hint
        self._unreadable = 0  # reads that gave no frame (a corrupt JPEG, a stream that ended)
        self._capture, self._jpeg_packets = _open(source)
        self._frames: deque[Frame] = deque(maxlen=KEPT_FRAMES)
        self._arrived = threading.Condition()
        self._lost: str | None = None
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read_frames, name="camera-reader", daemon=True)
        self._reader.start()
        try:
            self.shape = self.frame_after(time.monotonic() - 1.0).image.shape
        except DriverError:
            self.close()
            raise DriverError(
                f"camera {source!r} gives no frames (it opened, but none came in {FRAME_TIMEOUT_S:g} s); "
                "give a device index (0), a video file or a stream URL (e.g. http://HOST:PORT/stream.mjpg)"
            ) from None

    def _read_frames(self) -> None:
        shape: tuple[int, ...] | None = None
        last_frame = time.monotonic()
        while not self._stop.is_set():
            ok, packet = self._capture.read()
            arrived = time.monotonic()
            image = cv2.imdecode(packet, cv2.IMREAD_COLOR) if ok and self._jpeg_packets else packet
            with self._arrived:
                if not ok or image is None:
                    self._unreadable += 1
                    if arrived - last_frame > FRAME_TIMEOUT_S:
                        self._lost = self._silence()
                        self._arrived.notify_all()
                        return
                    self._arrived.wait(RETRY_S)
                    continue
                if shape is not None and image.shape != shape:
                    self._lost = (
                        f"its frames changed size from {shape[1]}x{shape[0]} to {image.shape[1]}x"
                        f"{image.shape[0]}; the crop and calibration are for one size: set the camera back"
                    )
                    self._arrived.notify_all()
                    return
                shape, last_frame = image.shape, arrived
                self._frames.append(Frame(image, arrived - self._latency_s))
                self._arrived.notify_all()

    def _silence(self) -> str:
        unreadable = f", {self._unreadable} reads without one it could decode" if self._unreadable else ""
        return f"no frame for {FRAME_TIMEOUT_S:g} s{unreadable}"

    def frame_after(self, time_s: float) -> Frame:
        """The first frame exposed after ``time_s``, waiting for it; stale ones are passed over."""
        deadline = time.monotonic() + FRAME_TIMEOUT_S
        with self._arrived:
            while True:
                fresh = next((frame for frame in self._frames if frame.time_s > time_s), None)
                if fresh is not None:
                    return fresh
                self._check_lost()
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    self._lost = self._silence()
                    self._check_lost()
                self._arrived.wait(remaining)

    def frames_between(self, start_s: float, end_s: float) -> list[Frame]:
        """The frames exposed in (``start_s``, ``end_s``], oldest first."""
        with self._arrived:
            self._check_lost()
            return [frame for frame in self._frames if start_s < frame.time_s <= end_s]

    def _check_lost(self) -> None:
        if self._lost is not None:
            raise DriverError(
                f"lost the camera {self.source!r} ({self._lost}); reconnect it and start again "
                f"({self._resume_hint})"
            )

    def close(self) -> None:
        self._stop.set()
        self._reader.join(FRAME_TIMEOUT_S)
        if not self._reader.is_alive():  # never release a capture another thread reads
            self._capture.release()


def _open(source: str) -> tuple[cv2.VideoCapture, bool]:
    """An opened capture of ``source``, quiet (the driver says what went wrong in one line),
    and whether it gives each MJPEG frame's JPEG undecoded (a stream or file of MJPEG)."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        if source.isdigit():
            capture = cv2.VideoCapture(int(source))
        else:
            timeouts = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(OPEN_TIMEOUT_S * 1000)]
            timeouts += [cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(FRAME_TIMEOUT_S * 1000)]
            capture = cv2.VideoCapture(source, cv2.CAP_FFMPEG, timeouts)
        jpeg_packets = (
            not source.isdigit()
            and capture.isOpened()
            and int(capture.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little") == b"MJPG"
            and capture.set(cv2.CAP_PROP_FORMAT, -1)  # packets as they came, not decoded frames
        )
    finally:
        cv2.utils.logging.setLogLevel(level)
    if not capture.isOpened():
        kind = "device" if source.isdigit() else "file or stream"
        raise DriverError(
            f"camera {source!r} gives no frames (it does not open: no such {kind}, or no video there); "
            "give a device index (0), a video file or a stream URL (e.g. http://HOST:PORT/stream.mjpg)"
        )
    return capture, bool(jpeg_packets)


def calibrated(image_bgr: np.ndarray, calibration: Calibration, sizes: dict[str, tuple[int, int]]) -> dict:
    """A frame as the agent's images: cropped, then for each channel of ``sizes`` (``gray``,
    ``rgb``) resized to its (height, width) by area averaging; gray by ``calibration.gray``."""
    if calibration.crop is not None:
        x, y, width, height = calibration.crop
        image_bgr = image_bgr[y : y + height, x : x + width]
    images: dict[str, np.ndarray] = {}
    for channel, (height, width) in sizes.items():
        resized = cv2.resize(image_bgr, (width, height), interpolation=cv2.INTER_AREA)
        if channel == "rgb":
            images[channel] = cv2.cvtColor(resized, cv2.COLOR_BGR2RGB)
        elif calibration.gray == "luma":
            images[channel] = cv2.cvtColor(resized, cv2.COLOR_BGR2GRAY)
        else:
            images[channel] = np.ascontiguousarray(resized[..., "bgr".index(calibration.gray[0])])
    return images


def check_crop(calibration: Calibration, shape: tuple[int, ...], source: str) -> None:
    """The crop must lie inside the camera's frames."""
    if calibration.crop is None:
        return
    x, y, width, height = calibration.crop
    if x + width > shape[1] or y + height > shape[0]:
        raise DriverError(
            f"camera_crop {x},{y},{width},{height} reaches past the {shape[1]}x{shape[0]} frames of "
            f"camera {source!r}; give a crop inside them (X + WIDTH <= {shape[1]}, Y + HEIGHT <= {shape[0]})"
        )
