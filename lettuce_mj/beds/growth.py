"""A bed that grows: the plants of one square region aged by some days (a later growth stage).

Only plants whose whole canopy lies inside the region grow, and each only as long as its
canopy stays inside (and up to the oldest age a layout allows), so every change of the bed
is inside the region: a camera view that does not reach the region sees the same pixels at
every stage. The other plants, the soil and the light are left as they are.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from lettuce_mj.beds.layout import Layout, Plant
from lettuce_mj.beds.plants import AGE_DAYS_RANGE

_BISECTIONS = 40  # halvings of at most 115 days: the last age that fits to within 1e-10 days


@dataclass(frozen=True)
class GrowthRegion:
    """An axis-aligned square of the bed, in workspace mm."""

    center_mm: tuple[float, float]
    side_mm: float

    def holds(self, plant: Plant) -> bool:
        """Whether ``plant``'s canopy circle lies inside the square (its edge included)."""
        reach = self.side_mm / 2 - plant.radius_mm
        (cx, cy) = self.center_mm
        return abs(plant.x_mm - cx) <= reach and abs(plant.y_mm - cy) <= reach


def grown_layout(layout: Layout, region: GrowthRegion, days: float) -> Layout:
    """``layout`` ``days`` later in ``region``: each plant whose canopy lies inside it is aged
    by ``days``, or less where its canopy would leave the region (it stops at the age whose
    canopy touches the region's edge) or pass the oldest age (120 days). Grown canopies may
    meet, so the result allows overlaps."""
    if days < 0:
        raise ValueError(f"days = {days}: a bed grows forward; give days >= 0")
    plants = tuple(_grown(plant, region, days) for plant in layout.plants)
    return replace(layout, plants=plants, allow_overlap=layout.allow_overlap or plants != layout.plants)


def _grown(plant: Plant, region: GrowthRegion, days: float) -> Plant:
    if days == 0 or not region.holds(plant):
        return plant
    oldest = min(plant.age_days + days, AGE_DAYS_RANGE[1])
    if region.holds(replace(plant, age_days=oldest)):
        return replace(plant, age_days=oldest)
    fits, leaves = plant.age_days, oldest  # the canopy grows with age: bisect its last fitting age
    for _ in range(_BISECTIONS):
        middle = (fits + leaves) / 2
        if region.holds(replace(plant, age_days=middle)):
            fits = middle
        else:
            leaves = middle
    return replace(plant, age_days=fits)
