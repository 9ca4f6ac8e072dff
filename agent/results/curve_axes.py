"""The x axis a configuration's seeds share for their learning curves: evaluation iterations
or cumulative fits.

Under an iterations budget the seeds are evaluated at the same iterations but after different
numbers of fits; under a fits budget (``loop.budget = "fits"``) at the same nominal fits, the
multiples of ``loop.metrics_every``, but at different iterations. An axis the seeds share is
used as it is (snapped down to the nominal grid of multiples of ``step`` where one is given);
one they do not share is their mean at each evaluation.
"""

from __future__ import annotations

import numpy as np


def shared_axis(
    series: list[np.ndarray], step: int | None = None, end: int | None = None
) -> tuple[np.ndarray, bool]:
    """The common axis of ``series`` (one (E,) array per seed, all of one length) and whether
    every seed has it exactly (False: the mean over seeds). With ``step`` (a budget's
    ``loop.metrics_every``), values are first put on the nominal grid: snapped down to its
    multiples, and those at or past ``end`` (the budget's amount, where the run stopped) to
    ``end``; seeds that still differ are an error."""
    if step is not None:
        series = [_nominal(values, step, end) for values in series]
    first = series[0]
    if all(np.array_equal(values, first) for values in series):
        return first, True
    if step is not None:
        raise ValueError(
            f"the seeds were evaluated at other nominal points (multiples of {step}): "
            f"{first.tolist()} against {next(v for v in series if not np.array_equal(v, first)).tolist()}"
        )
    return np.mean(series, axis=0), False


def _nominal(values: np.ndarray, step: int, end: int | None) -> np.ndarray:
    snapped = np.floor_divide(values, step) * step
    return snapped if end is None else np.where(values >= end, end, snapped)
