"""What the report measures of a run beyond R²."""

from __future__ import annotations

import numpy as np
import pytest


def test_sample_spread_is_1_for_an_even_cover_and_0_for_one_cell():
    from agent.learner.metrics import sample_spread

    centres = np.array([(x, y) for x in np.arange(25, 750, 50) for y in np.arange(25, 750, 50)])
    assert sample_spread(centres, 0.0, 750.0) == pytest.approx(1.0)
    assert sample_spread(np.full((10, 2), 300.0), 0.0, 750.0) == 0.0
    half = centres[centres[:, 0] < 375]  # 7 of 15 columns, evenly
    assert sample_spread(half, 0.0, 750.0) == pytest.approx(np.log(len(half)) / np.log(225))
