"""G-code as Grbl v1.1 reads it: one cleaned line into words, and the parser's modal state.

:func:`parse_words` splits a line as :mod:`lettuce_mj.grbl.lines` cleans it;
:meth:`ParserState.execute` checks a whole block and returns the new state and the motions
it asks for, or raises :class:`GrblError` with Grbl's code and changes nothing. Supported:
G0 G1 G4 G10 L2/L20 G17 G20 G21 G28 G28.1 G30 G30.1 G53 G54-G59 G80 G90 G91 G92 G92.1 G94,
M2 M30 M3 M4 M5 M9, and the words F L N P S T X Y Z. Positions are kept in machine
coordinates; a work coordinate is the machine one less the work offset (WCO: the selected
system's offset plus the G92 offset). Arcs, probing and other words give ``error:20``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace

import numpy as np

from lettuce_mj.grbl.codes import GrblError

MM_PER_INCH = 25.4
MAX_LINE_NUMBER = 9_999_999
AXES = "XYZ"
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)")

# G and M codes -> their modal group (Grbl's groups; "nonmodal" ones act for one block).
G_GROUPS = {
    0: "motion", 1: "motion", 80: "motion",
    4: "nonmodal", 10: "nonmodal", 28: "nonmodal", 28.1: "nonmodal", 30: "nonmodal", 30.1: "nonmodal",
    92: "nonmodal", 92.1: "nonmodal",
    53: "machine", 17: "plane", 20: "units", 21: "units", 90: "distance", 91: "distance",
    94: "feed_mode", 54: "coordinates", 55: "coordinates", 56: "coordinates", 57: "coordinates",
    58: "coordinates", 59: "coordinates",
}  # fmt: skip
COORDINATE_SYSTEMS = 6  # G54 to G59
JOG_G_CODES = (20, 21, 53, 90, 91)
M_GROUPS = {2: "program", 30: "program", 3: "spindle", 4: "spindle", 5: "spindle", 9: "coolant"}
VALUE_LETTERS = set("FNPSTIJKLR") | set(AXES)
NON_NEGATIVE = set("FNPST")


def parse_words(line: str) -> list[tuple[str, float]]:
    """``"G1X10.5F300"`` -> ``[("G", 1.0), ("X", 10.5), ("F", 300.0)]``; error:1 or error:2."""
    words, at = [], 0
    while at < len(line):
        letter = line[at]
        if not letter.isalpha():
            raise GrblError(1)
        number = _NUMBER.match(line, at + 1)
        if number is None:
            raise GrblError(2)
        words.append((letter, float(number.group())))
        at = number.end()
    return words


@dataclass(frozen=True)
class Motion:
    """One straight move to ``target_mm`` (machine coordinates): rapid, or at ``feed_mm_min``."""

    target_mm: np.ndarray
    rapid: bool
    feed_mm_min: float


@dataclass(frozen=True)
class Dwell:
    seconds: float


@dataclass(frozen=True)
class ParserState:
    """Grbl's G-code parser state (what ``$G`` reports) and where queued motion will end."""

    position_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    motion: int = 0
    units: int = 21
    distance: int = 90
    feed_mm_min: float = 0.0
    spindle: int = 5
    spindle_speed: float = 0.0
    tool: int = 0
    g28_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    g30_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    coordinates: int = 54
    systems_mm: np.ndarray = field(default_factory=lambda: np.zeros((COORDINATE_SYSTEMS, 3)))
    g92_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def after_reset(self, position_mm: np.ndarray) -> ParserState:
        """The state a soft reset or homing leaves: defaults, with the stored positions and
        coordinate systems kept (Grbl keeps them in EEPROM) and the G92 offset cleared."""
        return ParserState(
            position_mm=position_mm, g28_mm=self.g28_mm, g30_mm=self.g30_mm, systems_mm=self.systems_mm
        )

    def cleared(self) -> ParserState:
        """The same state with the coordinate systems and G28/G30 positions zeroed (``$RST=#``)."""
        zero = np.zeros(3)
        return replace(self, systems_mm=np.zeros_like(self.systems_mm), g28_mm=zero, g30_mm=zero.copy())

    def work_offset_mm(self) -> np.ndarray:
        """WCO: machine position less work position."""
        return self.systems_mm[self.coordinates - 54] + self.g92_mm

    def report(self) -> str:
        """The ``$G`` line."""
        feed = self.feed_mm_min / (MM_PER_INCH if self.units == 20 else 1.0)
        return (
            f"[GC:G{self.motion} G{self.coordinates} G17 G{self.units} G{self.distance} G94 "
            f"M{self.spindle} M9 T{self.tool} F{feed:.0f} S{self.spindle_speed:.0f}]"
        )

    def execute(self, words: list[tuple[str, float]]) -> tuple[ParserState, list[Motion | Dwell]]:
        """Check and run one block: the state after it and its motions (error: nothing changes)."""
        g_codes, m_codes, values = _sort_words(words)
        scale = MM_PER_INCH if g_codes.get("units", self.units) == 20 else 1.0
        state = replace(
            self,
            units=int(g_codes.get("units", self.units)),
            distance=int(g_codes.get("distance", self.distance)),
            motion=int(g_codes.get("motion", self.motion)),
            coordinates=int(g_codes.get("coordinates", self.coordinates)),
        )
        if "F" in values:
            state = replace(state, feed_mm_min=values["F"] * scale)
        if "S" in values:
            state = replace(state, spindle_speed=values["S"])
        if "T" in values:
            if values["T"] != int(values["T"]):
                raise GrblError(23)
            state = replace(state, tool=int(values["T"]))
        if "spindle" in m_codes:
            state = replace(state, spindle=m_codes["spindle"])

        axis_words = {a: values[a] * scale for a in AXES if a in values}
        nonmodal = g_codes.get("nonmodal")
        used = set("FNST") | set(AXES if axis_words else "")
        actions: list[Motion | Dwell] = []
        if nonmodal == 4:
            if "P" not in values:
                raise GrblError(28)
            actions.append(Dwell(values["P"]))
            used.add("P")
        elif nonmodal == 10:
            used |= {"L", "P"}
        unused = set(values) - used
        if unused:
            raise GrblError(36)

        if nonmodal == 10:
            state = state._set_system(values, axis_words)
        elif nonmodal == 92:
            if not axis_words:
                raise GrblError(26)
            g92 = state.g92_mm.copy()
            system = state.systems_mm[state.coordinates - 54]
            for index, axis in enumerate(AXES):
                if axis in axis_words:
                    g92[index] = state.position_mm[index] - system[index] - axis_words[axis]
            state = replace(state, g92_mm=g92)
        elif nonmodal == 92.1:
            if axis_words:
                raise GrblError(31)
            state = replace(state, g92_mm=np.zeros(3))
        elif nonmodal in (28.1, 30.1):
            if axis_words:
                raise GrblError(31)
            stored = {"g28_mm" if nonmodal == 28.1 else "g30_mm": state.position_mm.copy()}
            state = replace(state, **stored)
        elif nonmodal in (28, 30):
            if axis_words:
                state, via = state._moved(axis_words, rapid=True)
                actions.append(via)
            home = state.g28_mm if nonmodal == 28 else state.g30_mm
            actions.append(Motion(home.copy(), True, state.feed_mm_min))
            state = replace(state, position_mm=home.copy())
        elif axis_words:
            if state.motion == 80:
                raise GrblError(31)
            if state.motion == 1 and state.feed_mm_min <= 0:
                raise GrblError(22)
            state, move = state._moved(axis_words, rapid=state.motion == 0, machine="machine" in g_codes)
            actions.append(move)
        elif "machine" in g_codes:
            raise GrblError(26)

        if m_codes.get("program") in (2, 30):
            state = replace(state, motion=1, distance=90, spindle=5, coordinates=54)
        return state, actions

    def jog(self, words: list[tuple[str, float]]) -> Motion:
        """A ``$J=`` block: a G1 move at its own F, in its own units and distance mode (G20/G21,
        G90/G91, G53), that leaves the modal state alone; error:16 for any other G, M or value
        word, error:22 without F, error:26 without axis words."""
        allowed = {("G", code) for code in JOG_G_CODES} | {(axis, None) for axis in AXES} | {("F", None)}
        if any((letter, value if letter == "G" else None) not in allowed for letter, value in words):
            raise GrblError(16)
        if not any(letter == "F" for letter, _ in words):
            raise GrblError(22)
        _, actions = self.execute([("G", 1), *words])
        if not actions or not isinstance(actions[0], Motion):
            raise GrblError(26)
        return actions[0]

    def _moved(
        self, axis_words: dict[str, float], rapid: bool, machine: bool = False
    ) -> tuple[ParserState, Motion]:
        """The move to the axis words: work coordinates (machine ones with G53), or relative."""
        target = self.position_mm.copy()
        offset = np.zeros(3) if machine else self.work_offset_mm()
        for index, axis in enumerate(AXES):
            if axis in axis_words:
                base = target[index] if self.distance == 91 and not machine else offset[index]
                target[index] = base + axis_words[axis]
        return replace(self, position_mm=target), Motion(target, rapid, self.feed_mm_min)

    def _set_system(self, values: dict[str, float], axis_words: dict[str, float]) -> ParserState:
        """G10 L2 (offsets given) or L20 (offsets making here the given work position) of
        system P (1-6 for G54-G59, 0 for the active one)."""
        if "L" not in values or "P" not in values:
            raise GrblError(28)
        if values["L"] not in (2, 20):
            raise GrblError(20)
        if values["P"] != int(values["P"]) or not 0 <= values["P"] <= COORDINATE_SYSTEMS:
            raise GrblError(29)
        if not axis_words:
            raise GrblError(26)
        index = int(values["P"]) - 1 if values["P"] else self.coordinates - 54
        systems = self.systems_mm.copy()
        for axis_index, axis in enumerate(AXES):
            if axis in axis_words:
                here = self.position_mm[axis_index] - self.g92_mm[axis_index]
                systems[index, axis_index] = axis_words[axis] if values["L"] == 2 else here - axis_words[axis]
        return replace(self, systems_mm=systems)


def _sort_words(words: list[tuple[str, float]]) -> tuple[dict, dict, dict]:
    """Group a block's words: G codes and M codes by modal group, the rest by letter."""
    g_codes: dict[str, float] = {}
    m_codes: dict[str, int] = {}
    values: dict[str, float] = {}
    for letter, value in words:
        if letter == "G":
            code = round(value, 1) if value != int(value) else int(value)
            group = G_GROUPS.get(code)
            if group is None:
                raise GrblError(20)
            if group in g_codes:
                raise GrblError(21)
            g_codes[group] = code
        elif letter == "M":
            group = M_GROUPS.get(int(value)) if value == int(value) else None
            if group is None:
                raise GrblError(20)
            if group in m_codes:
                raise GrblError(21)
            m_codes[group] = int(value)
        elif letter in VALUE_LETTERS:
            if letter in values:
                raise GrblError(25)
            if letter in NON_NEGATIVE and value < 0:
                raise GrblError(4)
            values[letter] = value
        else:
            raise GrblError(20)
    if "N" in values and not (values["N"] == int(values["N"]) and values["N"] <= MAX_LINE_NUMBER):
        raise GrblError(27)
    if "machine" in g_codes and g_codes.get("motion", 0) not in (0, 1):
        raise GrblError(20)
    return g_codes, m_codes, values
