"""The Grbl emulator's camera as an MJPEG stream: read by OpenCV, following the gantry, one
set of frames for every watcher, each part carrying the time and joints it shows."""

from __future__ import annotations

import threading
import time
import urllib.request

import cv2
import numpy as np
import pytest
from grbl_client import RTF, unlocked_emulator
from mjpeg_reader import PartReader

from lettuce_mj.grbl.camera import STREAM_FPS
from lettuce_mj.grbl.server import ServerConfig


@pytest.fixture(scope="module")
def camera():
    """An unlocked emulator over the one-marker bed (marker at 300, 400 mm) with a 48x64 camera."""
    config = ServerConfig(realtime_factor=RTF, camera=("127.0.0.1", 0), image_size=(48, 64))
    with unlocked_emulator(config) as pair:
        yield pair


def marker_in_view(bgr: np.ndarray) -> bool:
    centre = bgr[20:28, 28:36].astype(int)
    return centre[..., 1].mean() > centre[..., 2].mean() + 40  # green over red: the marker


class Latest:
    """OpenCV reading ``url`` on a thread, keeping the newest frame and when it came."""

    def __init__(self, url: str) -> None:
        self.capture = cv2.VideoCapture(url, cv2.CAP_FFMPEG)
        assert self.capture.isOpened(), url
        self.frame, self.arrived, self.count = None, 0.0, 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self):
        while not self._stop.is_set():
            ok, frame = self.capture.read()
            assert ok
            self.frame, self.arrived, self.count = frame, time.monotonic(), self.count + 1

    def after(self, moment: float) -> np.ndarray:
        deadline = time.monotonic() + 5
        while self.arrived <= moment + 1.0 / STREAM_FPS:  # one more: the first may predate it
            assert time.monotonic() < deadline, "no frame"
            time.sleep(0.005)
        return self.frame

    def close(self):
        self._stop.set()
        self._thread.join(5)
        self.capture.release()


def test_opencv_reads_the_stream_and_each_frame_shows_the_gantry_where_it_is(camera):
    client, server = camera
    host, port = server.camera.address
    latest = Latest(f"http://{host}:{port}/stream.mjpg")
    try:
        first = latest.after(time.monotonic())
        assert first.shape == (48, 64, 3) and not marker_in_view(first)
        client.send("G0 X300 Y400")
        assert client.wait_idle() == (300.0, 400.0, 0.0)
        over_marker = latest.after(time.monotonic())
        png = urllib.request.urlopen(f"http://{host}:{port}/image.png", timeout=10).read()
        still = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        assert marker_in_view(over_marker)
        assert np.abs(over_marker.astype(int) - still).mean() < 2.0  # the same view, JPEG-compressed
        client.send("G0 X0 Y0")
        client.wait_idle()
        assert not marker_in_view(latest.after(time.monotonic()))
        start, counted = time.monotonic(), latest.count
        time.sleep(1.0)
        rate = (latest.count - counted) / (time.monotonic() - start)
    finally:
        latest.close()
    assert 0.3 * STREAM_FPS < rate < 1.1 * STREAM_FPS, rate  # never faster; slower on a loaded machine


def test_each_part_carries_the_time_and_the_joints_it_shows(camera):
    client, server = camera
    client.send("G0 X120 Y80")
    client.wait_idle()
    reader = PartReader(server.camera.address)
    try:
        assert reader.content_type == "multipart/x-mixed-replace; boundary=frame"
        part = reader.next()
    finally:
        reader.close()
    assert part.headers["content-type"] == "image/jpeg"
    assert abs(float(part.headers["x-timestamp"]) - time.time()) < 1.0
    np.testing.assert_allclose(part.mpos_mm, [120.0, 80.0, 0.0], atol=1e-3)
    assert part.bgr.shape == (48, 64, 3)


def test_every_watcher_gets_the_same_frames_and_nobody_watching_draws_none(camera):
    _, server = camera
    readers = [PartReader(server.camera.address).start() for _ in range(2)]
    time.sleep(0.5)
    first, second = (reader.stop() for reader in readers)
    stamps = [{part.headers["x-timestamp"]: part.jpeg for part in parts} for parts in (first, second)]
    shared = stamps[0].keys() & stamps[1].keys()
    assert len(shared) >= 0.5 * STREAM_FPS * 0.5 - 2
    assert all(stamps[0][stamp] == stamps[1][stamp] for stamp in shared)
    time.sleep(0.3)  # the last writes fail; the watchers are gone
    drawn = server.camera.rendered
    time.sleep(0.5)
    assert server.camera.rendered == drawn
