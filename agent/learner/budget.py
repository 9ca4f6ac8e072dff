"""What a run spends and when it stops: ``loop.budget`` counts iterations, camera samples or
fits, and evaluations fall at every ``loop.metrics_every`` units of it.

Arms that move further take more samples (and fits) per iteration; matching runs on samples
or fits instead of iterations compares them on the data they received.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from agent.learner.config import LearnerConfig
    from agent.learner.loop_state import Log, LoopState


class Budget:
    """The run's budget: ``loop.budget_amount`` samples or fits, or ``iterations`` iterations;
    ``iterations`` also caps a samples or fits budget."""

    def __init__(self, config: LearnerConfig) -> None:
        self.kind = config.loop.budget
        self.every = config.loop.metrics_every
        self.max_iterations = config.iterations
        self.total = config.iterations if self.kind == "iterations" else config.loop.budget_amount

    def spent(self, log: Log) -> int:
        """How much of the budget the log has used."""
        if self.kind == "samples":
            return log.total_samples
        if self.kind == "fits":
            return log.total_fits
        return len(log.goal)

    def finished(self, state: LoopState) -> bool:
        return state.iteration >= self.max_iterations or self.spent(state.log) >= self.total

    def evaluation_due(self, spent_before: int, state: LoopState) -> bool:
        """Whether the last iteration crossed a multiple of ``loop.metrics_every`` or ended the run."""
        spent = self.spent(state.log)
        return spent // self.every > spent_before // self.every or self.finished(state)
