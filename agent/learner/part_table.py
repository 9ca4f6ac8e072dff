"""The loop's parts by name (agent.learner.parts), in the order the loop calls them.

Order matters where hooks chain: an online CAE's goal codes come before self-organising
goals, which replace them; a growing bed comes last, its encoder wrapping every other's.
"""

from __future__ import annotations

from agent.learner.config import LearnerConfig
from agent.learner.growth import Growth
from agent.learner.modalities import Modalities
from agent.learner.moving_goals import OnlineGoals
from agent.learner.online_cae import OnlineCAE
from agent.learner.parts import LoopPart, PartInputs

PARTS: dict[str, type[LoopPart]] = {
    OnlineCAE.key: OnlineCAE,
    OnlineGoals.key: OnlineGoals,
    Modalities.key: Modalities,
    Growth.key: Growth,
}


def enabled_parts(config: LearnerConfig) -> list[type[LoopPart]]:
    """The parts ``config`` asks for, in table order."""
    return [part for part in PARTS.values() if part.enabled(config)]


def build_parts(config: LearnerConfig, inputs: PartInputs) -> list[LoopPart]:
    return [part.build(config, inputs) for part in enabled_parts(config)]
