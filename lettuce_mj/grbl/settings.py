"""Grbl's ``$$`` settings, with the machine's travel read from the MuJoCo model.

Travel ($130-$132) is each slide joint's range. The rates and accelerations are those an
X-Carve's Grbl is commonly set to (estimated: 8000 mm/min and 500 mm/s² on x and y, 500 mm/min
and 50 mm/s² on z); the model's actuators follow them with force to spare (250 N on at most
3.3 kg of moving mass). Homing and soft limits are on, as soft limits need homing in Grbl.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from lettuce_mj.grbl.codes import GrblError

# number -> (default, is a whole number, short meaning)
DEFAULTS: dict[int, tuple[float, bool, str]] = {
    0: (10, True, "step pulse, us"),
    1: (25, True, "step idle delay, ms"),
    2: (0, True, "step port invert mask"),
    3: (0, True, "direction port invert mask"),
    4: (0, True, "step enable invert"),
    5: (0, True, "limit pins invert"),
    6: (0, True, "probe pin invert"),
    10: (1, True, "status report mask: 1 = MPos (else WPos), 2 = buffer state"),
    11: (0.010, False, "junction deviation, mm"),
    12: (0.002, False, "arc tolerance, mm"),
    13: (0, True, "report inches"),
    20: (1, True, "soft limits"),
    21: (0, True, "hard limits"),
    22: (1, True, "homing cycle"),
    23: (3, True, "homing direction invert mask (x and y home at their low end)"),
    24: (25.0, False, "homing feed, mm/min"),
    25: (2000.0, False, "homing seek, mm/min"),
    26: (250, True, "homing debounce, ms"),
    27: (1.0, False, "homing pull-off, mm"),
    30: (1000, True, "max spindle speed, RPM"),
    31: (0, True, "min spindle speed, RPM"),
    32: (0, True, "laser mode"),
    100: (40.0, False, "x steps/mm"),
    101: (40.0, False, "y steps/mm"),
    102: (188.976, False, "z steps/mm"),
    110: (8000.0, False, "x max rate, mm/min"),
    111: (8000.0, False, "y max rate, mm/min"),
    112: (500.0, False, "z max rate, mm/min"),
    120: (500.0, False, "x acceleration, mm/s^2"),
    121: (500.0, False, "y acceleration, mm/s^2"),
    122: (50.0, False, "z acceleration, mm/s^2"),
    130: (750.0, False, "x max travel, mm"),
    131: (750.0, False, "y max travel, mm"),
    132: (0.0, False, "z max travel, mm"),
}
ON_OFF = {4, 5, 6, 13, 20, 21, 22, 32}  # Grbl keeps these as flags
BYTES = {0, 1, 2, 3, 10, 23, 26}  # and these as one byte each
MIN_STEP_PULSE_US = 3


class Settings:
    """The current values of Grbl's numbered settings (kept across soft resets, like EEPROM)."""

    def __init__(self, travel_mm: np.ndarray) -> None:
        self._travel_mm = travel_mm
        self.restore()

    def restore(self) -> None:
        """Every setting back to its default (``$RST=$``); travel is the model's."""
        self.values = {number: default for number, (default, _, _) in DEFAULTS.items()}
        for axis, travel in enumerate(self._travel_mm):
            self.values[130 + axis] = float(travel)

    def lines(self) -> Iterator[str]:
        """The ``$$`` report, one ``$N=value`` line per setting."""
        for number, value in self.values.items():
            whole = DEFAULTS[number][1]
            yield f"${number}={int(value)}" if whole else f"${number}={value:.3f}"

    def write(self, number: int, value: float) -> None:
        """``$N=value``, checked and stored as Grbl 1.1h does: error:3 for an unknown setting,
        error:4 for a negative value, error:6 for a step pulse under 3 us, error:10 for soft
        limits without homing ($22=0 turns soft limits off). A setting Grbl stores in a byte
        keeps the low byte of its value, an on/off one is 0 or 1."""
        if number not in DEFAULTS:
            raise GrblError(3)
        if value < 0:
            raise GrblError(4)
        whole = int(value) % 256 if number in BYTES else int(value)
        if number == 0 and whole < MIN_STEP_PULSE_US:
            raise GrblError(6)
        if number == 20 and whole and not self.values[22]:
            raise GrblError(10)
        if number == 22 and not whole:
            self.values[20] = 0.0  # no soft limits without homing, as Grbl forces
        if number in ON_OFF:
            whole = int(bool(whole))
        self.values[number] = float(whole) if DEFAULTS[number][1] else float(value)

    def per_axis(self, first: int) -> np.ndarray:
        return np.array([self.values[first + axis] for axis in range(3)])

    @property
    def steps_per_mm(self) -> np.ndarray:
        return self.per_axis(100)

    @property
    def max_rate_mm_s(self) -> np.ndarray:
        return self.per_axis(110) / 60.0

    @property
    def acceleration_mm_s2(self) -> np.ndarray:
        return self.per_axis(120)

    @property
    def travel_mm(self) -> np.ndarray:
        return self.per_axis(130)

    @property
    def soft_limits(self) -> bool:
        return bool(self.values[20])

    @property
    def homing(self) -> bool:
        return bool(self.values[22])

    @property
    def report_machine_position(self) -> bool:
        return bool(int(self.values[10]) & 1)

    @property
    def report_inches(self) -> bool:
        return bool(self.values[13])

    @property
    def report_buffer(self) -> bool:
        return bool(int(self.values[10]) & 2)
