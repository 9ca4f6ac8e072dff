"""What the Grbl driver connects to, how it samples moves, and the camera's calibration."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

SAMPLINGS = ("stop-and-shoot", "along-move")
"""``stop-and-shoot``: one frame after each move has settled; ``along-move``: the frames
taken while moving, each at the position interpolated from timestamped status reports, and
the settled one at the end."""
MACHINE_SPACES = ("auto", "negative", "positive")
"""Where Grbl's machine coordinates lie after homing: ``negative`` (stock Grbl 1.1: MPos in
[-$130, 0]), ``positive`` ([0, $130]: built with HOMING_FORCE_SET_ORIGIN and homing to the low
end, as the emulator does), or ``auto``: read per axis from the build options that ``$I``
reports and the homing directions of ``$23`` (:func:`lettuce_mj.gantry_driver.gantry.machine_spaces`)."""
GRAY_CONVERSIONS = ("luma", "red", "green", "blue")
"""``luma``: ITU-R BT.601 weights, as the simulator's gray images; or one colour channel."""


AGENT_RESUME_HINT = "`lettuce-agent resume RUN` continues a run from its last checkpoint"
"""How an agent run stopped by the driver goes on; a scan gives its own (``--resume``)."""


class DriverError(ValueError):
    """The driver cannot go on: a port or camera that does not open or was lost, a target
    outside the controller's travel, an ``error:N`` or ``ALARM:N``. One line, naming the input
    and what to do."""


def parse_crop(text: str, name: str = "camera_crop") -> tuple[int, int, int, int] | None:
    """``"X,Y,WIDTH,HEIGHT"`` (camera pixels, from the top left) -> a tuple; ``""`` -> None."""
    if not text.strip():
        return None
    try:
        values = tuple(int(part) for part in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4 or min(values[:2]) < 0 or min(values[2:]) < 1:
        raise ValueError(
            f"{name} = {text!r}: give X,Y,WIDTH,HEIGHT in camera pixels (x, y >= 0, sizes >= 1), "
            "e.g. 80,0,480,480, or nothing for the whole frame"
        )
    return values


@dataclass(frozen=True)
class Calibration:
    """How a camera frame becomes the agent's image."""

    crop: tuple[int, int, int, int] | None = None
    """(x, y, width, height) of the frame to keep, in camera pixels; None keeps it whole."""
    gray: str = "luma"
    """One of :data:`GRAY_CONVERSIONS`."""
    size: tuple[int, int] = (64, 64)
    """(height, width) the crop is resized to: the CAE's 64x64 input."""
    pixel_mm: float = 0.0
    """The bed's extent of one pixel of the resized image, in mm (0: not measured); reports
    give position errors in these pixels too."""
    latency_s: float = 0.0
    """The camera's delay from exposure to a frame reaching the driver, in seconds: frames are
    timed this much before they arrive."""

    def __post_init__(self) -> None:
        if self.gray not in GRAY_CONVERSIONS:
            raise ValueError(f"camera_gray = {self.gray!r}; choose one of {', '.join(GRAY_CONVERSIONS)}")
        for name in ("pixel_mm", "latency_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"camera_{name} = {value!r}: give a finite number >= 0")


@dataclass(frozen=True)
class DriverConfig:
    """A Grbl controller, a camera, and how moves are sampled."""

    port: str
    """A serial device (``/dev/ttyACM0``) or a pyserial URL (``socket://HOST:PORT``)."""
    camera: str
    """A camera device index (``0``), a video file, or a stream URL (``http://HOST:PORT/stream.mjpg``)."""
    sampling: str = "stop-and-shoot"
    """One of :data:`SAMPLINGS`."""
    spacing_mm: float = 5.0
    """Along-move: the least distance between two frames kept from one move, in mm."""
    feed_mm_min: float = 0.0
    """Feed of the moves (G1), mm/min; 0 moves at the machine's own rapid rates (G0)."""
    machine_space: str = "auto"
    """One of :data:`MACHINE_SPACES`."""
    calibration: Calibration = field(default_factory=Calibration)

    def __post_init__(self) -> None:
        if not self.port.strip():
            raise ValueError("port is empty: give the controller's serial device or socket://HOST:PORT")
        if not self.camera.strip():
            raise ValueError("camera is empty: give a device index (0), a video file or a stream URL")
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"sampling = {self.sampling!r}; choose one of {', '.join(SAMPLINGS)}")
        if self.machine_space not in MACHINE_SPACES:
            raise ValueError(
                f"machine_space = {self.machine_space!r}; choose one of {', '.join(MACHINE_SPACES)}"
            )
        if not (math.isfinite(self.spacing_mm) and self.spacing_mm > 0):
            raise ValueError(f"spacing_mm = {self.spacing_mm!r}: give a distance > 0 in mm")
        if not (math.isfinite(self.feed_mm_min) and self.feed_mm_min >= 0):
            raise ValueError(f"feed_mm_min = {self.feed_mm_min!r}: give a feed >= 0 mm/min (0: rapid moves)")
