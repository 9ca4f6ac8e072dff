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


AXES = 3  # x, y, z: a report's positions have at least these (a 4-axis build sends one more)


def parse_status(line: str, time_s: float, wco_mm: np.ndarray, inches: bool) -> StatusReport:
    """A ``<State|MPos:x,y,z|...|WCO:x,y,z>`` line (or with ``WPos:``, which adds ``wco_mm``,
    the offset last reported, back). ``inches``: Grbl reports inches ($13=1). A report whose
    positions are not finite or lack an axis is refused (ValueError): nothing there says where
    the machine is."""
    text = line.strip()
    if not (text.startswith("<") and text.endswith(">")):
        raise ValueError(f"status report {line!r} is not enclosed in <...>")
    fields = text[1:-1].split("|")
    values: dict[str, np.ndarray] = {}
    for item in fields[1:]:
        name, _, numbers = item.partition(":")
        if name in ("MPos", "WPos", "WCO"):
            values[name] = _axes(name, numbers, line, MM_PER_INCH if inches else 1.0)
    offset = values.get("WCO")
    if "MPos" in values:
        mpos = values["MPos"]
    elif "WPos" in values:
        mpos = values["WPos"] + (wco_mm if offset is None else offset)
    else:
        raise ValueError(f"status report {line!r} has neither MPos nor WPos")
    if not fields[0] or not np.all(np.isfinite(mpos)):
        raise ValueError(f"status report {line!r} has no state or no finite position")
    return StatusReport(fields[0], mpos, offset, time_s)


def _axes(name: str, numbers: str, line: str, scale: float) -> np.ndarray:
    try:
        with np.errstate(over="ignore"):  # too large in mm: not finite, refused below
            values = np.array([float(value) for value in numbers.split(",")], dtype=np.float64) * scale
    except ValueError:
        raise ValueError(f"status report {line!r}: {name} {numbers!r} is not numbers") from None
    if len(values) < AXES or not np.all(np.isfinite(values)):
        raise ValueError(f"status report {line!r}: {name} needs {AXES} finite values, has {numbers!r}")
    return values[:AXES]
