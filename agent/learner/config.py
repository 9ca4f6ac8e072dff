"""The learner's config sections: goals, interest model, memory, loop, modalities; and
:class:`LearnerConfig`, what the loop reads of a run's configuration."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from agent.config_checks import check_choice as _check_choice
from agent.config_checks import check_range as _check_range
from agent.learner.goal_choice import GOAL_CHOICES
from agent.learner.goals import GOAL_SCHEDULES, GOAL_STRATEGIES
from agent.learner.growth_config import GrowthConfig
from agent.learner.lp_rules import LP_RULES
from agent.networks.config import CAEConfig, ModelsConfig


@dataclass(frozen=True)
class GoalsConfig:
    """The goal images."""

    strategy: str = "dataset"
    """``dataset`` (random images, the paper), ``kmeans`` or ``som`` over the latent codes, or
    ``som-online``: a self-organising map trained during the run on the codes of every camera
    sample, its nodes the goals (starting from ``dataset`` goals)."""
    count: int = 9
    """Number of goals (a square for ``som`` and ``som-online``)."""
    som_rate: float = 0.02
    """``som-online``: the map's learning rate at the start; it falls linearly to a tenth."""
    som_radius: float = 1.0
    """``som-online``: the neighbourhood's width in grid cells at the start; it falls to 0.5."""
    unreachable: int = 0
    """Extra goals that no command can reach: images of another bed (a random layout of
    ``unreachable_bed_seed``) taken at reachable positions, so the camera gets there but never
    sees them (setup.npz ``goal_class`` 2). Their goal error is reported apart."""
    unreachable_bed_seed: int = 1
    """The seed of the other bed's random layout (lettuce_mj.beds.layout_generators)."""
    unreachable_kind: str = "other-bed"
    """What the ``unreachable`` goals are: ``other-bed`` (images of another bed, above: views
    of this bed may come close to them, so competence can still rise) or ``noise`` (images of
    uniformly random pixels, from the run's seed: no view comes closer to one than another)."""
    schedule: str = "free"
    """Which goals may be chosen when (agent.learner.schedule): ``free`` (every goal, always:
    the paper); ``blocked``: the goals, by x position, in ``blocks`` blocks practised one after
    the other, each for an equal share of the iterations (forgetting must show there);
    ``blocked-region``: the same, and the commands kept in the current block's strip of the
    workspace, so an earlier strip is never sampled again."""
    blocks: int = 3
    """``blocked`` schedules: how many blocks (and phases); the paper's 9 goals in 3 blocks
    practise goals 1-3, then 4-6, then 7-9."""

    @property
    def total(self) -> int:
        """Every goal: ``count`` of the bed and the ``unreachable`` ones."""
        return self.count + self.unreachable

    def __post_init__(self) -> None:
        _check_choice("goals", "strategy", self.strategy, GOAL_STRATEGIES)
        # Learning progress needs each goal chosen many times; more goals than this (the default
        # bed's image set holds 2601) leave each a few choices in even a long run.
        most = 1024
        try:
            _check_range("goals", "count", self.count, 1, most)
        except ValueError as error:
            raise ValueError(
                f"{error}: a few goals, each chosen often, e.g. the paper's 9, or hundreds with "
                "interest.mode = 'regions'"
            ) from None
        _check_range("goals", "som_rate", self.som_rate, 1e-9, 1.0)
        _check_range("goals", "som_radius", self.som_radius, 0.1)
        _check_range("goals", "unreachable", self.unreachable, 0)
        if self.total > most:
            raise ValueError(
                f"goals.unreachable = {self.unreachable}: {self.count} goals and {self.unreachable} "
                f"unreachable ones are more than {most} goals; give at most {most - self.count} (a few, "
                "e.g. 3, show whether learning progress avoids them)"
            )
        _check_range("goals", "unreachable_bed_seed", self.unreachable_bed_seed, 0)
        _check_choice("goals", "unreachable_kind", self.unreachable_kind, ("other-bed", "noise"))
        if self.unreachable and self.strategy == "som-online":
            raise ValueError(
                "goals.unreachable adds fixed goals of another bed; goals.strategy = 'som-online' moves "
                "every goal: use goals.strategy = 'dataset', 'kmeans' or 'som'"
            )
        self._check_schedule()
        side = round(self.count**0.5)
        if self.strategy in ("som", "som-online") and side * side != self.count:
            raise ValueError(
                f"goals.count = {self.count}: goals.strategy = {self.strategy!r} arranges the goals "
                "on a square grid; use a square number (4, 9, 16)"
            )

    def _check_schedule(self) -> None:
        _check_choice("goals", "schedule", self.schedule, GOAL_SCHEDULES)
        if self.schedule == "free":
            return
        if not isinstance(self.blocks, int) or not 2 <= self.blocks <= self.count:
            raise ValueError(
                f"goals.blocks = {self.blocks!r}: goals.schedule = {self.schedule!r} needs between 2 "
                f"blocks and one per goal (goals.count = {self.count}), e.g. 3 for the paper's 9 goals"
            )
        if self.unreachable:
            raise ValueError(
                f"goals.unreachable = {self.unreachable} with goals.schedule = {self.schedule!r}: the "
                "blocks split the goals of the bed; set goals.unreachable = 0 or goals.schedule = 'free'"
            )
        if self.strategy == "som-online":
            raise ValueError(
                f"goals.strategy = 'som-online' moves the goals that goals.schedule = {self.schedule!r} "
                "blocks by position: use goals.strategy = 'dataset', 'kmeans' or 'som'"
            )


INTEREST_MODES = ("lp", "random-goal", "babbling", "oracle", "regions")


@dataclass(frozen=True)
class InterestConfig:
    """Learning progress and the choice of goal and command."""

    lp_rule: str = "paper"
    """The progress ``p`` in LP = tanh(gain * p) (agent.learner.lp_rules): ``paper``:
    ``|PE_g(t) - PE_g(t-1)|``; ``windowed``: ``max(0, -slope)`` of the least-squares line
    through PE / code scale over the goal's last ``lp_window`` attempts (the authors' 2020
    successor work, explauto); ``competence``: competence progress, ``max(0, mean of the
    newer half - mean of the older half)`` of the last ``lp_window`` competences ``-||code
    seen at the target - goal code|| / code scale``; ``competence-abs``: the absolute change of
    that mean (SAGG-RIAC). The window rules give 0 below 2 attempts; the code scale is the RMS
    norm of the goal codes."""
    lp_window: int = 10
    """``windowed`` and ``competence``: the attempts per goal the rule reads (at least 2)."""
    gain: float = 1.0
    """LP = tanh(gain * p), ``p`` the progress of ``lp_rule`` (paper: |PE_g(t) - PE_g(t-1)|);
    paper 1, authors' code 2."""
    decay: float = 1.0
    """All LPs are multiplied by this at every update; paper 1 (none), authors' code 0.9."""
    floor: float = 0.0
    """LPs below this are set to 0; paper 0, authors' code 0.01."""
    choice: str = "argmax"
    """How ``lp`` mode picks a goal from the LPs (agent.learner.goal_choice):
    ``argmax`` (the paper), ``proportional`` (probability LP_g / sum LP) or ``softmax``
    (probability proportional to exp(LP_g / ``temperature``))."""
    temperature: float = 0.1
    """``softmax`` choice: the temperature, in LP units (LP is in [0, 1))."""
    p_random_goal: float = 0.15
    """Probability of a uniformly random goal instead of the one ``choice`` picks."""
    p_random_command: float = 0.30
    """Probability of a uniformly random motor command instead of the inverse model's."""
    noise_sigma: float = 0.02
    """Std of the Gaussian noise added to the inverse model's command (normalised units)."""
    mode: str = "lp"
    """``lp``: goals chosen by learning progress (the paper); the baselines ``random-goal``
    (a uniformly random goal every iteration, LP ignored) and ``babbling`` (every command
    uniformly random: motor babbling); ``oracle``: a uniformly random goal among the learnable
    ones only (setup.npz ``goal_class`` 0), the upper bound of goal choice; ``regions``:
    interest per region of the goal space, regions split as attempts accumulate (SAGG-RIAC,
    agent.learner.regions), a region picked by ``choice`` over the regions' interests (SAGG-RIAC:
    ``proportional``), then one of its goals uniformly."""
    region_split: int = 50
    """``regions`` mode: a region that holds more attempts than this splits in two (SAGG-RIAC's
    most attempts per region); its interest reads its last ``lp_window`` attempts."""
    lp_on_random_command: bool = True
    """Update the goal's LP also when a random command replaced the inverse model's (paper);
    the authors' code skipped those updates."""

    def __post_init__(self) -> None:
        _check_choice("interest", "mode", self.mode, INTEREST_MODES)
        _check_choice("interest", "lp_rule", self.lp_rule, tuple(LP_RULES))
        _check_choice("interest", "choice", self.choice, tuple(GOAL_CHOICES))
        _check_range("interest", "temperature", self.temperature, 1e-6)
        _check_range("interest", "lp_window", self.lp_window, 2)
        _check_range("interest", "gain", self.gain, 0.0)
        _check_range("interest", "decay", self.decay, 0.0, 1.0)
        _check_range("interest", "floor", self.floor, 0.0, 1.0)
        _check_range("interest", "p_random_goal", self.p_random_goal, 0.0, 1.0)
        _check_range("interest", "p_random_command", self.p_random_command, 0.0, 1.0)
        _check_range("interest", "noise_sigma", self.noise_sigma, 0.0)
        _check_range("interest", "region_split", self.region_split, 2)
        if self.mode == "regions":
            self._check_regions()

    def _check_regions(self) -> None:
        if not LP_RULES[self.lp_rule].reads_window:
            raise ValueError(
                f"interest.mode = 'regions' pools each region's attempts in a window; interest.lp_rule = "
                f"{self.lp_rule!r} reads only a goal's last two PEs: set interest.lp_rule = "
                "'competence-abs' (SAGG-RIAC), 'competence' or 'windowed'"
            )
        if self.decay != 1.0 or self.floor != 0.0:
            raise ValueError(
                f"interest.decay = {self.decay:g} and interest.floor = {self.floor:g} act on per-goal LPs; "
                "interest.mode = 'regions' recomputes each region's interest from its window: leave "
                "interest.decay = 1 and interest.floor = 0"
            )


@dataclass(frozen=True)
class MemoryConfig:
    """The episodic memory and the batching of fits."""

    mem_size: int = 20
    """Memory capacity in batches of ``batch`` samples (paper: 0, 10, 20)."""
    p_em: float = 0.1
    """Probability that a new sample replaces each memory element once full (paper: 0.1, 0.01)."""
    batch: int = 16
    """New samples per fit."""
    update: str = "paper"
    """``paper``: a fit per ``batch`` new samples; ``sliding``: the authors' sliding window of
    the last ``batch`` samples, a fit (and a memory offer of all of them) per observation."""
    replacement: str = "paper"
    """Once full, ``paper``: each new sample replaces every element with probability ``p_em``;
    ``one-slot`` (the authors' code): with probability ``p_em`` it replaces one random element."""
    train_while_filling: bool = True
    """Fit and follow the inverse model while memory fills (paper); the authors' code made
    no fits and only random commands until memory was full."""

    def __post_init__(self) -> None:
        _check_range("memory", "mem_size", self.mem_size, 0)
        _check_range("memory", "p_em", self.p_em, 0.0, 1.0)
        _check_range("memory", "batch", self.batch, 1)
        _check_choice("memory", "update", self.update, ("paper", "sliding"))
        _check_choice("memory", "replacement", self.replacement, ("paper", "one-slot"))


BUDGETS = ("iterations", "samples", "fits")
"""``loop.budget``: what a run's length counts (agent.learner.budget.Budget)."""


@dataclass(frozen=True)
class LoopConfig:
    """The learning loop's options and bookkeeping."""

    budget: str = "iterations"
    """What the run spends and stops on (agent.learner.budget): ``iterations`` (``iterations``
    of them, the paper), ``samples`` (camera samples) or ``fits`` (fits of the models): the last
    two compare explorers on the data they received; ``iterations`` then only caps the run."""
    budget_amount: int = 0
    """``samples`` and ``fits`` budgets: how many; unused for ``iterations``."""
    pe: str = "observation"
    """``observation``: PE = |fwd(P) - code of the image seen| (paper); ``goal``: |fwd(P) - goal code|
    (authors' code)."""
    metrics_every: int = 50
    """Test-set evaluations every this many units of ``budget`` (iterations, samples or fits)."""
    checkpoint_every: int = 500
    """Iterations between checkpoints (resume restarts from the last one)."""
    threads: int = 1
    """Torch CPU threads (fixed so that results are reproducible; 1 is fastest for these nets)."""
    retest: int = 0
    """Above 0: the same run's learning drawn again, for its test-retest spread. The goals,
    the test set and the CAE stay those of ``seed``; the models' initial weights, the fits'
    shuffles and the interest, command and memory draws come from (``seed``, ``retest``)."""

    def __post_init__(self) -> None:
        _check_choice("loop", "budget", self.budget, BUDGETS)
        if self.budget != "iterations":
            _check_range("loop", "budget_amount", self.budget_amount, 1)
        _check_choice("loop", "pe", self.pe, ("observation", "goal"))
        _check_range("loop", "metrics_every", self.metrics_every, 1)
        _check_range("loop", "checkpoint_every", self.checkpoint_every, 1)
        _check_range("loop", "threads", self.threads, 1)
        _check_range("loop", "retest", self.retest, 0)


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
        _check_choice("modality", "use", self.use, MODALITIES)

    @property
    def names(self) -> tuple[str, ...]:
        """The modalities in use, in order; the run's ``eval_*`` metrics follow the first."""
        return tuple(self.use.split("+"))

    @property
    def channels(self) -> tuple[str, ...]:
        """The simulator channels a run needs: gray always (it is shown and checked), and depth."""
        return ("gray", "depth") if "depth" in self.names else ("gray",)


class LearnerConfig(Protocol):
    """The sections of a run's configuration that the loop and its parts read
    (:class:`agent.runs.config.RunConfig` is one)."""

    @property
    def seed(self) -> int: ...
    @property
    def iterations(self) -> int: ...
    @property
    def goals(self) -> GoalsConfig: ...
    @property
    def interest(self) -> InterestConfig: ...
    @property
    def models(self) -> ModelsConfig: ...
    @property
    def memory(self) -> MemoryConfig: ...
    @property
    def loop(self) -> LoopConfig: ...
    @property
    def cae(self) -> CAEConfig: ...
    @property
    def modality(self) -> ModalityConfig: ...
    @property
    def growth(self) -> GrowthConfig: ...
