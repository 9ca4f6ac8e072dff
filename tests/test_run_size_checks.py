"""The sizes and types a run is given are checked before any long work (the CAE's training),
each refusal naming the fix."""

from __future__ import annotations

import numpy as np
import pytest

from agent.cli.main import _parse_set
from agent.runs.config import RunConfig, with_overrides
from agent.runs.run import start_run
from agent.runs.shipped_inputs import LocalInputs
from lettuce_mj.datasets.grid import GridImages
from lettuce_mj.datasets.replay import ReplaySimulator


class _NoCAE(LocalInputs):
    """The run's own inputs, except that asking for its CAE fails the test."""

    def caes(self, config, images, progress):
        raise AssertionError("the CAE was asked for before the sizes were checked")


def _six_by_six(tmp_path, monkeypatch) -> str:
    """A replayed 6 x 6 grid over the bed, 36 images as a small driver scan gives: the path
    of its image set."""
    axis = np.linspace(50.0, 700.0, 6)
    grid = np.array([(x, y) for y in axis for x in axis])
    gray = np.zeros((len(grid), 64, 64), np.uint8)
    monkeypatch.setattr(
        "agent.runs.shipped_inputs.run_simulator",
        lambda _config, *_, **__: ReplaySimulator(GridImages(grid, {"gray": gray})),
    )
    np.savez(tmp_path / "images.npz", gray=gray, positions_mm=grid)
    return str(tmp_path / "images.npz")


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"data.test_size": 50}, r"data.test_size = 50 exceeds the 36 images .*--set data.test_size=N"),
        (
            {"data.test_from": "off-grid", "data.test_size": 50},
            r"data.test_size = 50 exceeds the \d+ cell centres .*--set data.test_size=N",
        ),
        (
            {"data.test_size": 10, "goals.unreachable": 50},
            r"goals.unreachable = 50 exceeds the \d+ cell centres .*--set goals.unreachable=N",
        ),
        (
            {"data.test_size": 30, "goals.count": 9},
            r"goals.count = 9 exceeds the 6 images .*--set goals.count=N",
        ),
    ],
)
def test_a_set_too_large_for_the_image_set_is_refused_before_the_cae(
    tmp_path, monkeypatch, overrides, message
):
    images = _six_by_six(tmp_path, monkeypatch)
    config = with_overrides(RunConfig(), {"data.images": images, "data.test_from": "all"} | overrides)
    with pytest.raises(ValueError, match=message):
        start_run(config, tmp_path / "run", progress=False, inputs=_NoCAE())
    assert not (tmp_path / "run" / "setup.npz").exists()


@pytest.mark.parametrize("value", ["0", '"0"'])
def test_a_camera_index_is_taken_as_a_number_or_a_string(value):
    config = with_overrides(RunConfig(), _parse_set([f"simulator.camera={value}"]))
    assert config.simulator.camera == "0"
