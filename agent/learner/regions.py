"""Goal regions: interest over an adaptively split goal space (``interest.mode = "regions"``),
after SAGG-RIAC (Baranes & Oudeyer 2013) and explauto's discretized progress.

The goals' points (G, D) start as one region; in a run they are the goals' codes in the
CAE's latent space, the space in which the agent itself states its goals (their positions
on the bed are ground truth that the agent is never given). Each attempt on a goal adds the
``interest.lp_rule``'s signal (agent.learner.lp_rules: the competence for ``competence`` and
``competence-abs``, the scaled PE for ``windowed``) to the region that holds the goal, in
time order. A region's interest is ``tanh(gain * p)``, ``p`` the rule's progress over the
region's last ``window`` signals (``competence-abs``: SAGG-RIAC's absolute competence
progress); a region without attempts has interest 0.

Split: when a region holds more than ``split_above`` attempts, it is cut in two along the
axis on which its goals' points spread widest, at the cut that maximises SAGG-RIAC's split
quality ``n_1 * n_2 * |I_1 - I_2|`` (each half's attempt count times the difference of the
halves' interests, computed as above on each half's own attempts). The candidate cuts are
the midpoints between neighbouring distinct coordinates of its goals on that axis, so each
half holds goals; of the cuts of highest quality (every cut, where all give 0), the one
nearest the median of the goals' coordinates is taken. A region whose goals all share one
point is never split.

The choice of a region and of a goal in it is the interest model's
(agent.learner.interest.InterestModel.choose_goal).
"""

from __future__ import annotations

import numpy as np

from agent.learner.lp_rules import Attempt, LPRule


class GoalRegions:
    """The regions of a set of goal points and their interests (see the module's docstring)."""

    def __init__(self, points: np.ndarray, rule: LPRule, window: int, split_above: int, gain: float) -> None:
        self.points = np.asarray(points, np.float64).reshape(len(points), -1)
        self.rule, self.window, self.split_above, self.gain = rule, window, split_above, gain
        self.region_of = np.zeros(len(self.points), np.int64)
        """Each goal's region."""
        self.interest = np.zeros(1)
        """Each region's interest."""
        self._history: list[tuple[int, float]] = []
        self._attempts: list[list[tuple[int, float]]] = [[]]  # per region: (goal, signal), oldest first

    @property
    def count(self) -> int:
        """How many regions there are."""
        return len(self.interest)

    def goals_in(self, region: int) -> np.ndarray:
        """The goals of ``region``."""
        return np.flatnonzero(self.region_of == region)

    def goal_interest(self) -> np.ndarray:
        """(G,) each goal's region's interest."""
        return self.interest[self.region_of]

    def attempts_in(self, region: int) -> int:
        """How many attempts ``region`` holds."""
        return len(self._attempts[region])

    def record(self, goal: int, attempt: Attempt) -> float:
        """Add ``attempt`` on ``goal`` to its region (splitting the region when it holds more than
        ``split_above`` attempts); returns the rule's signed change over the goal's region."""
        item = (goal, float(self.rule.signal(attempt)))
        self._history.append(item)
        region = int(self.region_of[goal])
        self._attempts[region].append(item)
        if len(self._attempts[region]) > self.split_above:
            self._split(region, attempt)
            region = int(self.region_of[goal])
        change, self.interest[region] = self._progress(self._attempts[region], attempt)
        return change

    def _progress(self, attempts: list[tuple[int, float]], attempt: Attempt) -> tuple[float, float]:
        """(signed change, interest) of a region's ``attempts``, oldest first."""
        return self._signal_progress(np.array([signal for _, signal in attempts[-self.window :]]), attempt)

    def _signal_progress(self, signals: np.ndarray, attempt: Attempt) -> tuple[float, float]:
        """(signed change, interest) of a region's attempts' ``signals``, oldest first."""
        if len(signals) == 0:
            return 0.0, 0.0
        change = float(self.rule.change(attempt, signals[-self.window :]))
        return change, float(np.tanh(self.gain * self.rule.progress(change)))

    def _split(self, region: int, attempt: Attempt) -> None:
        goals = self.goals_in(region)
        coordinates = self.points[goals]
        axis = int(np.argmax(coordinates.max(axis=0) - coordinates.min(axis=0)))
        values = np.unique(coordinates[:, axis])
        if len(values) < 2:
            return
        cuts = (values[1:] + values[:-1]) / 2
        attempts = self._attempts[region]
        attempt_coordinate = self.points[[goal for goal, _ in attempts], axis]
        signals = np.array([signal for _, signal in attempts])
        # Cuts between the same two attempted coordinates part the attempts alike: score each
        # partition once.
        attempted = np.unique(attempt_coordinate)
        partition = np.searchsorted(attempted, cuts)
        scores = {
            key: self._split_quality(
                signals, attempt_coordinate > attempted[key - 1] if key else None, attempt
            )
            for key in np.unique(partition)
        }
        quality = np.array([scores[key] for key in partition])
        tied = np.flatnonzero(quality == quality.max())
        cut = cuts[tied[np.argmin(np.abs(cuts[tied] - np.median(coordinates[:, axis])))]]
        new = self.count
        self.region_of[goals[coordinates[:, axis] > cut]] = new
        upper = attempt_coordinate > cut
        self._attempts[region] = [item for item, up in zip(attempts, upper, strict=True) if not up]
        self._attempts.append([item for item, up in zip(attempts, upper, strict=True) if up])
        self.interest = np.append(self.interest, 0.0)
        self.interest[region] = self._signal_progress(signals[~upper], attempt)[1]
        self.interest[new] = self._signal_progress(signals[upper], attempt)[1]

    def _split_quality(self, signals: np.ndarray, upper: np.ndarray | None, attempt: Attempt) -> float:
        """SAGG-RIAC's ``n_1 * n_2 * |I_1 - I_2|`` of the halves ``~upper`` and ``upper`` of
        the attempts' ``signals`` (None: every attempt in the upper half)."""
        if upper is None or upper.all() or not upper.any():
            return 0.0
        lower_interest, upper_interest = (
            self._signal_progress(signals[side], attempt)[1] for side in (~upper, upper)
        )
        return float((~upper).sum() * upper.sum() * abs(lower_interest - upper_interest))

    def state_dict(self) -> dict:
        goals, signals = (
            (np.array([g for g, _ in self._history], np.int64), np.array([s for _, s in self._history]))
            if self._history
            else (np.zeros(0, np.int64), np.zeros(0))
        )
        return {
            "region_of": self.region_of.copy(),
            "region_interest": self.interest.copy(),
            "region_history_goal": goals,
            "region_history_signal": signals,
        }

    def load_state_dict(self, state: dict) -> None:
        self.region_of = np.array(state["region_of"], np.int64)
        self.interest = np.array(state["region_interest"], np.float64)
        goals, signals = state["region_history_goal"], state["region_history_signal"]
        self._history = [(int(g), float(s)) for g, s in zip(goals, signals, strict=True)]
        self._attempts = [[] for _ in range(self.count)]
        for goal, signal in self._history:
            self._attempts[self.region_of[goal]].append((goal, signal))
