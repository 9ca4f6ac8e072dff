"""What Grbl v1.1 says back: status reports, and the meanings of its error and alarm codes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lettuce_mj.grbl.codes import ERRORS

ALARMS = {
    1: "Hard limit triggered; position lost, re-home",
    2: "Soft limit: a motion target exceeds the machine travel",
    3: "Reset while in motion; position lost, re-home",
    4: "Probe fail: the probe is not in the expected initial state",
    5: "Probe fail: the probe did not contact the workpiece",
    6: "Homing fail: reset during the homing cycle",
    7: "Homing fail: safety door opened during homing",
    8: "Homing fail: pull-off did not clear the limit switch",
    9: "Homing fail: no limit switch found within the search distance",
}
"""Grbl v1.1's alarm table."""

MM_PER_INCH = 25.4


def error_meaning(code: int) -> str:
    return ERRORS.get(code, "not in this driver's table; see Grbl v1.1's error codes")


def alarm_meaning(code: int) -> str:
    return ALARMS.get(code, "not in this driver's table; see Grbl v1.1's alarm codes")


@dataclass(frozen=True)
class StatusReport:
    """One ``<...>`` report: the state and the machine position, timed on the driver's clock."""

    state: str
    """``Idle``, ``Run``, ``Hold:0``, ``Alarm``, ..."""
    mpos_mm: np.ndarray
    """(3,) machine position, mm."""
    wco_mm: np.ndarray | None
    """(3,) work coordinate offset when the report carried one (Grbl sends it now and then)."""
    time_s: float
    """When the machine stood there: halfway between the ``?`` and the report's arrival."""

    @property
    def idle(self) -> bool:
        return self.state == "Idle"


def parse_status(line: str, time_s: float, wco_mm: np.ndarray, inches: bool) -> StatusReport:
    """A ``<State|MPos:x,y,z|...|WCO:x,y,z>`` line (or with ``WPos:``, which adds ``wco_mm``,
    the offset last reported, back). ``inches``: Grbl reports inches ($13=1)."""
    fields = line.strip().strip("<>").split("|")
    values: dict[str, np.ndarray] = {}
    for item in fields[1:]:
        name, _, numbers = item.partition(":")
        if name in ("MPos", "WPos", "WCO"):
            values[name] = np.array([float(v) for v in numbers.split(",")][:3]) * (
                MM_PER_INCH if inches else 1
            )
    offset = values.get("WCO")
    if "MPos" in values:
        mpos = values["MPos"]
    elif "WPos" in values:
        mpos = values["WPos"] + (wco_mm if offset is None else offset)
    else:
        raise ValueError(f"status report {line!r} has neither MPos nor WPos")
    return StatusReport(fields[0], mpos, offset, time_s)
