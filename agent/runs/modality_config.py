"""The ``[modality]`` section: which camera images the agent learns from."""

from __future__ import annotations

from dataclasses import dataclass

from agent.runs.config_checks import check_choice

MODALITIES = ("gray", "depth", "gray+depth")


@dataclass(frozen=True)
class ModalityConfig:
    """The camera images the agent learns from (see agent.learner.modalities)."""

    use: str = "gray"
    """``gray`` (the paper); ``depth``: the depth camera, its metres mapped to 8 bits by
    ``agent.learner.modalities.depth_to_uint8``, with a CAE of its own trained and cached like
    the gray one (``[cae]``'s preset, epochs and batch size); ``gray+depth``: both, each with
    its CAE, forward and inverse model, and learning progress per (goal, modality): the
    interest model picks the pair of highest LP."""

    def __post_init__(self) -> None:
        check_choice("modality", "use", self.use, MODALITIES)

    @property
    def names(self) -> tuple[str, ...]:
        """The modalities in use, in order; the run's ``eval_*`` metrics follow the first."""
        return tuple(self.use.split("+"))

    @property
    def channels(self) -> tuple[str, ...]:
        """The simulator channels a run needs: gray always (it is shown and checked), and depth."""
        return ("gray", "depth") if "depth" in self.names else ("gray",)
