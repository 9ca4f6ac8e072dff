"""The serial line to a Grbl v1.1 controller: lines streamed by character counting, status
polled with ``?``, and every ``error:N``, ``ALARM:N``, reset or silence turned into one
:class:`DriverError`.

A thread of its own reads the line, so that status reports are timed as they arrive (at the
midpoint between the ``?`` and its answer, one ``?`` outstanding at a time) while the caller
waits for its lines to be answered. Lines are sent as soon as Grbl's 128-byte receive buffer
has room for them (:data:`RX_BUFFER_BYTES` counted, as Grbl's own streaming script does), and
each ``ok`` or ``error:N`` answers the oldest line not yet answered. Before an error or an
alarm is raised, a feed hold (``!``) stops whatever motion is still queued.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import serial

from lettuce_mj.gantry_driver.config import DriverError
from lettuce_mj.gantry_driver.reports import StatusReport, alarm_meaning, error_meaning, parse_status

RX_BUFFER_BYTES = 127  # Grbl's receive buffer holds 128 bytes; one is kept free
STATUS_HZ = 25.0  # status polls a second while waiting for motion
REPORT_TIMEOUT_S = 5.0  # a '?' unanswered this long: the controller is gone
CONNECT_TIMEOUT_S = 6.0  # an Arduino's Grbl boots in about 2 s after the port opens
READ_TIMEOUT_S = 0.05
BAUD = 115200
KEPT_REPORTS = 100_000
WCO_REPORTS = 40


class GrblLink:
    """A Grbl controller on ``port`` (a device path or a pyserial URL), connected and checked:
    Idle, its settings read (:attr:`settings`) and the work offset known (:attr:`wco_mm`)."""

    def __init__(self, port: str) -> None:
        self.port = port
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
        with self._changed:
            self._reset_seen = False  # a banner while connecting is the board booting
        self.send("$$")
        self.wait_answered()
        missing = [f"${n}" for n in (130, 131) if n not in self.settings]
        if missing:
            raise DriverError(
                f"Grbl on {self.port} did not report {' and '.join(missing)} (max travel) in $$; "
                "is it Grbl v1.1?"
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
                self._check_faults()
                if self.reports:
                    return self.reports[-1]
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

    def wait_answered(self) -> None:
        """Until every line sent has its ``ok``, polling the status meanwhile."""
        self._wait(lambda: not self._pending, "the answers to the lines sent")

    def status(self) -> StatusReport:
        """A status report asked for now (not one already on its way)."""
        self._wait(lambda: self._poll_sent is None, "a status report")
        asked = time.monotonic()
        self._poll(force=True)
        self._wait(lambda: self.reports[-1].time_s >= asked, "a status report")
        return self.reports[-1]

    def feed_hold(self) -> None:
        with contextlib.suppress(serial.SerialException, OSError):  # gone: nothing moves without it
            self._serial.write(b"!")

    def _wait(self, done: Callable[[], bool], what: str) -> None:
        """Until ``done()`` (read with the answers matched so far), polling the status at
        :data:`STATUS_HZ`; raise on an error, an alarm, a reset, a lost port or silence."""
        while True:
            with self._changed:
                self._match_answers()
                self._check_faults()
                if done():
                    return
                self._changed.wait(self._poll_every_s / 4)  # the reader wakes it on every line
            self._poll()
            if self._poll_sent is not None and time.monotonic() - self._poll_sent > REPORT_TIMEOUT_S:
                self.feed_hold()
                raise DriverError(
                    f"Grbl on {self.port} stopped answering (no status report in {REPORT_TIMEOUT_S:g} s "
                    f"while waiting for {what}); check the controller and its cable, then start again"
                )

    def _poll(self, force: bool = False) -> None:
        """A '?' when none is outstanding and the last went out a poll interval ago (or ``force``)."""
        now = time.monotonic()
        if force or (self._poll_sent is None and now - self._last_poll >= self._poll_every_s):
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
                    "the machine was held (!): fix the cause, reset it and start again"
                )

    def _check_faults(self) -> None:
        if self._lost is not None:
            raise DriverError(
                f"lost the Grbl port {self.port} ({self._lost}); reconnect the controller, home it ($H) "
                "and start again (`lettuce-agent resume RUN` continues a run from its last checkpoint)"
            )
        # the oldest line not answered is the one running (a soft-limit alarm answers it never)
        line = self._pending[0][0] if self._pending else self._last_line
        if self._alarm is not None:
            self.feed_hold()
            raise DriverError(
                f"Grbl raised ALARM:{self._alarm} ({alarm_meaning(self._alarm)}) after {line!r} "
                f"on {self.port}; the machine was held (!): reset it (Ctrl-X), home it ($H) and start again"
            )
        if self._reset_seen:
            raise DriverError(
                f"Grbl on {self.port} reset itself (its banner came) after {line!r}: the "
                "position may be lost; home it ($H) and start again"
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
                return
            if report.wco_mm is not None:
                self.wco_mm, self._wco_seen = report.wco_mm, True
            self.reports.append(report)
        elif line == "ok" or line.startswith("error:"):
            self._answers.append(line)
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
