"""Grbl v1.1's machine: its states, what each line does in them, and its reports.

States as ``?`` reports them: ``Idle``, ``Run``, ``Hold:1`` (slowing down) / ``Hold:0``
(stopped), ``Home`` and ``Alarm``. With homing enabled ($22=1) the machine starts in
``Alarm`` until ``$H`` or ``$X``. A motion target outside the travel with soft limits on
($20=1) stops any motion under control, reports ``ALARM:2`` and ``[MSG:Reset to continue]``,
and then ignores every line until a soft reset (Ctrl-X), which answers that line's ``ok``;
after it the machine stays in ``Alarm`` until ``$X`` or ``$H``, as Grbl does. A reset that
cuts motion short reports ``ALARM:3``; one after a completed feed hold keeps ``Idle``.

Machine coordinates are the gantry's joints in mm: x and y home at 0 (their low end) and run
to $130/$131 (Grbl built with HOMING_FORCE_SET_ORIGIN, homing low: ``$I`` lists option ``Z``);
z homes at 0 and runs over its joint's range. Work coordinates are machine ones
less the work offset (G10 L2/L20, G92), reported as ``WCO`` and by ``$#``.
"""

from __future__ import annotations

import re
from dataclasses import replace
from enum import Enum

import numpy as np

from lettuce_mj.grbl.codes import (
    ABORT_DURING_CYCLE_ALARM,
    HOMING_RESET_ALARM,
    PROBE_CONTACT_ALARM,
    SOFT_LIMIT_ALARM,
    GrblError,
)
from lettuce_mj.grbl.gcode import MM_PER_INCH, Block, Dwell, Motion, ParserState, Probe, parse_words
from lettuce_mj.grbl.motion import Axes, MotionQueue, Segment
from lettuce_mj.grbl.overrides import Overrides
from lettuce_mj.grbl.settings import Settings

VERSION = "1.1h"
BANNER = f"Grbl {VERSION} ['$' for help]"
# status reports between two that carry WCO (and override values): idle, and while busy
WCO_EVERY, WCO_EVERY_BUSY, OVERRIDES_EVERY, OVERRIDES_EVERY_BUSY = 10, 30, 10, 20
PROGRAM_END = "[MSG:Pgm End]"
_COMMAND_LETTERS = set("$#CGHIJNRSX")
_SETTING_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)")


class State(Enum):
    IDLE = "Idle"
    RUN = "Run"
    HOLD = "Hold"
    HOME = "Home"
    ALARM = "Alarm"
    JOG = "Jog"
    CHECK = "Check"
    SLEEP = "Sleep"


class Machine:
    """The firmware's side of the serial line, over the gantry's MuJoCo model and data.

    :meth:`execute` runs one received line; :meth:`feed_hold`, :meth:`resume`,
    :meth:`soft_reset` and :meth:`status` are the real-time commands; :meth:`step` advances
    one physics step. Everything the machine says is appended to :attr:`out`.
    """

    def __init__(self, axes: Axes) -> None:
        self.axes = axes
        self.settings = Settings(axes.range_mm[:, 1] - axes.range_mm[:, 0])
        self.motion = MotionQueue(axes)
        self.out: list[str] = []
        self.parser = ParserState(position_mm=self._reported_position())
        self.state = State.ALARM if self.settings.homing else State.IDLE
        self.critical = False  # after a soft-limit alarm: only real-time commands until a reset
        self._pending_alarm: int | None = None
        self._waiting_ok = False  # G4, M2 and $H answer once done
        self._when_done: list[str] = []  # what is said before that ok (M2's message)
        self._pausing = False  # M0: a hold once the motion before it is done
        self._limit_line = False  # the line a soft limit stopped: answered ok at the reset
        self._cancelling_jog = False
        self._wco_in = 0  # reports before the next that carries WCO
        self._overrides_in = 1
        self.overrides = Overrides()
        self.spindle_rpm = 0.0  # the spindle as it turns (M3/M4 outside check mode), and coolant
        self.spindle_on: int | None = None
        self.flood = False
        self.build_info = ""
        self._probe: Probe | None = None  # the probe move under way
        self.probe_mm, self.probe_succeeded = np.zeros(3), False
        self.startup = ["", ""]  # $N0 and $N1: blocks run after each reset (kept, like EEPROM)
        self._boot()

    # -- real-time commands ------------------------------------------------------------
    def status(self, rx_free: int) -> str:
        """The ``?`` report, e.g. ``<Run|MPos:12.000,0.000,0.000|FS:3000,0>``: ``WPos`` instead
        with $10=0, inches with $13=1."""
        state = self.state.value
        if self.state is State.HOLD:
            state += ":0" if self._hold_complete() else ":1"
        settings, offset = self.settings, self.parser.work_offset_mm()
        if settings.report_machine_position:
            fields = [state, f"MPos:{self._coordinates(self._reported_position())}"]
        else:
            fields = [state, f"WPos:{self._coordinates(self._reported_position() - offset)}"]
        if settings.report_buffer:
            fields.append(f"Bf:{self.motion.free()},{rx_free}")
        feed = self.motion.moving_speed_mm_s * 60
        fields.append(f"FS:{self._rate(feed)},{self.spindle_rpm:.0f}")
        busy = self.state in (State.RUN, State.HOLD, State.JOG, State.HOME)
        if self._wco_in > 0:
            self._wco_in -= 1
        else:
            self._wco_in = (WCO_EVERY_BUSY if busy else WCO_EVERY) - 1
            self._overrides_in = self._overrides_in or 1  # the override values in the next report
            fields.append(f"WCO:{self._coordinates(offset)}")
        if self._overrides_in > 0:
            self._overrides_in -= 1
        else:
            self._overrides_in = (OVERRIDES_EVERY_BUSY if busy else OVERRIDES_EVERY) - 1
            fields.append(f"Ov:{self.overrides.report()}")
            accessories = {3: "S", 4: "C"}.get(self.spindle_on or 0, "") + ("F" if self.flood else "")
            if accessories:
                fields.append(f"A:{accessories}")
        return "<" + "|".join(fields) + ">"

    def _rate(self, mm_min: float) -> str:
        return f"{mm_min / MM_PER_INCH:.1f}" if self.settings.report_inches else f"{mm_min:.0f}"

    def override(self, byte: int) -> None:
        """0x90-0x9D (feed, rapid and spindle overrides), 0xA0 (flood toggle): Grbl's
        real-time overrides; a change shows in the next report's ``Ov:``."""
        if self.overrides.apply(byte):
            self._overrides_in = 0
            self._spin()
        if byte == 0xA0 and self.state in (State.IDLE, State.RUN, State.HOLD):
            self.flood = not self.flood
            self.parser = replace(self.parser, flood=self.flood)
            self._overrides_in = 0

    def feed_hold(self) -> None:
        if self.state is State.JOG:  # a hold ends a jog
            self.jog_cancel()
        elif self.state in (State.IDLE, State.RUN):
            self.state = State.HOLD
            self.motion.hold = True

    def resume(self) -> None:
        if self.state is State.HOLD and self._hold_complete() and self._pending_alarm is None:
            self.motion.hold = False
            self.state = State.RUN if self.motion.moving else State.IDLE
            if self._waiting_ok and not self.motion.busy:  # an M0 pause, over
                self._waiting_ok = False
                self.out.append("ok")

    def jog_cancel(self) -> None:
        """0x85: slow the jog to a stop and drop the jogs queued after it."""
        if self.state is State.JOG:
            self.motion.hold, self._cancelling_jog = True, True

    def soft_reset(self) -> None:
        """Ctrl-X: stop at once, drop queued motion and reset the parser; alarms stay. A stop
        that keeps position (a completed hold) is no alarm; motion cut short is (ALARM:3)."""
        if self.state is State.HOME:
            self._alarm(HOMING_RESET_ALARM)
        elif (
            self.motion.moving
            and not self.critical
            and not (self.state is State.HOLD and self._hold_complete())
        ):
            self._alarm(ABORT_DURING_CYCLE_ALARM)
        if self._limit_line:
            self.out.append("ok")
        self.motion.clear()
        self.critical, self._pending_alarm, self._waiting_ok = False, None, False
        self._cancelling_jog = self._pausing = self._limit_line = False
        self._probe = None
        self._when_done = []
        self.overrides = Overrides()
        self.spindle_on, self.spindle_rpm, self.flood = None, 0.0, False
        self._wco_in = self._overrides_in = 0  # Grbl clears both report counters on a reset
        if self.state is State.SLEEP:  # the steppers were off: the position may be lost
            self.state = State.ALARM
        elif self.state is not State.ALARM:
            self.state = State.IDLE
        self.parser = self.parser.after_reset(self._reported_position())
        self._boot()

    # -- lines -------------------------------------------------------------------------
    def ready(self) -> bool:
        """Whether the next line can run now (Grbl leaves it in the receive buffer otherwise)."""
        blocked = self.critical or self._waiting_ok or self._pending_alarm is not None
        held = self.state in (State.HOLD, State.SLEEP)
        return not blocked and not held and self.motion.free() >= 2

    def execute(self, line: str) -> None:
        """Run one line as :class:`lettuce_mj.grbl.lines.LineReader` cleans it; answer ok or error:N."""
        try:
            done = self._system(line) if line.startswith("$") else self._gcode(line)
        except GrblError as error:
            self.out.append(f"error:{error.code}")
            return
        if done:
            self.out.append("ok")

    def _gcode(self, line: str) -> bool:
        if not line:
            return True
        if self.state in (State.ALARM, State.JOG):
            raise GrblError(9)
        block = self.parser.execute(parse_words(line), self.settings.values[12])
        checking = self.state is State.CHECK
        start = self._on_steps(self.parser.position_mm)
        for action in block.actions:
            if isinstance(action, Motion | Probe) and not self._inside(action.target_mm):
                self._soft_limit()  # what was planned before it runs, then the alarm
                self._limit_line = True
                return False
            if checking:
                continue
            if isinstance(action, Dwell):
                self.motion.add(action)
                self._waiting_ok = True
                continue
            if isinstance(action, Motion) and action.rapid:
                segment = self._segment(start, action.target_mm, np.inf, self.overrides.rapid_share)
            else:
                segment = self._segment(
                    start, action.target_mm, self.overrides.feed_mm_min(action.feed_mm_min) / 60.0
                )
            self.motion.add(segment)
            start = segment.end
            if self.state is State.IDLE:
                self.state = State.RUN
            if isinstance(action, Probe):
                self._probe, self._waiting_ok = action, True
        before, self.parser = self.parser, block.state
        if not checking:
            self._follow(block, before)
        return self._flow(block, checking)

    def _follow(self, block: Block, before: ParserState) -> None:
        """The spindle, coolant and work offset a block sets (not in check mode)."""
        state = block.state
        spindle_set = state.spindle != before.spindle or (
            before.spindle != 5 and state.spindle_speed != before.spindle_speed
        )
        if spindle_set or state.flood != before.flood or block.flow == "end":
            self._overrides_in = 0  # Grbl puts a spindle or coolant change in the next report
        self.spindle_on = state.spindle if state.spindle in (3, 4) else None
        self.flood = state.flood
        self._spin()
        if block.wco_changed:
            self._wco_in = 0

    def _spin(self) -> None:
        """The spindle's speed: the programmed S times its override, within $30/$31; 0 when off."""
        if self.spindle_on is None:
            self.spindle_rpm = 0.0
            return
        low, high = self.settings.values[31], self.settings.values[30]
        rpm = self.parser.spindle_speed * self.overrides.spindle / 100.0
        self.spindle_rpm = high if low >= high or rpm >= high else (0.0 if rpm == 0 else max(rpm, low))

    def _flow(self, block: Block, checking: bool) -> bool:
        """M0 holds once the motion before it is done, and answers after the resume; M2/M30
        end the program (their message) once it is done. Whether the line answers now."""
        if block.flow == "end":
            if checking or not self.motion.busy:
                self.out.append(PROGRAM_END)
                return not self._waiting_ok
            self._when_done.append(PROGRAM_END)
            self._waiting_ok = True
        elif block.flow == "pause" and not checking:
            self._pausing = self._waiting_ok = True
            if not self.motion.busy:
                self._pause()
        return not self._waiting_ok

    def _system(self, line: str) -> bool:
        command = line[1:]
        if command == "":
            self.out.append("[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]")
        elif command == "G":
            self.out.append(self.parser.report(self.settings.report_inches))
        elif command == "X":
            if self.state is State.ALARM:
                self.state = State.IDLE
                self.out.append("[MSG:Caution: Unlocked]")
        elif command == "$":
            if self.state in (State.RUN, State.HOLD):
                raise GrblError(8)
            self.out.extend(self.settings.lines())
        elif command.startswith("J="):
            self._jog(command[2:])
        elif command == "C":
            return self._check_mode()
        elif self.state not in (State.IDLE, State.ALARM):
            raise GrblError(8)
        elif command == "SLP":
            self.out.append("ok")  # the sleep starts once the line is done, as in Grbl
            self.motion.clear()
            self.state = State.SLEEP
            self.out.append("[MSG:Sleeping]")
            return False
        elif command.startswith("RST="):
            self._restore(command[4:])
            self.out.append("ok")
            self.soft_reset()  # as Grbl, which resets to take the restored values in
            return False
        elif command.startswith("N"):
            self._startup_blocks(command[1:])
        elif command == "#":
            self.out.extend(self._parameters())
        elif command == "I":
            self.out.extend(
                [f"[VER:{VERSION}.lettuce-mj:{self.build_info}]", f"[OPT:VZ,{MotionQueue.CAPACITY},128]"]
            )
        elif command.startswith("I="):
            self.build_info = command[2:]
        elif command == "H":
            return self._home()
        elif command[:1] in _COMMAND_LETTERS:  # a known command's letter, and more after it
            raise GrblError(3)
        else:
            self._write_setting(command)
        return True

    def _write_setting(self, command: str) -> None:
        """``$N=value``: error:2 where a number is missing, error:3 for anything else after it."""
        number = _SETTING_NUMBER.match(command)
        if number is None:
            raise GrblError(2)
        if not command[number.end() :].startswith("="):
            raise GrblError(3)
        value = _SETTING_NUMBER.match(command, number.end() + 1)
        if value is None:
            raise GrblError(2)
        if value.end() != len(command) or float(number.group()) > 255:
            raise GrblError(3)
        self.settings.write(int(float(number.group())), float(value.group()))
        if int(float(number.group())) == 13:
            self._wco_in = 0  # WCO in the new units in the next report, as Grbl

    def _jog(self, block: str) -> None:
        """``$J=``: a G1 move at its own F, in its own units and distance mode, that leaves the
        parser's modal state as it was; out of travel it is refused (error:15), not an alarm."""
        if self.state not in (State.IDLE, State.JOG):
            raise GrblError(8)
        move = self.parser.jog(parse_words(block))
        if not self._inside(move.target_mm):
            raise GrblError(15)
        start = self._on_steps(self.parser.position_mm)
        self.motion.add(self._segment(start, move.target_mm, move.feed_mm_min / 60.0))
        self.parser = replace(self.parser, position_mm=move.target_mm)
        self.state = State.JOG

    def _check_mode(self) -> bool:
        """``$C``: into check mode from Idle; out of it through a soft reset."""
        if self.state is State.CHECK:
            self.out.extend(["[MSG:Disabled]", "ok"])
            self.soft_reset()
            return False
        if self.state is not State.IDLE:
            raise GrblError(8)
        self.state = State.CHECK
        self.out.append("[MSG:Enabled]")
        return True

    def _restore(self, what: str) -> None:
        """``$RST=$`` (settings), ``$RST=#`` (offsets and stored positions) or ``$RST=*`` (all)."""
        if what not in ("$", "#", "*"):
            raise GrblError(3)
        if what in ("$", "*"):
            self.settings.restore()
        if what in ("#", "*"):
            self.parser = self.parser.cleared()
        if what == "*":
            self.startup = ["", ""]
        self.out.append("[MSG:Restoring defaults]")

    def _startup_blocks(self, rest: str) -> None:
        """``$N`` lists the startup blocks; ``$Nn=block`` runs a block and, if it is good, stores it."""
        if rest == "":
            self.out.extend(f"$N{n}={block}" for n, block in enumerate(self.startup))
            return
        number = _SETTING_NUMBER.match(rest)
        if number is None:
            raise GrblError(2)
        if not rest[number.end() :].startswith("="):
            raise GrblError(3)
        block = rest[number.end() + 1 :]
        self._gcode(block)
        if int(float(number.group())) < len(self.startup):
            self.startup[int(float(number.group()))] = block

    def _parameters(self) -> list[str]:
        point, parser = self._coordinates, self.parser
        systems = [f"[G{54 + i}:{point(offset)}]" for i, offset in enumerate(parser.systems_mm)]
        stored = [f"[G28:{point(parser.g28_mm)}]", f"[G30:{point(parser.g30_mm)}]"]
        length = self._coordinates(np.array([parser.tool_length_mm]))
        return [*systems, *stored, f"[G92:{point(parser.g92_mm)}]", f"[TLO:{length}]", self._probe_report()]

    def _probe_report(self) -> str:
        return f"[PRB:{self._coordinates(self.probe_mm)}:{int(self.probe_succeeded)}]"

    def _coordinates(self, point_mm: np.ndarray) -> str:
        """A point as Grbl reports it: mm to 3 decimals, or inches to 4 with $13=1."""
        if self.settings.report_inches:
            return ",".join(f"{value / MM_PER_INCH + 0.0:.4f}" for value in point_mm)
        return ",".join(f"{value + 0.0:.3f}" for value in point_mm)

    def _home(self) -> bool:
        if not self.settings.homing:
            raise GrblError(5)
        seek = self.settings.values[25] / 60.0
        here = self.axes.position_mm()
        raised = np.array([here[0], here[1], 0.0])  # z first, clear of the bed, then x and y
        self.motion.add(self._segment(here, raised, seek))
        self.motion.add(self._segment(raised, np.zeros(3), seek))
        self.state, self._waiting_ok = State.HOME, True
        return False

    # -- time --------------------------------------------------------------------------
    def step(self) -> None:
        """One physics step, and the state changes it brings."""
        self.motion.step()
        if self._pending_alarm is not None and self._hold_complete():
            self._raise_critical(self._pending_alarm)
        if self._cancelling_jog and self._hold_complete():
            self.motion.clear()
            self.parser = replace(self.parser, position_mm=self._reported_position())
            self._cancelling_jog = False
        if self.state in (State.RUN, State.JOG) and not self.motion.moving:
            self.state = State.IDLE
        if self._pausing and not self.motion.busy:
            self._pause()
        if self._waiting_ok and not self.motion.busy and self.state is not State.HOLD:
            self._waiting_ok = False
            if self.state is State.HOME:
                self.state = State.IDLE
                self.parser = self.parser.after_reset(np.zeros(3))
            if self._probe is not None:
                self._probe_done(self._probe)
            self.out.extend(self._when_done)
            self._when_done = []
            self.out.append("ok")

    def _pause(self) -> None:
        """M0: a feed hold, once the motion before it is done; its ok comes with the resume."""
        self._pausing = False
        self.state, self.motion.hold = State.HOLD, True

    def _probe_done(self, probe: Probe) -> None:
        """A probe move ended without contact (the bed is not probed): G38.2/G38.4 alarm
        (ALARM:5) and keep the last probe position; G38.3/G38.5 take this one, unsucceeded."""
        self._probe = None
        if probe.alarm:
            self._alarm(PROBE_CONTACT_ALARM)
        else:
            self.probe_mm = self._reported_position()
        self.probe_succeeded = False
        self.out.append(self._probe_report())

    @property
    def needs_time(self) -> bool:
        """Whether simulated time has to run (something moves, dwells or settles)."""
        return self.motion.busy

    # -- limits and alarms -------------------------------------------------------------
    def limits_mm(self) -> np.ndarray:
        """(3, 2) soft limits: each axis runs over its travel from home at 0, in the direction
        of its joint's range."""
        travel = self.settings.travel_mm
        upward = self.axes.range_mm[:, 1] > 0
        return np.stack([np.where(upward, 0.0, -travel), np.where(upward, travel, 0.0)], axis=1)

    def _inside(self, target_mm: np.ndarray) -> bool:
        if not self.settings.soft_limits:
            return True
        limits = self.limits_mm()
        return bool(np.all((target_mm >= limits[:, 0] - 1e-9) & (target_mm <= limits[:, 1] + 1e-9)))

    def _soft_limit(self) -> None:
        if self.motion.moving:  # queued moves are inside: stop under control first
            self.motion.hold = True
            self._pending_alarm = SOFT_LIMIT_ALARM
        else:
            self._raise_critical(SOFT_LIMIT_ALARM)

    def _raise_critical(self, code: int) -> None:
        self.motion.clear()
        self._pending_alarm = None
        self._alarm(code)
        self.out.append("[MSG:Reset to continue]")
        self.critical = True

    def _alarm(self, code: int) -> None:
        self.state = State.ALARM
        self.out.append(f"ALARM:{code}")

    def _boot(self) -> None:
        self.out.extend(["", BANNER])
        if self.state is State.ALARM:
            self.out.append("[MSG:'$H'|'$X' to unlock]")
            return
        for block in filter(None, self.startup):
            try:
                self._gcode(block)
                self.out.append(f">{block}:ok")
            except GrblError as error:
                self.out.append(f">{block}:error:{error.code}")

    def _hold_complete(self) -> bool:
        return self.motion.stopped() and self.motion.at_rest()

    def _reported_position(self) -> np.ndarray:
        """The joints in whole steps (Grbl counts steps) at 3 decimals, no -0.000: what reports
        and the parser see."""
        return self._on_steps(self.axes.position_mm()).round(3) + 0.0

    def _on_steps(self, point_mm: np.ndarray) -> np.ndarray:
        """The nearest whole step of each axis (an axis without steps/mm is left as it is)."""
        steps = self.settings.steps_per_mm
        return np.where(steps > 0, np.round(point_mm * steps) / np.where(steps > 0, steps, 1.0), point_mm)

    def _segment(
        self, start: np.ndarray, end: np.ndarray, feed_mm_s: float, rate_share: float = 1.0
    ) -> Segment:
        """A move to ``end`` at the nearest whole step of each axis, as Grbl plans in steps."""
        settings = self.settings
        on_steps = self._on_steps(end)
        max_rate = settings.max_rate_mm_s * rate_share
        return Segment.plan(start, on_steps, feed_mm_s, max_rate, settings.acceleration_mm_s2)
