"""Properties of the Grbl emulator's line reader and G-code parser, on random input (Hypothesis).

The machine is the real one over the gantry's MuJoCo model; nothing is stepped: what is
checked is what the parser accepts and what it plans (the queued moves)."""

import string

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from lettuce_mj.grbl.gcode import MM_PER_INCH
from lettuce_mj.grbl.lines import LINE_BUFFER_SIZE, LineReader
from lettuce_mj.grbl.machine import Machine, State
from lettuce_mj.grbl.motion import Axes, Segment
from lettuce_mj.grbl.protocol import RX_BUFFER_SIZE, Protocol
from lettuce_mj.sim._gl import import_mujoco

mujoco = import_mujoco()
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def new_protocol(one_marker_scene):
    model = one_marker_scene.model

    def make() -> Protocol:
        machine = Machine(Axes(model, mujoco.MjData(model)))
        machine.execute("$X")
        machine.out.clear()
        return Protocol(machine)

    return make


def planned_segments(machine: Machine) -> list[Segment]:
    items = [machine.motion.current, *machine.motion.queue]
    return [item for item in items if isinstance(item, Segment)]


def assert_inside_travel(machine: Machine) -> None:
    limits = machine.limits_mm()
    for point in [machine.parser.position_mm, *(s.end for s in planned_segments(machine))]:
        assert np.all(np.isfinite(point))
        assert np.all(point >= limits[:, 0] - 1e-9) and np.all(point <= limits[:, 1] + 1e-9), point


@FAST
@given(chunks=st.lists(st.binary(max_size=300), max_size=8))
def test_random_bytes_never_crash_overfill_or_plan_outside_travel(new_protocol, chunks):
    protocol = new_protocol()
    for chunk in chunks:
        protocol.receive(chunk)
        protocol.run_lines()
        assert len(protocol.rx) < RX_BUFFER_SIZE
    assert_inside_travel(protocol.machine)
    assert all(isinstance(line, str) for line in protocol.machine.out)


number = st.floats(-2000, 2000, allow_nan=False).map(lambda v: f"{v:.3f}".rstrip("0").rstrip("."))
word = st.tuples(st.sampled_from("GMXYZFSPTN"), number | st.integers(0, 100).map(str))
special = st.sampled_from(["G28.1", "G30.1", "G28", "G30", "G53", "G91", "G20", "M2", "(note)"])
looking_valid = st.lists(word.map("".join) | special, max_size=6).map(" ".join)


@FAST
@given(lines=st.lists(looking_valid, max_size=12))
def test_random_g_code_lines_never_crash_or_plan_outside_travel(new_protocol, lines):
    protocol = new_protocol()
    for line in lines:
        protocol.receive(line.encode() + b"\n")
        protocol.run_lines()
        answers = [a for a in protocol.machine.out if a == "ok" or a.startswith(("error:", "ALARM:"))]
        if not answers:  # only a line waiting on simulated time (a dwell, a hold before an alarm)
            assert protocol.machine.needs_time or protocol.machine.state is State.HOLD, line  # or M0's pause
            break
        protocol.machine.out.clear()
        if protocol.machine.critical:
            break
    assert_inside_travel(protocol.machine)


# A small model of Grbl's modal state: absolute/relative, mm/inch, and where G0/G1 go.
@st.composite
def programs(draw):
    lines, expected = [], np.zeros(3)
    relative, inches = False, False
    for _ in range(draw(st.integers(1, 12))):
        words, now_relative, now_inches = [], relative, inches
        if draw(st.booleans()):
            now_relative = draw(st.booleans())
            words.append("G91" if now_relative else "G90")
        if draw(st.booleans()):
            now_inches = draw(st.booleans())
            words.append("G20" if now_inches else "G21")
        words.append(draw(st.sampled_from(["G0", "G1 F1200"])))
        unit = MM_PER_INCH if now_inches else 1.0
        target = expected.copy()
        for axis, letter in enumerate("XY"):
            if draw(st.booleans()):
                value = round(draw(st.integers(-300_000, 700_000)) / 1000.0 / unit, 3)
                target[axis] = (target[axis] if now_relative else 0.0) + value * unit
                words.append(f"{letter}{value:.3f}")
        if not np.all((target[:2] >= 0.0) & (target[:2] <= 750.0)):
            continue  # would alarm: not part of a valid program
        lines.append(" ".join(words))
        expected, relative, inches = target, now_relative, now_inches
    return lines, expected


@FAST
@given(program=programs())
def test_valid_programs_plan_the_moves_the_modal_state_gives(new_protocol, program):
    lines, expected = program
    protocol = new_protocol()
    for line in lines:
        protocol.receive(line.encode() + b"\n")
        protocol.run_lines()
    machine = protocol.machine
    assert machine.out.count("ok") == len(lines) and machine.state in (State.RUN, State.IDLE), machine.out
    np.testing.assert_allclose(machine.parser.position_mm, expected, atol=1e-9)
    segments = planned_segments(machine)
    for before, after in zip(segments, segments[1:], strict=False):
        np.testing.assert_array_equal(before.end, after.start)  # one chained path
    if segments:
        half_step = 0.5 / machine.settings.steps_per_mm  # moves end on whole steps, as Grbl plans them
        assert np.all(np.abs(segments[-1].end - expected) <= half_step + 1e-9)


@FAST
@given(text=st.binary(max_size=400))
@example(text=b"g1 x\xdf")  # found: str.upper made one byte two ("SS"), past the line's length
def test_the_line_reader_keeps_lines_short_clean_and_in_upper_case(text):
    reader, lines = LineReader(), []
    for byte in text + b"\n":
        try:
            line = reader.feed(byte)
        except Exception as error:  # only Grbl's overflow, and only for an over-long line
            assert str(error).startswith("error:11")
            continue
        if line is not None:
            lines.append(line)
    for line in lines:
        assert len(line) < LINE_BUFFER_SIZE
        assert not any(c in line for c in " (/;\t\r\n" + string.ascii_lowercase)
        assert set(line) <= set(text.upper().decode("latin-1"))  # each character one byte received
