"""The agent's simulator on a real Grbl gantry: moves streamed to the controller, the camera's
frames as samples.

:class:`GrblGantry` has the interface of ``lettuce_mj.sim.gantry.Gantry`` that the agent uses
(``agent.learner.simulator.Simulator``). Positions are work coordinates in mm: MPos less the
work offset (WCO) Grbl reported at connect, or the one given (a resumed scan's), kept for the
whole session. Targets must lie in the controller's own travel ($130 and $131, on the side of
zero that each axis' machine space takes, less that offset); ``clip=True`` clamps them into it.
Each move is sent in machine coordinates (``G53 G0``, or ``G53 G1`` at ``feed_mm_min``), so
that an offset changed at the controller during the run moves nothing outside the travel,
then ``G4 P0``, whose ``ok`` comes once the machine has stopped. The move's end is the first
Idle report at the target; a move is bounded in time (:meth:`GrblGantry.move_bound_s`) and an
Idle report elsewhere for :data:`ARRIVAL_TIMEOUT_S` ends the run.

Sampling (``DriverConfig.sampling``): ``stop-and-shoot`` takes one frame after the move has
settled (the second to arrive after the Idle report: the first may have been exposed before);
``along-move`` also takes the frames that arrived during the move, at least ``spacing_mm``
apart, each at the position interpolated in time between the status reports around it (the
previous position until the first report). For each such frame the distance between those two
reports bounds the interpolation's error (the motion is a straight line between them); its
mean and worst are in :meth:`GrblGantry.sampling_report`.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from lettuce_mj.gantry_driver.config import AGENT_RESUME_HINT, DriverConfig, DriverError
from lettuce_mj.gantry_driver.frames import Frame, FrameSource, calibrated, check_crop
from lettuce_mj.gantry_driver.link import STATUS_HZ, GrblLink
from lettuce_mj.gantry_driver.reports import StatusReport
from lettuce_mj.sim.sampling import MoveSamples
from lettuce_mj.sim.workspace import parse_target

START_TOLERANCE_MM = 2.0  # beyond the travel by more than this (with the pull-off): a wrong machine_space
ARRIVED_MM = 0.1  # Idle this close to the target: arrived (Grbl stops on its target, to a step)
ARRIVAL_TIMEOUT_S = 1.0  # Idle elsewhere this long: the move did not run (a doubled ok)
MOVE_SLACK_S = 10.0  # a move may take this long more than twice its time at the machine's rates
FALLBACK_RATE_MM_MIN = 500.0  # $110/$111 missing (or not > 0): a slow machine
FALLBACK_ACCELERATION = 10.0  # mm/s², for $120/$121 likewise
BRACKET_BOUND_PX = 2.0  # along-move: status reports this far apart on average (in pixels) are warned of
BRACKET_BOUND_MM = 10.0  # the same without camera_pixel_mm: 2 pixels of the agent's view of the default bed
BRACKET_WARN_AFTER = 20  # frames taken while moving before the mean bracket is judged
HOMING_ORIGIN_OPTION = "Z"  # $I's option letter for HOMING_FORCE_SET_ORIGIN


def machine_spaces(setting: str, build_options: str | None, homing_mask: int) -> tuple[str, str]:
    """x's and y's machine space: ``setting`` unless it is ``auto``. Stock Grbl 1.1 keeps MPos
    in [-travel, 0] whichever way it homes; a build with HOMING_FORCE_SET_ORIGIN (option ``Z``
    in ``$I``) sets 0 where it homes, so an axis homing to its low end ($23 bit set) runs over
    [0, travel]."""
    if setting != "auto":
        return setting, setting
    if build_options is None or HOMING_ORIGIN_OPTION not in build_options:
        return "negative", "negative"
    x, y = ("positive" if homing_mask >> axis & 1 else "negative" for axis in (0, 1))
    return x, y


class GrblGantry:
    """A Grbl v1.1 gantry on ``config.port`` with its camera ``config.camera``, connected,
    checked (Idle, position inside its travel) and ready to move. Positions are relative to
    ``work_offset_mm`` (machine coordinates of the work zero; default: the WCO at connect).
    ``resume_hint`` ends the errors that stop a run: how to continue it."""

    def __init__(
        self,
        config: DriverConfig,
        channels: tuple[str, ...] = ("gray",),
        *,
        work_offset_mm: np.ndarray | None = None,
        resume_hint: str = AGENT_RESUME_HINT,
    ) -> None:
        if tuple(channels) != ("gray",):
            raise DriverError(
                f"channels {', '.join(channels)}: a camera gives gray images only; use modality.use = 'gray'"
            )
        self.config = config
        self.link = GrblLink(config.port, resume_hint)
        self._again = f"start again ({resume_hint})"
        offset = self.link.wco_mm if work_offset_mm is None else work_offset_mm
        self.work_offset_mm = np.array(offset, dtype=np.float64)
        self.machine_spaces = machine_spaces(
            config.machine_space, self.link.build_options, int(self.link.settings.get(23, 0))
        )
        try:
            if self.work_offset_mm.shape != (3,) or not np.all(np.isfinite(self.work_offset_mm)):
                raise DriverError(f"work offset {self.work_offset_mm.tolist()} mm: give x, y and z, finite")
            self.camera = FrameSource(config.camera, config.calibration.latency_s, resume_hint)
            check_crop(config.calibration, self.camera.shape, config.camera)
            self._limits_mm = self._work_limits()
            self.workspace_mm = (float(self._limits_mm[:, 0].max()), float(self._limits_mm[:, 1].min()))
            self._position_mm = self._wpos(self.link.reports[-1])
            self._check_start()
        except BaseException:
            self.close()
            raise
        self._counts = {"moves": 0, "samples": 0, "along_move_samples": 0}
        self._settle_mm: list[float] = []
        self._frame_wait_s: list[float] = []
        self._bracket_mm: list[float] = []
        self._warned_of_brackets = False
        self._report_gap_s: list[float] = []

    # -- limits ------------------------------------------------------------------------
    def _work_limits(self) -> np.ndarray:
        """(2, 2) low and high of x and y in work coordinates: the travel less the offset."""
        travel = np.array([self.link.settings[130], self.link.settings[131]])
        negative = np.array([space == "negative" for space in self.machine_spaces])
        machine = np.stack([np.where(negative, -travel, 0.0), np.where(negative, 0.0, travel)], axis=1)
        return machine - self.work_offset_mm[:2, None]

    def _travel_text(self) -> str:
        (xl, xh), (yl, yh) = self._limits_mm
        settings = self.link.settings
        return (
            f"x {xl:g}..{xh:g} mm, y {yl:g}..{yh:g} mm in work coordinates ($130={settings[130]:g}, "
            f"$131={settings[131]:g}, {self._spaces_text()}, work offset "
            f"{self.work_offset_mm[0]:g},{self.work_offset_mm[1]:g})"
        )

    def _spaces_text(self) -> str:
        if self.config.machine_space != "auto":
            return f"machine_space = {self.config.machine_space!r}"
        x, y = self.machine_spaces
        spaces = f"machine space {x}" if x == y else f"machine spaces x {x}, y {y}"
        options = self.link.build_options
        found = "no [OPT:] in $I" if options is None else f"$I options {options or '(none)'}"
        return f"{spaces} (machine_space = 'auto': {found}, $23={self.link.settings.get(23, 0):g})"

    def _check_start(self) -> None:
        slack = START_TOLERANCE_MM + self.link.settings.get(27, 0.0)  # homing pulls off the switches
        low, high = self._limits_mm[:, 0] - slack, self._limits_mm[:, 1] + slack
        outside = (self._position_mm < low) | (self._position_mm > high)
        if outside.any():
            index = int(np.flatnonzero(outside)[0])
            axis, space = "xy"[index], self.machine_spaces[index]
            other = "positive" if space == "negative" else "negative"
            mixed = self.machine_spaces[0] != self.machine_spaces[1]
            which = f"{axis}'s machine space" if mixed else "the machine space"
            x, y = self._position_mm
            raise DriverError(
                f"Grbl on {self.config.port} stands at {x:g},{y:g} mm, outside its travel "
                f"{self._travel_text()}: is {which} wrong ({axis} {space}: try machine_space = "
                f"{other!r}), or is it not homed ($H)?"
            )

    def checked_target(self, *target: float, clip: bool = False) -> tuple[np.ndarray, bool]:
        """``target`` as (x, y) mm inside the travel: refused (DriverError naming it) or, with
        ``clip``, clamped; and whether it was clamped."""
        target_mm = parse_target(target)
        if not np.all(np.isfinite(target_mm)):
            raise ValueError(f"target {target_mm.tolist()} mm is not finite; give finite x and y in mm")
        low, high = self.workspace_mm
        if np.all((target_mm >= low) & (target_mm <= high)):
            return target_mm, False
        if not clip:
            x, y = target_mm
            raise DriverError(
                f"target {x:g},{y:g} mm is outside the controller's travel ({low:g}..{high:g} mm on x and "
                f"y: {self._travel_text()}); move inside it"
            )
        return np.clip(target_mm, low, high), True

    # -- moves -------------------------------------------------------------------------
    @property
    def gray_shape(self) -> tuple[int, int]:
        return self.config.calibration.size

    def position(self) -> np.ndarray:
        """The (x, y) WPos of the last report, mm."""
        return self._position_mm.copy()

    def move_to(self, *target: float, clip: bool = False) -> MoveSamples:
        """Move to (x, y) mm; the frames of the move as ``config.sampling`` takes them."""
        target_mm, clipped = self.checked_target(*target, clip=clip)
        if self.config.sampling == "stop-and-shoot":
            return self._stop_and_shoot(target_mm, clipped)
        start_mm = self._position_mm
        started, settled = self._move(target_mm)
        moving = self._frames_along(started, settled, start_mm)
        last = self._stop_and_shoot_after(settled, target_mm)
        self._counts["along_move_samples"] += len(moving)
        frames = [*moving, last]
        return self._samples(frames, target_mm, clipped)

    def render_at(self, *target: float, clip: bool = False) -> MoveSamples:
        """Move to (x, y) mm and take one frame there once settled (whatever the sampling)."""
        return self._stop_and_shoot(*self.checked_target(*target, clip=clip))

    def _stop_and_shoot(self, target_mm: np.ndarray, clipped: bool) -> MoveSamples:
        _, settled = self._move(target_mm)
        return self._samples([self._stop_and_shoot_after(settled, target_mm)], target_mm, clipped)

    def move_bound_s(self, start_mm: np.ndarray, target_mm: np.ndarray) -> float:
        """How long the move may take: twice its time at the machine's rates and
        accelerations ($110, $111, $120, $121; the feed if slower), plus :data:`MOVE_SLACK_S`."""
        rate = min(self._setting(110, FALLBACK_RATE_MM_MIN), self._setting(111, FALLBACK_RATE_MM_MIN))
        if self.config.feed_mm_min:
            rate = min(rate, self.config.feed_mm_min)
        speed_mm_s = rate / 60.0
        acceleration = min(
            self._setting(120, FALLBACK_ACCELERATION), self._setting(121, FALLBACK_ACCELERATION)
        )
        distance = float(np.hypot(*(np.asarray(target_mm) - np.asarray(start_mm))))
        return 2.0 * (distance / speed_mm_s + speed_mm_s / acceleration) + MOVE_SLACK_S

    def _setting(self, number: int, fallback: float) -> float:
        """``$number``, or ``fallback`` where it is missing, not finite or not > 0."""
        value = self.link.settings.get(number, fallback)
        return value if np.isfinite(value) and value > 0 else fallback

    def _move(self, target_mm: np.ndarray) -> tuple[float, StatusReport]:
        """Send the move and wait until it has stopped at the target; (when it was sent, the
        Idle report there)."""
        x, y = target_mm + self.work_offset_mm[:2]  # machine coordinates: whatever the offset is now
        feed = self.config.feed_mm_min
        started = time.monotonic()
        deadline = started + self.move_bound_s(self._position_mm, target_mm)
        self.link.send(f"G53 G1 X{x:.3f} Y{y:.3f} F{feed:g}" if feed else f"G53 G0 X{x:.3f} Y{y:.3f}")
        self.link.send("G4 P0")  # its ok comes once the motion before it has ended
        self.link.wait_answered(deadline - time.monotonic())
        settled = self._arrival(target_mm, deadline)
        self._position_mm = self._wpos(settled)
        self._counts["moves"] += 1
        self._settle_mm.append(float(np.hypot(*(self._position_mm - target_mm))))
        return started, settled

    def _arrival(self, target_mm: np.ndarray, deadline: float) -> StatusReport:
        """The first Idle report at ``target_mm``; a hold and a DriverError once Idle elsewhere
        for :data:`ARRIVAL_TIMEOUT_S` or past ``deadline`` (a hold at the machine waits till then)."""
        idle_elsewhere: float | None = None
        while True:
            report = self.link.status()
            where = self._wpos(report)
            now = time.monotonic()
            if report.idle and np.hypot(*(where - target_mm)) <= ARRIVED_MM:
                return report
            idle_elsewhere = (idle_elsewhere or now) if report.idle else None
            late = now > deadline
            if late or (idle_elsewhere is not None and now - idle_elsewhere > ARRIVAL_TIMEOUT_S):
                self.link.feed_hold()
                waited = "past the move's time bound" if late else f"for {ARRIVAL_TIMEOUT_S:g} s"
                raise DriverError(
                    f"Grbl on {self.config.port} reports {report.state} at {where[0]:g},{where[1]:g} mm "
                    f"{waited}, not at the target {target_mm[0]:g},{target_mm[1]:g} mm (all its lines "
                    f"answered: an ok doubled, a hold?); the machine was held (!): check it, then "
                    f"{self._again}"
                )
            time.sleep(1.0 / STATUS_HZ)

    def _stop_and_shoot_after(self, settled: StatusReport, target_mm: np.ndarray) -> tuple[Frame, np.ndarray]:
        first = self.camera.frame_after(settled.time_s)  # may have been exposed before
        frame = self.camera.frame_after(first.time_s)
        self._frame_wait_s.append(frame.time_s - settled.time_s)
        return frame, self._position_mm.copy()

    def _frames_along(
        self, started: float, settled: StatusReport, start_mm: np.ndarray
    ) -> list[tuple[Frame, np.ndarray]]:
        """The frames exposed during the move, at least ``spacing_mm`` apart, with positions
        interpolated between the status reports around each."""
        reports = [report for report in self.link.reports if started < report.time_s <= settled.time_s]
        times = np.array([started] + [report.time_s for report in reports])
        positions = np.array([start_mm] + [self._wpos(report) for report in reports])
        self._report_gap_s.extend(np.diff(times[1:]).tolist())
        kept: list[tuple[Frame, np.ndarray]] = []
        for frame in self.camera.frames_between(started, settled.time_s):
            where = np.array([np.interp(frame.time_s, times, positions[:, axis]) for axis in (0, 1)])
            if kept and np.hypot(*(where - kept[-1][1])) < self.config.spacing_mm:
                continue
            after = min(int(np.searchsorted(times, frame.time_s)), len(times) - 1)
            self._bracket_mm.append(float(np.hypot(*(positions[after] - positions[max(after - 1, 0)]))))
            kept.append((frame, where))
        self._warn_of_wide_brackets()
        return kept

    def _bracket_bound_mm(self) -> float:
        """The widest mean bracket along-move positions are trusted with: :data:`BRACKET_BOUND_PX`
        pixels of the agent's image with ``camera_pixel_mm``, else :data:`BRACKET_BOUND_MM`."""
        pixel_mm = self.config.calibration.pixel_mm
        return BRACKET_BOUND_PX * pixel_mm if pixel_mm else BRACKET_BOUND_MM

    def _bracket_warning(self) -> str | None:
        """Why along-move positions are not to be trusted, once enough frames show it; else None."""
        bracket, bound = _mean(self._bracket_mm), self._bracket_bound_mm()
        if len(self._bracket_mm) < BRACKET_WARN_AFTER or bracket is None or bracket <= bound:
            return None
        return (
            f"along-move frames lie {bracket:.3g} mm on average between the status reports around them, "
            f"over the {bound:.3g} mm bound (their positions are interpolated across that): the machine "
            f"moves too far between two reports. Slow it (an emulator: `lettuce-mj grbl -r 1`, real "
            f"time), or use simulator.sampling = 'stop-and-shoot'"
        )

    def _warn_of_wide_brackets(self) -> None:
        if not self._warned_of_brackets and (warning := self._bracket_warning()) is not None:
            print(f"warning: {warning}", file=sys.stderr)
            self._warned_of_brackets = True

    def _samples(
        self, frames: list[tuple[Frame, np.ndarray]], target_mm: np.ndarray, clipped: bool
    ) -> MoveSamples:
        sizes = {"gray": self.config.calibration.size}
        gray = [calibrated(frame.image, self.config.calibration, sizes)["gray"] for frame, _ in frames]
        self._counts["samples"] += len(frames)
        return MoveSamples(
            positions_mm=np.array([where for _, where in frames], dtype=np.float64),
            times_s=np.array([frame.time_s for frame, _ in frames]),  # time.monotonic()'s clock
            target_mm=target_mm,
            clipped=clipped,
            images={"gray": np.stack(gray)},
        )

    def _wpos(self, report: StatusReport) -> np.ndarray:
        return report.mpos_mm[:2] - self.work_offset_mm[:2]

    # -- the rest of the simulator interface -------------------------------------------
    def world_scene(self) -> None:
        """None: the real bed has no model to draw."""
        return None

    def sampling_report(self) -> dict[str, float | int | str | None]:
        """Moves and samples so far; how far each move stopped from its target and how long
        the frame after it took; along-move: the frames taken while moving and the distance
        between the status reports around them (it bounds the interpolation error), in mm and,
        with ``camera_pixel_mm``, in pixels of the agent's image."""
        report: dict[str, float | int | str | None] = {
            **self._counts,
            "settle_error_mean_mm": _mean(self._settle_mm),
            "settle_error_max_mm": max(self._settle_mm, default=None),
            "frame_wait_mean_s": _mean(self._frame_wait_s),
        }
        if self.config.sampling == "along-move":
            pixel_mm = self.config.calibration.pixel_mm
            bracket = _mean(self._bracket_mm)
            report |= {
                "status_interval_mean_s": _mean(self._report_gap_s),
                "along_move_bracket_mean_mm": bracket,
                "along_move_bracket_max_mm": max(self._bracket_mm, default=None),
                "along_move_bracket_mean_px": bracket / pixel_mm
                if bracket is not None and pixel_mm
                else None,
                "along_move_bracket_bound_mm": self._bracket_bound_mm(),
                "along_move_warning": self._bracket_warning(),
            }
        return report

    def close(self) -> None:
        camera = getattr(self, "camera", None)
        if camera is not None:
            camera.close()
        self.link.close()

    def __enter__(self) -> GrblGantry:
        return self

    def __exit__(self, kind: object, *exc: object) -> None:
        if kind is not None:  # stopped by an error or Ctrl-C: nothing queued may go on moving
            self.link.hold_if_moving()
        self.close()


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None
