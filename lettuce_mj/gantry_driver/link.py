"""The serial line to a Grbl v1.1 controller: lines streamed by character counting, status
polled with ``?``, and every ``error:N``, ``ALARM:N``, reset or silence turned into one
:class:`DriverError`.

A thread of its own reads the line, so that status reports are timed as they arrive (at the
midpoint between the ``?`` and its answer, one ``?`` outstanding at a time) while the caller
waits for its lines to be answered. Lines are sent as soon as Grbl's 128-byte receive buffer
has room for them (:data:`RX_BUFFER_BYTES` counted, as Grbl's own streaming script does), and
each ``ok`` or ``error:N`` answers the oldest line not yet answered. Before an error or an
alarm is raised, a feed hold (``!``) stops whatever motion is still queued; so does Ctrl-C
unless the machine stands Idle with every line answered (a hold would keep it held).

Every wait is bounded: no readable status report for :data:`REPORT_TIMEOUT_S`, lines left
unanswered while Grbl reports Idle for :data:`ANSWER_TIMEOUT_S`, or a state in which nothing
the driver sent will run (:data:`FAULT_STATES`) end it with a :class:`DriverError`.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import serial

from lettuce_mj.gantry_driver.config import AGENT_RESUME_HINT, DriverError
from lettuce_mj.gantry_driver.reports import StatusReport, alarm_meaning, error_meaning, parse_status

RX_BUFFER_BYTES = 127  # Grbl's receive buffer holds 128 bytes; one is kept free
STATUS_HZ = 25.0  # status polls a second while waiting for motion
REPORT_TIMEOUT_S = 5.0  # no status report it can read this long: the controller is gone
ANSWER_TIMEOUT_S = 2.0  # Idle this long with a line unanswered: its ok was lost
FAULT_STATES = ("Alarm", "Sleep", "Check")  # nothing sent moves the machine (Check: runs nothing)
CONNECT_TIMEOUT_S = 6.0  # an Arduino's Grbl boots in about 2 s after the port opens
READ_TIMEOUT_S = 0.05
BAUD = 115200
KEPT_REPORTS = 100_000
WCO_REPORTS = 40


class GrblLink:
    """A Grbl controller on ``port`` (a device path or a pyserial URL), connected and checked:
    Idle, its travel read (:attr:`settings`) and the work offset known (:attr:`wco_mm`, the
    latest one Grbl reported: it sends it after every change). ``resume_hint`` ends the errors
    that stop a run: how to continue it."""

    def __init__(self, port: str, resume_hint: str = AGENT_RESUME_HINT) -> None:
        self.port = port
        self._again = f"start again ({resume_hint})"
        self._poll_every_s = 1.0 / STATUS_HZ
        try:
            self._serial = serial.serial_for_url(port, baudrate=BAUD, timeout=READ_TIMEOUT_S)
        except (serial.SerialException, OSError, ValueError) as error:
            raise DriverError(
                f"Grbl port {port!r} does not open ({_reason(error)}); give the controller's serial "
                "device (e.g. /dev/ttyACM0) or socket://HOST:PORT of a serial bridge"
            ) from None
        self._changed = threading.Condition()
        self._answers: deque[str] = deque()  # ok / error:N not yet matched to their lines
        self._pending: deque[tuple[str, int]] = deque()  # lines sent and their bytes, unanswered
        self.reports: deque[StatusReport] = deque(maxlen=KEPT_REPORTS)
        self.settings: dict[int, float] = {}
        self.build_options: str | None = None  # the letters of $I's [OPT:...] line, if it has one
        self.wco_mm = np.zeros(3)
        self._wco_seen = False
        self._inches = False
        self._alarm: int | None = None
        self._lost: str | None = None
        self._reset_seen = False
        self._poll_sent: float | None = None  # when the '?' not answered yet went out
        self._last_poll = 0.0
        self._report_asked = -np.inf  # when the '?' of the last readable report went out
        self._report_arrived = -np.inf  # when the last readable report came
        self._refused: str | None = None  # the last report refused, if one came after it
        self._idle_unanswered_since: float | None = None  # Idle reported with lines unanswered
        self._connected = False  # states are checked once connected (the first is at connect)
        self._last_line = "(nothing sent yet)"
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read_lines, name="grbl-reader", daemon=True)
        self._reader.start()
        try:
            self._connect()
        except BaseException:
            self.close()
            raise

    # -- connecting --------------------------------------------------------------------
    def _connect(self) -> None:
        first = self._first_report()
        if first.state != "Idle":
            fix = (
                "home it with $H (soft limits need $20=1 and homing $22=1), or unlock with $X once "
                "you know where it is"
                if first.state == "Alarm"
                else "resume a hold with ~ or wait until it is Idle"
            )
            raise DriverError(f"Grbl on {self.port} is in {first.state}, not Idle; {fix}, then start again")
        self._connected = True
        self.send("$$")
        self.wait_answered()
        missing = [f"${n}" for n in (130, 131) if n not in self.settings]
        if missing:
            raise DriverError(
                f"Grbl on {self.port} did not report {' and '.join(missing)} (max travel) in $$; "
                "is it Grbl v1.1?"
            )
        for number in (130, 131):
            travel = self.settings[number]
            if not (np.isfinite(travel) and travel > 0):
                raise DriverError(
                    f"Grbl on {self.port} reports ${number}={travel:g} (max travel, mm): the driver keeps "
                    f"every target inside it; set it to the machine's travel (e.g. ${number}=800), then "
                    "start again"
                )
        self._inches = bool(self.settings.get(13, 0))
        self.send("$I")
        self.wait_answered()
        for _ in range(WCO_REPORTS):  # Grbl adds WCO to one report in 10 to 30
            if self._wco_seen:
                break
            self.status()
        else:
            raise DriverError(
                f"Grbl on {self.port} sent no work offset (WCO) in {WCO_REPORTS} status reports; "
                "is it Grbl v1.1, built with WCO in its reports?"
            )
        self.send("G21 G90")  # millimetres, absolute targets
        self.wait_answered()

    def _first_report(self) -> StatusReport:
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while time.monotonic() < deadline:
            self._poll(force=True)  # again every 0.25 s: a booting board drops what it gets
            with self._changed:
                self._changed.wait_for(lambda: bool(self.reports) or self._lost is not None, 0.25)
                if self._reset_seen:  # a banner now is the board booting (an Arduino resets on open)
                    self._reset_seen = False
                    self.reports.clear()  # any report before it is from before the reset
                    continue
                self._check_faults()
                if self.reports:
                    return self.reports[-1]
        if self._refused is not None:
            raise DriverError(
                f"Grbl on {self.port} sent no status report it can read in {CONNECT_TIMEOUT_S:g} s (the "
                f"last: {self._refused!r}; a position needs finite x, y and z): is it Grbl v1.1?"
            )
        raise DriverError(
            f"no Grbl answered on {self.port} within {CONNECT_TIMEOUT_S:g} s (no status report to '?'); "
            "check the port, the baud rate (115200) and that Grbl runs there"
        )

    # -- lines -------------------------------------------------------------------------
    def send(self, line: str) -> None:
        """Stream one line: sent once Grbl's receive buffer has room for it."""
        data = (line + "\n").encode("ascii")
        self._wait(
            lambda: sum(n for _, n in self._pending) + len(data) <= RX_BUFFER_BYTES, f"room for {line!r}"
        )
        with self._changed:  # before the write: its answer may come at once
            self._pending.append((line, len(data)))
        self._last_line = line
        self._write(data)

    def wait_answered(self, timeout_s: float | None = None) -> None:
        """Until every line sent has its ``ok``, polling the status meanwhile; with
        ``timeout_s``, a hold and a DriverError once it has taken longer."""
        self._wait(lambda: not self._pending, "the answers to the lines sent", timeout_s=timeout_s)

    def status(self) -> StatusReport:
        """A status report asked for now (not one already on its way)."""
        asked = time.monotonic()
        self._wait(lambda: self._report_asked >= asked, "a status report", eager=True)
        return self.reports[-1]

    def feed_hold(self) -> None:
        with contextlib.suppress(serial.SerialException, OSError):  # gone: nothing moves without it
            self._serial.write(b"!")

    def hold_if_moving(self) -> None:
        """A feed hold unless the machine is known to stand still (Idle, every line answered):
        a hold on an Idle Grbl would keep it held for the next sender."""
        with self._changed:
            still = not self._pending and bool(self.reports) and self.reports[-1].idle
        if not still:
            self.feed_hold()

    def _wait(
        self, done: Callable[[], bool], what: str, eager: bool = False, timeout_s: float | None = None
    ) -> None:
        """Until ``done()`` (read with the answers matched so far), polling the status at
        :data:`STATUS_HZ` (``eager``: as soon as the last poll is answered); raise on an error,
        an alarm, a reset, a lost port, silence, a lost ``ok`` or after ``timeout_s``. Ctrl-C
        holds the machine unless it stands still."""
        started = time.monotonic()
        try:
            while True:
                with self._changed:
                    self._match_answers()
                    self._check_faults()
                    if done():
                        return
                    self._changed.wait(self._poll_every_s / 4)  # the reader wakes it on every line
                self._poll(eager=eager)
                self._check_time(started, what, timeout_s)
        except KeyboardInterrupt:
            self.hold_if_moving()
            raise

    def _check_time(self, started: float, what: str, timeout_s: float | None) -> None:
        now = time.monotonic()
        if now - max(started, self._report_arrived) > REPORT_TIMEOUT_S:
            self.feed_hold()
            if self._refused is not None:
                raise DriverError(
                    f"Grbl on {self.port} sent no status report it can read in {REPORT_TIMEOUT_S:g} s "
                    f"while waiting for {what} (the last: {self._refused!r}; a position needs finite x, y "
                    f"and z); the machine was held (!): check its firmware and cable, then {self._again}"
                )
            raise DriverError(
                f"Grbl on {self.port} stopped answering (no status report in {REPORT_TIMEOUT_S:g} s "
                f"while waiting for {what}); the machine was held (!): check the controller and its "
                f"cable, then {self._again}"
            )
        idle_since = self._idle_unanswered_since
        if idle_since is not None and self._pending and now - idle_since > ANSWER_TIMEOUT_S:
            self.feed_hold()
            raise DriverError(
                f"Grbl on {self.port} is Idle but has not answered {self._pending[0][0]!r} in "
                f"{ANSWER_TIMEOUT_S:g} s (its ok lost or garbled on the line?); the machine was held "
                f"(!): check the cable and baud rate, then {self._again}"
            )
        if timeout_s is not None and now - started > timeout_s:
            self.feed_hold()
            state = self.reports[-1].state if self.reports else "silent"
            raise DriverError(
                f"Grbl on {self.port} is still {state} after {timeout_s:.3g} s waiting for {what} after "
                f"{self._last_line!r} (longer than that move takes at its rates $110, $111, $120, "
                f"$121); the machine was held (!): check it, then {self._again}"
            )

    def _poll(self, force: bool = False, eager: bool = False) -> None:
        """A '?' when none is outstanding and the last went out a poll interval ago (or at
        once with ``eager``), or now with ``force``."""
        now = time.monotonic()
        due = eager or now - self._last_poll >= self._poll_every_s
        if force or (self._poll_sent is None and due):
            self._poll_sent = self._last_poll = now
            self._write(b"?")

    def _match_answers(self) -> None:
        while self._answers:
            answer = self._answers.popleft()
            if not self._pending:
                continue  # a line of no one's here (another sender on a shared bridge)
            line, _ = self._pending.popleft()
            if answer.startswith("error:"):
                self.feed_hold()
                code = int(answer[6:]) if answer[6:].isdigit() else -1
                raise DriverError(
                    f"Grbl answered error:{code} ({error_meaning(code)}) to {line!r} on {self.port}; "
                    f"the machine was held (!): fix the cause, reset it and {self._again}"
                )

    def _check_faults(self) -> None:
        if self._lost is not None:
            raise DriverError(
                f"lost the Grbl port {self.port} ({self._lost}); reconnect the controller, home it ($H) "
                f"and {self._again}"
            )
        # the oldest line not answered is the one running (a soft-limit alarm answers it never)
        line = self._pending[0][0] if self._pending else self._last_line
        if self._alarm is not None:
            self.feed_hold()
            raise DriverError(
                f"Grbl raised ALARM:{self._alarm} ({alarm_meaning(self._alarm)}) after {line!r} "
                f"on {self.port}; the machine was held (!): reset it (Ctrl-X), home it ($H) and {self._again}"
            )
        state = self.reports[-1].state if self._connected and self.reports else ""
        if state.startswith(FAULT_STATES):
            self.feed_hold()
            raise DriverError(
                f"Grbl on {self.port} reports {state} after {line!r} (no ALARM:N line came): nothing "
                f"sent runs there; the machine was held (!): reset it (Ctrl-X), home it ($H) and "
                f"{self._again}"
            )
        if self._reset_seen:
            raise DriverError(
                f"Grbl on {self.port} reset itself (its banner came) after {line!r}: the "
                f"position may be lost; home it ($H) and {self._again}"
            )

    def _write(self, data: bytes) -> None:
        try:
            self._serial.write(data)
        except (serial.SerialException, OSError) as error:
            with self._changed:
                self._lost = self._lost or _reason(error)
                self._check_faults()

    # -- the reader thread -------------------------------------------------------------
    def _read_lines(self) -> None:
        buffer = b""
        try:
            while not self._stop.is_set():
                chunk = self._serial.read(max(1, self._serial.in_waiting))
                if not chunk:
                    continue
                arrived = time.monotonic()
                *lines, buffer = (buffer + chunk).split(b"\n")
                with self._changed:
                    for line in lines:
                        self._take(line.decode("ascii", "replace").strip(), arrived)
                    self._changed.notify_all()
        except (serial.SerialException, OSError, TypeError, AttributeError) as error:
            # pyserial's socket handler raises TypeError/AttributeError when closed under a read
            with self._changed:
                if not self._stop.is_set():
                    self._lost = _reason(error)
                self._changed.notify_all()

    def _take(self, line: str, arrived: float) -> None:
        """One line from Grbl; a garbled one (noise on the wire) is passed over."""
        if line.startswith("<"):
            asked = self._poll_sent if self._poll_sent is not None else arrived
            self._poll_sent = None  # answered, even if garbled: the next poll asks again
            try:
                report = parse_status(line, (asked + arrived) / 2, self.wco_mm, self._inches)
            except ValueError:
                self._refused = line
                return
            if report.wco_mm is not None:
                self.wco_mm, self._wco_seen = report.wco_mm, True
            self.reports.append(report)
            self._report_asked, self._report_arrived, self._refused = asked, arrived, None
            if not (report.idle and self._pending):
                self._idle_unanswered_since = None
            elif self._idle_unanswered_since is None:
                self._idle_unanswered_since = arrived
        elif line == "ok" or line.startswith("error:"):
            self._answers.append(line)
            self._idle_unanswered_since = None  # an answer: the line is moving on
        elif line.startswith("ALARM:") and line[6:].isdigit():
            self._alarm = int(line[6:])
        elif line.startswith("Grbl "):
            self._reset_seen = True
        elif line.startswith("[OPT:") and line.endswith("]"):
            self.build_options = line[5:-1].split(",")[0]
        elif line.startswith("$") and "=" in line:
            number, _, value = line[1:].partition("=")
            with contextlib.suppress(ValueError, IndexError):  # "$0=10 (step pulse, usec)" in 0.9
                self.settings[int(number)] = float(value.split()[0])

    def close(self) -> None:
        self._stop.set()
        self._reader.join(1.0)
        with contextlib.suppress(serial.SerialException, OSError):
            self._serial.close()


def _reason(error: BaseException) -> str:
    return str(error) or type(error).__name__
