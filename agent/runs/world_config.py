"""The ``[world]`` section: a distractor the run adds to its bed, a part that no model can learn.

The distractor covers a square of ``dose`` times the reachable workspace's area around
(``center_x_mm``, ``center_y_mm``) (and, ``mirrored``, a second one mirrored through the
workspace's centre) and is redrawn before every camera sample: a noisy TV's tiles, a noise
screen (a noisy TV over bare soil), wind in the plants standing there, or a flickering light
(lettuce_mj's layouts, docs/layouts.md). agent.runs.run_inputs adds it to the run's bed,
refusing a square that leaves the bed, and says which camera positions see it
(``contaminated``) and whose whole view lies inside a noise screen (``wholly_inside``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agent.config_checks import check_choice, check_range
from agent.learner.growth_config import REACHABLE_MM

DISTRACTORS = ("none", "noisy-tv", "noise-screen", "wind", "flicker")
SCREEN = "noise-screen"  # the one distractor that redraws every pixel of a view inside it
MAX_CENTER_MM = 100_000.0  # the largest bed a layout may have
MAX_VARIANTS = 64  # a scan's limit (lettuce_mj.datasets.scan.MAX_VARIANTS)
MIN_SIDE_MM = 10.0  # about two pixels of the default camera's 64-pixel view (331 mm wide)


@dataclass(frozen=True)
class WorldConfig:
    """A distractor in the run's bed (none by default: the paper's bed)."""

    distractor: str = "none"
    """``none``, ``noisy-tv`` (tiles whose colours are redrawn every sample; the plants there
    stand through them), ``noise-screen`` (the same tiles over bare soil: the plants whose
    canopy meets the square are taken out, so every pixel of a view wholly inside it is
    redrawn every sample), ``wind`` (the plants in the square shift and turn a little every
    sample) or ``flicker`` (a light over the square whose intensity is drawn every sample)."""
    dose: float = 0.1
    """The square's area as a fraction of the reachable workspace's, in (0, 1]."""
    center_x_mm: float = 375.0
    """The square's centre on x, mm (it must stay on the bed)."""
    center_y_mm: float = 375.0
    """The square's centre on y, mm."""
    variants: int = 8
    """Replay: renders (K) of each recorded position whose view meets the distractor; a
    sample there gets one of the K, drawn from a stream seeded by the run's seed."""
    mirrored: bool = False
    """A second square, the first mirrored through the workspace's centre: views wholly inside
    either are alike (noise), so no model can tell which square such a view came from."""
    goals_inside: int = -1
    """``noise-screen`` only: how many of the ``goals.count`` goals are drawn among the images
    whose whole view lies inside a screen (setup.npz ``goal_class`` 1, unlearnable by
    construction), the others among those whose view misses every square (no goal sees part
    of one), so every seed has the same k/G; -1: goals fall as the seed's uniform draw does,
    and a goal whose view meets the distractor is class 1 (the first sweeps' labels)."""

    def __post_init__(self) -> None:
        check_choice("world", "distractor", self.distractor, DISTRACTORS)
        if not (math.isfinite(self.dose) and 0 < self.dose <= 1):
            raise ValueError(
                f"world.dose = {self.dose!r} is out of range; it must be in (0, 1], the fraction of "
                "the workspace's area the distractor covers"
            )
        if self.side_mm < MIN_SIDE_MM:
            least = (MIN_SIDE_MM / (REACHABLE_MM[1] - REACHABLE_MM[0])) ** 2
            raise ValueError(
                f"world.dose = {self.dose!r} gives the distractor a square of side of {self.side_mm:.2g} mm, "
                f"less than {MIN_SIDE_MM:g} mm (two pixels of the camera's 64x64 view of the bed): no "
                f"image would show it; give world.dose >= {least:.2g}"
            )
        check_range("world", "center_x_mm", self.center_x_mm, -MAX_CENTER_MM, MAX_CENTER_MM)
        check_range("world", "center_y_mm", self.center_y_mm, -MAX_CENTER_MM, MAX_CENTER_MM)
        check_range("world", "variants", self.variants, 1, MAX_VARIANTS)
        check_range("world", "goals_inside", self.goals_inside, -1)

    @property
    def active(self) -> bool:
        return self.distractor != "none"

    @property
    def side_mm(self) -> float:
        """The side of the distractor's square on the reachable workspace, mm."""
        low, high = REACHABLE_MM
        return math.sqrt(self.dose) * (high - low)

    def regions_mm(self, workspace_mm: tuple[float, float]) -> list[tuple[float, float, float, float]]:
        """The squares (x0, y0, x1, y1) in mm: the first and, ``mirrored``, its mirror image
        through the centre of the workspace spanning ``workspace_mm`` on x and y."""
        low, high = workspace_mm
        half = math.sqrt(self.dose) * (high - low) / 2
        centres = [(self.center_x_mm, self.center_y_mm)]
        if self.mirrored:
            centres.append((low + high - self.center_x_mm, low + high - self.center_y_mm))
        return [(cx - half, cy - half, cx + half, cy + half) for cx, cy in centres]

    def key(self) -> str:
        """A short name for cache files: empty without a distractor."""
        if not self.active:
            return ""
        mirrored = "-mirrored" if self.mirrored else ""
        return f"-{self.distractor}-dose{self.dose:g}-at{self.center_x_mm:g}x{self.center_y_mm:g}{mirrored}"
