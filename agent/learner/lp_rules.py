"""Learning-progress rules (``interest.lp_rule``): how one goal's attempts become its progress.

The interest model (agent.learner.interest) keeps, per goal, the PE of its previous attempt
and a window of its last ``interest.lp_window`` values of each rule's signal; a rule reads
them after each attempt and returns the goal's signed change ``d`` (positive: the goal got
easier). Its progress is ``p = |d|`` for the absolute rules and ``p = max(0, d)`` for the
others; the model then writes ``LP = tanh(gain * p)`` (and applies ``decay`` and ``floor``)
whatever the rule.

``paper``
    ``d = PE_g(t-1) - PE_g(t)`` (``PE_g`` starts at 0), absolute: ``p = |PE_g(t) -
    PE_g(t-1)|``, the paper's rule; its window is not read.
``windowed``
    ``d = -s``, ``s`` the least-squares slope of ``PE / code_scale`` against the attempt index
    over the goal's last ``W`` attempts (the current one included): PE falling is progress,
    PE rising or flat is none. With fewer than 2 attempts ``d = 0``. The rule of the
    authors' 2020 successor work and of explauto's interest models.
``competence``
    Competence ``c = -||code seen at the target - goal code|| / code_scale``; over the
    goal's last ``n = min(attempts, W)`` competences, oldest first, ``d = mean(newer half) -
    mean(older half)``, the halves the first and the last ``n // 2`` (the middle one left
    out when ``n`` is odd), and ``p = max(0, d)``. With fewer than 2 attempts ``d = 0``. A
    goal that cannot be reached (competence flat, however low) gets no progress, one the
    models are learning to reach gets ``p > 0``.
``competence-abs``
    The same ``d``, absolute (``p = |d|``): a fall in competence draws interest too, as in
    SAGG-RIAC and explauto.

``code_scale`` is the RMS norm of the goal codes (:func:`rms_code_norm`), so that ``gain``
means the same for any CAE.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Attempt:
    """One attempt at a goal, as the rules read it."""

    pe_drop: float
    """The goal's previous PE minus this one (the previous PE is 0 before its first attempt)."""
    scaled_pe: float
    """``PE / code_scale``."""
    competence: float
    """``-||code seen at the target - goal code|| / code_scale``."""


@dataclass(frozen=True)
class LPRule:
    """A rule: the signal its window keeps, its signed change, and how the change is progress."""

    signal: Callable[[Attempt], float]
    """The value of an attempt kept in the goal's window."""
    change: Callable[[Attempt, np.ndarray], float]
    """The signed change from the attempt and the goal's window (its valid values, oldest
    first, this attempt's last): positive when the goal got easier."""
    absolute: bool
    """Progress is ``|change|`` (else ``max(0, change)``)."""
    reads_window: bool = True
    """The change comes from the window alone (the attempt itself is not read)."""

    def progress(self, change: float) -> float:
        return abs(change) if self.absolute else max(0.0, change)


def window_slope(values: np.ndarray) -> float:
    """Least-squares slope of ``values`` against their index; 0 for fewer than 2 values."""
    if len(values) < 2:
        return 0.0
    index = np.arange(len(values)) - (len(values) - 1) / 2
    return float(index @ (values - values.mean()) / (index @ index))


def half_change(values: np.ndarray) -> float:
    """Mean of the newer ``n // 2`` values minus mean of the older ``n // 2``; 0 for ``n < 2``."""
    half = len(values) // 2
    if half == 0:
        return 0.0
    return float(values[len(values) - half :].mean() - values[:half].mean())


LP_RULES: dict[str, LPRule] = {
    "paper": LPRule(
        signal=lambda a: a.scaled_pe, change=lambda a, window: a.pe_drop, absolute=True, reads_window=False
    ),
    "windowed": LPRule(
        signal=lambda a: a.scaled_pe, change=lambda a, window: -window_slope(window), absolute=False
    ),
    "competence": LPRule(
        signal=lambda a: a.competence, change=lambda a, window: half_change(window), absolute=False
    ),
    "competence-abs": LPRule(
        signal=lambda a: a.competence, change=lambda a, window: half_change(window), absolute=True
    ),
}
"""``interest.lp_rule``: the rules by name (see the module's docstring)."""


def rms_code_norm(goal_codes: np.ndarray, modalities: int = 1) -> float:
    """The RMS norm of the goals' codes, one code per (goal, modality) (the codes of
    modalities side by side, as agent.learner.modalities stacks them); 1 if all are zero."""
    codes = np.asarray(goal_codes, np.float64).reshape(len(goal_codes) * modalities, -1)
    norm = float(np.sqrt(np.mean(np.sum(codes**2, axis=1))))
    return norm if norm > 0 else 1.0
