"""The ``[growth]`` section: a bed whose plants grow during the run (agent.learner.growth)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

REACHABLE_MM = (0.0, 750.0)
"""The gantry's workspace on x and y (lettuce_mj.sim.workspace.WORKSPACE_MM, which the learner
may not import; the part checks the simulator's against it)."""


@dataclass(frozen=True)
class GrowthConfig:
    """At each iteration of ``at`` the plants of one square region of the bed grow ``days``
    older (each while its canopy stays inside the region; lettuce_mj.beds.growth)."""

    at: list[int] = field(default_factory=list)
    """The iterations at which the bed changes, strictly increasing, each > 0; empty: no growth.
    The change comes before that iteration, so its evaluation sees the new bed."""
    days: float = 10.0
    """Age added to the region's plants at each change."""
    dose: float = 0.1
    """The region's area as a fraction of the reachable workspace's (a square, in (0, 1])."""
    center_x_mm: float = 375.0
    """The region's centre on x; the whole square must lie inside the workspace."""
    center_y_mm: float = 375.0
    """The region's centre on y."""

    def __post_init__(self) -> None:
        for index, iteration in enumerate(self.at):
            if type(iteration) is not int or iteration <= 0:
                raise ValueError(
                    f"growth.at[{index}] = {iteration!r}: give the iterations of the changes as "
                    "integers > 0, e.g. growth.at = [1000, 3000]"
                )
        if any(later <= earlier for earlier, later in zip(self.at, self.at[1:], strict=False)):
            raise ValueError(
                f"growth.at = {self.at} is not strictly increasing; list each change's iteration "
                "once, in order"
            )
        _check_positive("days", self.days, math.inf)
        _check_positive("dose", self.dose, 1.0)
        low, high = REACHABLE_MM
        for axis, center in (("x", self.center_x_mm), ("y", self.center_y_mm)):
            first, last = low + self.side_mm / 2, high - self.side_mm / 2
            if not first <= center <= last:
                raise ValueError(
                    f"growth.center_{axis}_mm = {center!r}: the region (a square of side "
                    f"{self.side_mm:.1f} mm for growth.dose = {self.dose:g}) reaches outside the bed's "
                    f"workspace [{low:g}, {high:g}] mm; give a centre in [{first:.1f}, {last:.1f}]"
                )

    @property
    def side_mm(self) -> float:
        """The side of the square region, mm."""
        low, high = REACHABLE_MM
        return math.sqrt(self.dose) * (high - low)

    @property
    def region_mm(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The region's corners, ((x low, y low), (x high, y high)) in mm."""
        half = self.side_mm / 2
        return (
            (self.center_x_mm - half, self.center_y_mm - half),
            (self.center_x_mm + half, self.center_y_mm + half),
        )


def _check_positive(name: str, value: float, high: float) -> None:
    """``0 < value <= high``, finite, or one error naming ``growth.<name>``."""
    if not (math.isfinite(value) and 0 < value <= high):
        bound = "> 0" if high == math.inf else f"in (0, {high:g}]"
        raise ValueError(f"growth.{name} = {value!r} is out of range; it must be {bound}")
