"""Grbl v1.1's numbered responses: ``error:N`` for a rejected line, ``ALARM:N`` for an alarm.

Numbers and meanings are those of Grbl v1.1's documentation (its error and alarm code tables).
"""

from __future__ import annotations

ERRORS = {
    1: "Expected command letter",
    2: "Bad number format",
    3: "Invalid statement",
    4: "Negative value",
    5: "Setting disabled",
    6: "Step pulse too short",
    8: "Not idle",
    9: "G-code lock (alarm or jog state)",
    10: "Homing not enabled",
    11: "Line overflow",
    12: "Max step rate exceeded",
    15: "Travel exceeded",
    16: "Invalid jog command",
    20: "Unsupported command",
    21: "Modal group violation",
    22: "Undefined feed rate",
    23: "Command requires an integer value",
    24: "More than one command needs axis words",
    25: "Repeated word",
    26: "No axis words",
    27: "Invalid line number",
    28: "Value word missing",
    29: "Unsupported coordinate system",
    30: "G53 without G0 or G1",
    31: "Axis words with G80",
    32: "No axis words in the arc's plane",
    33: "Invalid motion target",
    34: "Arc radius too small for its end points",
    35: "No arc offsets in the arc's plane",
    36: "Unused value words",
    37: "G43.1 needs exactly the z axis word",
    38: "Tool number over 255",
}

# ALARM:N numbers used here (Grbl v1.1's alarm table)
SOFT_LIMIT_ALARM = 2  # motion target exceeds machine travel; position kept
ABORT_DURING_CYCLE_ALARM = 3  # reset while in motion; re-homing recommended
PROBE_CONTACT_ALARM = 5  # a G38.2/G38.4 probe move ended without contact
HOMING_RESET_ALARM = 6  # reset during the homing cycle


class GrblError(Exception):
    """A line Grbl rejects: the machine answers ``error:<code>`` and nothing moves."""

    def __init__(self, code: int) -> None:
        super().__init__(f"error:{code} ({ERRORS[code]})")
        self.code = code
