"""The crops a bed can grow: each species' shape, growth and colour (see :mod:`lettuce_mj.beds.plants`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Species:
    """Shape, growth and colour of one crop. Lengths in mm at ``size`` = 1."""

    name: str
    description: str
    max_diameter_mm: float  # canopy diameter of a mature plant
    maturity_days: float  # age at which the canopy reaches ~95 % of its final size
    max_leaves: int  # leaf count of a mature plant
    aspect: float  # leaf length / leaf width
    width_peak: float  # fraction of the blade length where it is widest
    petiole: float  # fraction of the leaf length that is a bare stalk
    elevation_deg: tuple[float, float]  # midrib elevation of the outer and inner leaves
    curl: tuple[float, float]  # midrib bend (radians over the leaf) outer, inner; + droops
    cupping: tuple[float, float]  # edge lift as a fraction of half-width, outer, inner
    ruffle: float  # default margin wave amplitude, fraction of half-width
    ruffle_waves: float  # waves along one side of the margin
    lobes: int  # lobes along each side (0: entire margin)
    lobe_depth: float  # fraction of the half-width cut by a lobe sinus
    petiole_rgb: RGB
    blade_rgb: RGB
    tip_rgb: RGB  # colour towards the tip and margin (red for red lettuces)
    heart_rgb: RGB  # colour of the youngest inner leaves
    margin_tint: float  # how far the tip colour spreads in from the margin (0..1)
    midrib: float = 0.2  # width of the pale midrib, fraction of the blade width
    tip: float = 0.8  # exponent of the blade profile: < 0.5 blunt, rounded tips; >= 1 pointed

    def growth(self, age_days: float) -> float:
        """Fraction of the mature canopy diameter reached at ``age_days`` (logistic)."""
        mid, rate = 0.5 * self.maturity_days, 6.0 / self.maturity_days
        low = 1 / (1 + math.exp(rate * mid))
        return (1 / (1 + math.exp(-rate * (age_days - mid))) - low) / (1 - low)


SPECIES: dict[str, Species] = {
    s.name: s
    for s in (
        Species(
            name="butterhead",
            description="butterhead lettuce: round, soft, strongly cupped leaves closing into a loose head",
            max_diameter_mm=280,
            maturity_days=60,
            max_leaves=26,
            aspect=1.05,
            width_peak=0.62,
            petiole=0.06,
            elevation_deg=(18, 62),
            curl=(0.5, -1.4),
            cupping=(0.25, 0.9),
            ruffle=0.12,
            ruffle_waves=3,
            lobes=0,
            lobe_depth=0.0,
            petiole_rgb=(0.78, 0.86, 0.55),
            blade_rgb=(0.36, 0.62, 0.20),
            tip_rgb=(0.30, 0.55, 0.16),
            heart_rgb=(0.70, 0.82, 0.36),
            margin_tint=0.2,
            tip=0.45,
        ),
        Species(
            name="romaine",
            description="romaine (cos) lettuce: tall, narrow, upright leaves with a stiff pale midrib",
            max_diameter_mm=240,
            maturity_days=70,
            max_leaves=26,
            aspect=2.6,
            width_peak=0.75,
            petiole=0.0,
            elevation_deg=(32, 80),
            curl=(0.6, -0.3),
            cupping=(0.45, 0.8),
            ruffle=0.08,
            ruffle_waves=4,
            lobes=0,
            lobe_depth=0.0,
            petiole_rgb=(0.82, 0.90, 0.66),
            blade_rgb=(0.16, 0.40, 0.10),
            tip_rgb=(0.13, 0.33, 0.08),
            heart_rgb=(0.45, 0.66, 0.24),
            margin_tint=0.15,
            midrib=0.35,
            tip=0.35,
        ),
        Species(
            name="oakleaf",
            description="red oak-leaf lettuce: open rosette of deeply lobed leaves with red-bronze tips",
            max_diameter_mm=260,
            maturity_days=55,
            max_leaves=30,
            aspect=1.9,
            width_peak=0.7,
            petiole=0.05,
            elevation_deg=(22, 60),
            curl=(0.6, 0.0),
            cupping=(0.1, 0.35),
            ruffle=0.25,
            ruffle_waves=5,
            lobes=4,
            lobe_depth=0.55,
            petiole_rgb=(0.72, 0.80, 0.50),
            blade_rgb=(0.42, 0.30, 0.12),
            tip_rgb=(0.45, 0.08, 0.10),
            heart_rgb=(0.50, 0.60, 0.22),
            margin_tint=0.75,
        ),
        Species(
            name="brassica",
            description="young cabbage (brassica): few broad blue-green waxy leaves on long stalks",
            max_diameter_mm=320,
            maturity_days=50,
            max_leaves=12,
            aspect=1.0,
            width_peak=0.55,
            petiole=0.3,
            elevation_deg=(25, 55),
            curl=(0.5, -0.2),
            cupping=(0.2, 0.45),
            ruffle=0.08,
            ruffle_waves=3,
            lobes=0,
            lobe_depth=0.0,
            petiole_rgb=(0.66, 0.76, 0.62),
            blade_rgb=(0.34, 0.50, 0.42),
            tip_rgb=(0.30, 0.45, 0.42),
            heart_rgb=(0.48, 0.62, 0.48),
            margin_tint=0.25,
            tip=0.45,
        ),
        Species(
            name="dandelion",
            description="dandelion (weed): flat rosette of narrow leaves with backward-pointing teeth",
            max_diameter_mm=200,
            maturity_days=45,
            max_leaves=14,
            aspect=4.0,
            width_peak=0.75,
            petiole=0.08,
            elevation_deg=(6, 30),
            curl=(0.3, 0.1),
            cupping=(0.05, 0.15),
            ruffle=0.1,
            ruffle_waves=3,
            lobes=4,
            lobe_depth=0.6,
            petiole_rgb=(0.60, 0.55, 0.35),
            blade_rgb=(0.24, 0.44, 0.14),
            tip_rgb=(0.22, 0.40, 0.12),
            heart_rgb=(0.34, 0.55, 0.18),
            margin_tint=0.1,
            tip=1.0,
        ),
    )
}
