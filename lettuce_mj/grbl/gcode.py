"""G-code as Grbl v1.1 reads it: one cleaned line into words, and the parser's modal state.

:func:`parse_words` splits a line as :mod:`lettuce_mj.grbl.lines` cleans it;
:meth:`ParserState.execute` checks a whole block in Grbl's order (so that a bad block gets the
error number Grbl gives it) and returns a :class:`Block`: the new state, the motions it asks
for and what else it does; on an error it raises :class:`GrblError` and changes nothing.
Supported, as in Grbl 1.1h built without M7: G0 G1 G2 G3 G4 G10 L2/L20 G17 G18 G19 G20 G21
G28 G28.1 G30 G30.1 G38.2-G38.5 G40 G43.1 G49 G53 G54-G59 G61 G80 G90 G91 G91.1 G92 G92.1
G93 G94, M0 M1 M2 M30 M3 M4 M5 M8 M9, and the words F I J K L N P R S T X Y Z. Positions are
kept in machine coordinates; a work coordinate is the machine one less the work offset (WCO:
the selected system's offset plus the G92 offset, plus the tool length offset on z).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace

import numpy as np

from lettuce_mj.grbl.arcs import arc_length, arc_points
from lettuce_mj.grbl.codes import GrblError

MM_PER_INCH = 25.4
MAX_LINE_NUMBER = 9_999_999
MAX_TOOL_NUMBER = 255
AXES = "XYZ"
Z = 2
COORDINATE_SYSTEMS = 6  # G54 to G59
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)")
KEPT_DIGITS = 8

# Grbl's modal groups. "nonmodal" codes act for one block; G53 is one of them.
NONMODAL = {4: "4", 10: "10", 28: "28", 30: "30", 53: "53", 92: "92"}
MOTION = {0: "0", 1: "1", 2: "2", 3: "3", 80: "80"}
PROBES = {20: "38.2", 30: "38.3", 40: "38.4", 50: "38.5"}  # G38's hundredths -> its code
PLANES = {17: (0, 1, 2), 18: (2, 0, 1), 19: (1, 2, 0)}  # first, second and linear axis
M_GROUPS = {0: "flow", 1: "flow", 2: "flow", 30: "flow", 3: "spindle", 4: "spindle", 5: "spindle"}
M_GROUPS |= {8: "coolant", 9: "coolant"}
VALUE_LETTERS = set("FIJKLNPRST") | set(AXES)
NON_NEGATIVE = set("FNPST")
JOG_GROUPS = {"distance", "units", "nonmodal"}
ARC_TARGET_ERROR_MM, ARC_TARGET_ERROR_SHARE = 0.005, 0.001


def parse_words(line: str) -> list[tuple[str, float]]:
    """``"G1X10.5F300"`` -> ``[("G", 1.0), ("X", 10.5), ("F", 300.0)]``; error:1 or error:2."""
    words, at = [], 0
    while at < len(line):
        letter = line[at]
        if not "A" <= letter <= "Z":
            raise GrblError(1)
        number = _NUMBER.match(line, at + 1)
        if number is None:
            raise GrblError(2)
        words.append((letter, grbl_float(number.group())))
        at = number.end()
    return words


def grbl_float(text: str) -> float:
    """A number as Grbl reads it: only its first :data:`KEPT_DIGITS` digits count (leading
    zeros too); later ones before the point scale it by ten, later decimals are dropped."""
    sign = -1.0 if text.startswith("-") else 1.0
    whole, _, decimals = text.lstrip("+-").partition(".")
    digits = whole + decimals
    kept = digits[:KEPT_DIGITS]
    exponent = max(len(whole) - KEPT_DIGITS, 0) - max(len(kept) - len(whole), 0)
    return sign * int(kept or "0") * 10.0**exponent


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
class Probe:
    """A G38.x move to ``target_mm`` that stops at contact; ``alarm``: no contact is an alarm
    (G38.2, G38.4); ``away``: it stops where contact ends (G38.4, G38.5)."""

    target_mm: np.ndarray
    feed_mm_min: float
    alarm: bool
    away: bool


Action = Motion | Dwell | Probe


@dataclass(frozen=True)
class ParserState:
    """Grbl's G-code parser state (what ``$G`` reports) and where queued motion will end."""

    position_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    motion: str = "0"
    plane: int = 17
    units: int = 21
    distance: int = 90
    feed_mode: int = 94
    feed_mm_min: float = 0.0  # in G93, the inverse time's number
    spindle: int = 5
    spindle_speed: float = 0.0
    flood: bool = False
    tool: int = 0
    tool_length_mm: float = 0.0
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
        offset = self.systems_mm[self.coordinates - 54] + self.g92_mm
        offset[Z] += self.tool_length_mm
        return offset

    def report(self, inches: bool) -> str:
        """The ``$G`` line; F in mm/min, or in/min with $13=1 (``inches``)."""
        feed = f"{self.feed_mm_min / MM_PER_INCH:.1f}" if inches else f"{self.feed_mm_min:.0f}"
        coolant = "M8" if self.flood else "M9"
        return (
            f"[GC:G{self.motion} G{self.coordinates} G{self.plane} G{self.units} G{self.distance} "
            f"G{self.feed_mode} M{self.spindle} {coolant} T{self.tool} F{feed} S{self.spindle_speed:.0f}]"
        )

    def execute(self, words: list[tuple[str, float]], arc_tolerance_mm: float = 0.002) -> Block:
        """Check and run one block: the state after it and what it does (error: nothing changes)."""
        return _Checker(self, words, jog=False).block(arc_tolerance_mm)

    def jog(self, words: list[tuple[str, float]]) -> Motion:
        """A ``$J=`` block: a G1 move at its own F, in its own units and distance mode (G20/G21,
        G90/G91, G53), that leaves the modal state alone; error:16 for another G or M code."""
        return _Checker(self, words, jog=True).jog_motion()


@dataclass(frozen=True)
class Block:
    """What a checked block does: ``state`` after it, its ``actions`` in order, whether it
    changes the work offset (``wco_changed``), and its program flow: ``"pause"`` (M0) or
    ``"end"`` (M2, M30)."""

    state: ParserState
    actions: list[Action]
    wco_changed: bool = False
    flow: str | None = None


class _Checker:
    """One block, checked in Grbl's order: the words one by one, then the block as a whole."""

    def __init__(self, state: ParserState, words: list[tuple[str, float]], jog: bool) -> None:
        self.state, self.jog = state, jog
        self.groups: dict[str, object] = {}  # modal group -> its code in this block
        self.values: dict[str, float] = {}
        self.axis_command: str | None = None  # "motion", "nonmodal" or "tool_length"
        for letter, value in words:
            self._word(letter, value)
        self._check()

    # -- words, one by one -------------------------------------------------------------
    def _word(self, letter: str, value: float) -> None:
        whole = math.trunc(value)
        hundredths = round(100 * (value - whole))
        if letter == "G":
            group, code = self._g_code(whole, hundredths)
        elif letter == "M":
            if hundredths > 0:
                raise GrblError(23)
            if whole not in M_GROUPS:
                raise GrblError(20)
            group, code = M_GROUPS[whole], whole
        else:
            if letter not in VALUE_LETTERS:
                raise GrblError(20)
            if letter == "T" and value > MAX_TOOL_NUMBER:
                raise GrblError(38)
            if letter in self.values:
                raise GrblError(25)
            if letter in NON_NEGATIVE and value < 0:
                raise GrblError(4)
            self.values[letter] = value
            return
        if group in self.groups:
            raise GrblError(21)
        self.groups[group] = code

    def _g_code(self, whole: int, hundredths: int) -> tuple[str, object]:
        """The modal group and code of ``G<whole>.<hundredths>``, as Grbl sorts them."""
        if whole in (10, 28, 30, 92) and hundredths == 0:
            self._axis_command("nonmodal")
        if whole in NONMODAL:
            if whole in (28, 30, 92):
                if hundredths not in (0, 10):
                    raise GrblError(20)
                return "nonmodal", f"{whole}.1" if hundredths else NONMODAL[whole]
            self._integer(hundredths)
            return "nonmodal", NONMODAL[whole]
        if whole in (0, 1, 2, 3, 38):
            self._axis_command("motion")
        if whole == 38:
            if hundredths not in PROBES:
                raise GrblError(20)
            return "motion", PROBES[hundredths]
        if whole in MOTION:
            self._integer(hundredths)
            return "motion", MOTION[whole]
        if whole in (90, 91):
            if hundredths == 0:
                return "distance", whole
            if hundredths != 10 or whole == 90:
                raise GrblError(20)
            return "arc_distance", 91.1
        if whole in (43, 49):
            self._axis_command("tool_length")
            if whole == 43 and hundredths != 10:
                raise GrblError(20)
            return "tool_length", "43.1" if whole == 43 else "49"
        if whole == 61:
            if hundredths:
                raise GrblError(20)
            return "path", 61
        groups = {17: "plane", 18: "plane", 19: "plane", 93: "feed_mode", 94: "feed_mode", 20: "units"}
        groups |= {21: "units", 40: "cutter"} | {n: "coordinates" for n in range(54, 60)}
        if whole not in groups:
            raise GrblError(20)
        self._integer(hundredths)
        return groups[whole], whole

    def _axis_command(self, kind: str) -> None:
        if self.axis_command is not None:
            raise GrblError(24)
        self.axis_command = kind

    @staticmethod
    def _integer(hundredths: int) -> None:
        if hundredths > 0:
            raise GrblError(23)

    # -- the block as a whole ------------------------------------------------------------
    def _check(self) -> None:
        state, values, groups = self.state, self.values, self.groups
        self.axis_words = {a: values[a] for a in AXES if a in values}
        if self.axis_words and self.axis_command is None:
            self.axis_command = "motion"
        if "N" in values and math.trunc(values["N"]) > MAX_LINE_NUMBER:
            raise GrblError(27)
        self.motion = "1" if self.jog else str(groups.get("motion", state.motion))
        self.units = int(groups.get("units", state.units))
        self.feed_mode = 94 if self.jog else int(groups.get("feed_mode", state.feed_mode))
        scale = MM_PER_INCH if self.units == 20 else 1.0
        self.feed = values.get("F", 0.0)
        if self.jog:
            if "F" not in values:
                raise GrblError(22)
            self.feed *= scale
        elif self.feed_mode == 93:
            if self.axis_command == "motion" and self.motion not in ("0", "80") and "F" not in values:
                raise GrblError(22)
        elif state.feed_mode == 94:
            self.feed = self.feed * scale if "F" in values else state.feed_mm_min
        used = {"N", "F"} | (set() if self.jog else {"S", "T"})
        nonmodal = groups.get("nonmodal")
        if nonmodal == "4":
            if "P" not in values:
                raise GrblError(28)
            used.add("P")
        self.plane = int(groups.get("plane", state.plane))
        axis_mm = {a: v * scale for a, v in self.axis_words.items()}
        if groups.get("tool_length") == "43.1" and set(self.axis_words) != {"Z"}:
            raise GrblError(37)
        self.coordinates = int(groups.get("coordinates", state.coordinates))
        system = state.systems_mm[self.coordinates - 54]
        self.target = state.position_mm.copy()
        self.system_write: tuple[int, np.ndarray] | None = None
        self.g92: np.ndarray | None = None
        self.home: np.ndarray | None = None
        if nonmodal == "10":
            self.system_write = self._system_write(axis_mm)
            used |= {"L", "P"}
        elif nonmodal == "92":
            if not self.axis_words:
                raise GrblError(26)
            g92 = state.g92_mm.copy()
            for index, axis in enumerate(AXES):
                if axis in axis_mm:
                    g92[index] = state.position_mm[index] - system[index] - axis_mm[axis]
                    g92[index] -= state.tool_length_mm if index == Z else 0.0
            self.g92 = g92
        elif self.axis_command != "tool_length":
            distance = int(groups.get("distance", state.distance))
            for index, axis in enumerate(AXES):
                if axis not in axis_mm:
                    continue
                if nonmodal == "53":
                    self.target[index] = axis_mm[axis]
                elif distance == 90:
                    self.target[index] = axis_mm[axis] + system[index] + state.g92_mm[index]
                    self.target[index] += state.tool_length_mm if index == Z else 0.0
                else:
                    self.target[index] = axis_mm[axis] + state.position_mm[index]
            if nonmodal in ("28", "30"):
                home = (state.g28_mm if nonmodal == "28" else state.g30_mm).copy()
                if self.axis_words:
                    for index, axis in enumerate(AXES):
                        if axis not in axis_mm:
                            home[index] = state.position_mm[index]
                else:
                    self.axis_command = None
                self.home = home
            elif nonmodal == "53" and self.motion not in ("0", "1"):
                raise GrblError(30)
        self.arc: tuple[tuple[float, float], bool] | None = None
        if self.motion == "80":
            if self.axis_words:
                raise GrblError(31)
        elif self.axis_command == "motion":
            used |= self._check_motion(scale)
        if self.axis_command is not None:
            used |= set(AXES)
        if set(values) - used:
            raise GrblError(36)
        if self.jog and (set(groups) - JOG_GROUPS or nonmodal not in (None, "53")):
            raise GrblError(16)

    def _system_write(self, axis_mm: dict[str, float]) -> tuple[int, np.ndarray]:
        """G10 L2 (offsets given) or L20 (offsets making here the given work position)."""
        state, values = self.state, self.values
        if not axis_mm:
            raise GrblError(26)
        if "P" not in values and "L" not in values:
            raise GrblError(28)
        number = math.trunc(values.get("P", 0.0))
        if number > COORDINATE_SYSTEMS:
            raise GrblError(29)
        mode = values.get("L", 0.0)
        if mode != 20 and (mode != 2 or "R" in values):
            raise GrblError(20)
        index = number - 1 if number else self.coordinates - 54
        offsets = state.systems_mm[index].copy()
        for axis_index, axis in enumerate(AXES):
            if axis not in axis_mm:
                continue
            if mode == 20:
                offsets[axis_index] = state.position_mm[axis_index] - state.g92_mm[axis_index] - axis_mm[axis]
                offsets[axis_index] -= state.tool_length_mm if axis_index == Z else 0.0
            else:
                offsets[axis_index] = axis_mm[axis]
        return index, offsets

    def _check_motion(self, scale: float) -> set[str]:
        """G0-G3 and G38.x's checks; the value words they use."""
        if self.motion == "0":
            if not self.axis_words:
                self.axis_command = None
            return set()
        if self.feed == 0:
            raise GrblError(22)
        if self.motion == "1":
            if not self.axis_words:
                self.axis_command = None
            return set()
        if self.motion in ("2", "3"):
            return self._check_arc(scale)
        if not self.axis_words:
            raise GrblError(26)
        if np.array_equal(self.target, self.state.position_mm):
            raise GrblError(33)
        return set()

    def _check_arc(self, scale: float) -> set[str]:
        first, second, _ = PLANES[self.plane]
        if not self.axis_words:
            raise GrblError(26)
        if AXES[first] not in self.axis_words and AXES[second] not in self.axis_words:
            raise GrblError(32)
        start = self.state.position_mm
        x, y = self.target[first] - start[first], self.target[second] - start[second]
        clockwise = self.motion == "2"
        if "R" in self.values:
            if np.array_equal(start, self.target):
                raise GrblError(33)
            radius = self.values["R"] * scale
            four_h2 = 4.0 * radius * radius - x * x - y * y
            if four_h2 < 0:
                raise GrblError(34)
            h_x2_div_d = -math.sqrt(four_h2) / math.hypot(x, y)
            if not clockwise:
                h_x2_div_d = -h_x2_div_d
            if radius < 0:
                h_x2_div_d = -h_x2_div_d
            self.arc = ((0.5 * (x - y * h_x2_div_d), 0.5 * (y + x * h_x2_div_d)), clockwise)
            return {"R"}
        letters = "IJK"
        if letters[first] not in self.values and letters[second] not in self.values:
            raise GrblError(35)
        i, j = (self.values.get(letters[axis], 0.0) * scale for axis in (first, second))
        radius = math.hypot(i, j)
        miss = abs(math.hypot(x - i, y - j) - radius)
        if miss > ARC_TARGET_ERROR_MM and (miss > 0.5 or miss > ARC_TARGET_ERROR_SHARE * radius):
            raise GrblError(33)
        self.arc = ((i, j), clockwise)
        return set(letters)

    # -- what the block does -------------------------------------------------------------
    def block(self, arc_tolerance_mm: float) -> Block:
        old, groups, values = self.state, self.groups, self.values
        state = replace(
            old,
            feed_mode=self.feed_mode,
            feed_mm_min=self.feed,
            spindle_speed=values.get("S", old.spindle_speed),
            tool=math.trunc(values["T"]) if "T" in values else old.tool,
            spindle=int(groups.get("spindle", old.spindle)),
            flood=groups["coolant"] == 8 if "coolant" in groups else old.flood,
            plane=self.plane,
            units=self.units,
            distance=int(groups.get("distance", old.distance)),
            coordinates=self.coordinates,
        )
        actions: list[Action] = []
        wco_changed = "coordinates" in groups
        if groups.get("nonmodal") == "4":
            actions.append(Dwell(values["P"]))
        if "tool_length" in groups:
            length = self._tool_length()
            wco_changed |= length != old.tool_length_mm
            state = replace(state, tool_length_mm=length)
        nonmodal = groups.get("nonmodal")
        if self.system_write is not None:
            index, offsets = self.system_write
            systems = state.systems_mm.copy()
            systems[index] = offsets
            state = replace(state, systems_mm=systems)
            wco_changed |= index == self.coordinates - 54
        elif self.home is not None:
            if self.axis_command is not None:
                actions.append(Motion(self.target.copy(), True, state.feed_mm_min))
            actions.append(Motion(self.home.copy(), True, state.feed_mm_min))
            state = replace(state, position_mm=self.home.copy())
        elif nonmodal in ("28.1", "30.1"):
            stored = {"g28_mm" if nonmodal == "28.1" else "g30_mm": old.position_mm.copy()}
            state = replace(state, **stored)
        elif self.g92 is not None:
            state, wco_changed = replace(state, g92_mm=self.g92), True
        elif nonmodal == "92.1":
            state, wco_changed = replace(state, g92_mm=np.zeros(3)), True
        state = replace(state, motion=self.motion)
        if self.motion != "80" and self.axis_command == "motion":
            actions += self._motion_actions(state, arc_tolerance_mm)
            state = replace(state, position_mm=self.target.copy())
        flow = None
        if "flow" in groups and groups["flow"] != 1:
            flow = "pause" if groups["flow"] == 0 else "end"
        if flow == "end":
            state = replace(
                state, motion="1", plane=17, distance=90, feed_mode=94, coordinates=54, spindle=5, flood=False
            )
            wco_changed = True
        return Block(state, actions, wco_changed, flow)

    def _tool_length(self) -> float:
        scale = MM_PER_INCH if self.units == 20 else 1.0
        return self.axis_words["Z"] * scale if self.groups["tool_length"] == "43.1" else 0.0

    def _motion_actions(self, state: ParserState, arc_tolerance_mm: float) -> list[Action]:
        start, target = self.state.position_mm, self.target
        inverse = state.feed_mode == 93
        if self.motion in PROBES.values():
            away, alarm = self.motion in ("38.4", "38.5"), self.motion in ("38.2", "38.4")
            feed = float(np.linalg.norm(target - start)) * self.feed if inverse else self.feed
            return [Probe(target.copy(), feed, alarm, away)]
        if self.motion in ("0", "1"):
            length = float(np.linalg.norm(target - start))
            feed = length * self.feed if inverse else self.feed
            return [Motion(target.copy(), self.motion == "0", feed)]
        assert self.arc is not None
        offset, clockwise = self.arc
        points = arc_points(start, target, offset, PLANES[self.plane], clockwise, arc_tolerance_mm)
        feed = arc_length(start, points) * self.feed if inverse else self.feed
        return [Motion(point, False, feed) for point in points]

    def jog_motion(self) -> Motion:
        return Motion(self.target.copy(), False, self.feed)
