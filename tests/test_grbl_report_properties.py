"""The driver's status-report parser on any input (Hypothesis): a report it accepts has a
finite position on every axis; anything else is refused with a ValueError."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from lettuce_mj.gantry_driver.reports import AXES, parse_status

NUMBER = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e999", "", "-", "1.2.3", "0x10", " 1"]),
    st.integers(-(10**6), 10**6).map(str),
)
FIELD = st.builds(
    lambda name, numbers: f"{name}:{','.join(numbers)}",
    st.sampled_from(["MPos", "WPos", "WCO", "FS", "Bf", "Ov", "Pn", "A"]),
    st.lists(NUMBER, min_size=0, max_size=5),
)
REPORT = st.builds(
    lambda state, fields: "<" + "|".join([state, *fields]) + ">",
    st.sampled_from(["Idle", "Run", "Hold:0", "Alarm", "", "Jog"]),
    st.lists(FIELD, max_size=5),
)
OFFSETS = st.lists(st.floats(-1e4, 1e4), min_size=3, max_size=3).map(np.array)


def check(line: str, wco_mm: np.ndarray, inches: bool) -> None:
    try:
        report = parse_status(line, 1.0, wco_mm, inches)
    except ValueError:
        return
    assert report.mpos_mm.shape == (AXES,) and np.all(np.isfinite(report.mpos_mm)), line
    assert report.wco_mm is None or (report.wco_mm.shape == (AXES,) and np.all(np.isfinite(report.wco_mm)))
    assert report.state


@settings(max_examples=400, deadline=None)
@given(REPORT, OFFSETS, st.booleans())
@example("<Idle|MPos:nan,nan,0.000|FS:0,0>", np.zeros(3), False)
@example("<Idle|MPos:400|FS:0,0>", np.zeros(3), False)
@example("<Idle|MPos:1e308,0,0|FS:0,0>", np.zeros(3), True)
@example("<Idle|WPos:1,2,3|WCO:inf,0,0>", np.zeros(3), False)
def test_a_parsed_report_has_a_finite_position_on_every_axis(line, wco_mm, inches):
    check(line, wco_mm, inches)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=80), OFFSETS, st.booleans())
def test_any_bytes_are_parsed_or_refused(data, wco_mm, inches):
    check(data.decode("ascii", "replace"), wco_mm, inches)


@pytest.mark.parametrize(
    "line",
    [
        "<Idle|MPos:nan,nan,0.000|FS:0,0>",
        "<Idle|MPos:400|FS:0,0>",
        "<Idle|MPos:400,400|FS:0,0>",
        "<Run|MPos:1,2,inf>",
        "<Idle|WPos:1,2,3|WCO:nan,0,0>",
        "<|MPos:1,2,3>",
        "<Idle|MPos:1,2,3",
    ],
)
def test_reports_without_a_whole_finite_position_are_refused(line):
    with pytest.raises(ValueError, match="status report"):
        parse_status(line, 1.0, np.zeros(3), False)


def test_a_four_axis_report_gives_x_y_z():
    report = parse_status("<Idle|MPos:1,2,3,4|FS:0,0>", 1.0, np.zeros(3), False)
    np.testing.assert_allclose(report.mpos_mm, [1, 2, 3])
