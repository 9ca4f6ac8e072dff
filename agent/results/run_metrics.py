"""One number per run for a pre-registered analysis (agent.runs.analysis_plan.METRICS),
computed from a run's compact record (agent.runs.archive.load_record).

Runs that predate goal classes and learnable test images count every goal as learnable
(``goal_class`` 0) and every test image as learnable.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from agent.learner.early_late import early_late
from agent.learner.goals import GOAL_GROWN, GOAL_LEARNABLE
from agent.learner.memory import duplicate_share
from agent.learner.metrics import mean_predictor_mse, r_squared
from agent.learner.motor import MotorSpace
from agent.learner.retention import block_forgetting, forgetting, goal_density
from agent.results.recovery import recovery_times, recovery_times_beyond_noise

Record = dict[str, np.ndarray]
LAST_SHARE = 0.2
FAILURE_MM = 50.0  # a goal missed by more than this is a failure (about 10 pixels of a 64-pixel view)


def goal_classes(record: Record) -> np.ndarray:
    """(G,) each goal's class: 0 learnable, 1 in a distractor region, 2 unreachable, 3 changed by growth."""
    return record.get("goal_class", np.zeros(len(record["goal_position_mm"]), np.int64))


def test_learnable(record: Record) -> np.ndarray:
    """(T,) which test images show something the models can learn."""
    return record.get("test_learnable", np.ones(len(record["test_position_mm"]), bool))


def last_evaluations(count: int) -> slice:
    """The last 20 % of ``count`` evaluations (at least one)."""
    return slice(count - max(1, math.ceil(LAST_SHARE * count)), count)


def goal_errors_mm(record: Record) -> np.ndarray:
    """(E, G) distance of each goal's predicted position to the goal's, at every evaluation."""
    predicted = MotorSpace.of_setup(record).to_mm(record["eval_goal_prediction"])
    return np.linalg.norm(predicted - record["goal_position_mm"], axis=2)


def off_learnable_goal_share(record: Record) -> float:
    """The share of the run's goal choices that fell on goals of class != 0."""
    return float(np.mean(goal_classes(record)[record["it_goal"]] != GOAL_LEARNABLE))


def late_off_learnable_goal_share(record: Record) -> float:
    """:func:`off_learnable_goal_share` over the second half of the run's iterations, where
    learning progress has had the first half to tell the goals apart."""
    goals = record["it_goal"]
    return float(np.mean(goal_classes(record)[goals[len(goals) // 2 :]] != GOAL_LEARNABLE))


def random_goal_share(record: Record) -> float:
    """What a uniformly random goal gives for :func:`off_learnable_goal_share`: k / G."""
    return float(np.mean(goal_classes(record) != GOAL_LEARNABLE))


def bed_changed(record: Record) -> bool:
    """Whether the run's bed changed (``[growth]``)."""
    return "growth_iteration" in record and len(record["growth_iteration"]) > 0


def changed_goals(record: Record) -> np.ndarray | None:
    """(G,) which goals a change of the bed altered (any change); None for a bed that never changed."""
    if not bed_changed(record):
        return None
    return np.asarray(np.asarray(record["growth_goal_changed"], bool).any(axis=0))


def changed_goal_share(record: Record) -> float | None:
    """The share of goal choices, from the bed's first change on, that fell on goals a change
    altered (:func:`changed_goals`); None for a bed that never changed."""
    changed = changed_goals(record)
    if changed is None:
        return None
    return float(np.mean(changed[record["it_goal"][int(record["growth_iteration"][0]) :]]))


def goal_kinds(record: Record) -> np.ndarray:
    """(G,) :func:`goal_classes` with the learnable goals a change of the bed altered marked
    as changed by growth (3), for figures; the planned metrics read :func:`goal_classes`."""
    kinds = goal_classes(record).copy()
    changed = changed_goals(record)
    if changed is not None:
        kinds[changed & (kinds == GOAL_LEARNABLE)] = GOAL_GROWN
    return kinds


def random_changed_goal_share(record: Record) -> float | None:
    """What a uniformly random goal gives for :func:`changed_goal_share`: the changed goals' share."""
    changed = changed_goals(record)
    return None if changed is None else float(np.mean(changed))


def learnable_goal_error_mm(record: Record) -> float | None:
    """Mean goal error on the learnable goals over the last 20 % of evaluations."""
    errors = learnable_goal_errors_mm(record)
    return None if errors is None else float(errors.mean())


def final_goal_errors_mm(record: Record) -> np.ndarray:
    """(G,) each goal's error, averaged over the last 20 % of evaluations."""
    errors = goal_errors_mm(record)
    return np.asarray(errors[last_evaluations(len(errors))].mean(axis=0))


def learnable_goal_errors_mm(record: Record) -> np.ndarray | None:
    """(learnable G,) :func:`final_goal_errors_mm` of the learnable goals; None without any."""
    learnable = goal_classes(record) == GOAL_LEARNABLE
    return final_goal_errors_mm(record)[learnable] if learnable.any() else None


def learnable_goal_error_median_mm(record: Record) -> float | None:
    """The median over learnable goals of :func:`learnable_goal_errors_mm`: a few goals the
    run never reaches move the mean, not this."""
    errors = learnable_goal_errors_mm(record)
    return None if errors is None else float(np.median(errors))


def learnable_goal_failure_share(record: Record) -> float | None:
    """The share of learnable goals whose :func:`learnable_goal_errors_mm` exceeds
    :data:`FAILURE_MM`."""
    errors = learnable_goal_errors_mm(record)
    return None if errors is None else float(np.mean(errors > FAILURE_MM))


R2_REFERENCES = ("learnable", "all")
"""What :func:`learnable_r2_curve` divides by: the mean predictor of the learnable test images,
or of every test image of the run."""


def learnable_r2_curve(record: Record, model: str, reference: str = "learnable") -> np.ndarray | None:
    """(E,) R² on the learnable test images at every evaluation: 1 - their MSE over a baseline,
    the ``reference`` images' MSE around their own mean (their total variance).

    ``learnable``: the learnable images themselves; which images are learnable depends on the
    world's distractor, so this baseline differs per world and seed (metrics
    ``learnable_*_r2``). ``all``: every test image of the run, one baseline per seed for every
    arm (metrics ``learnable_*_common_r2``; the logged ``eval_*_r2``'s): the inverse model's for
    every world too, the test positions being drawn from the seed alone; the forward model's in
    each world's own codes. Under ``all`` the mean predictor does not score 0: it scores 1 -
    (the learnable images' MSE around the whole set's mean) / baseline.

    From ``eval_<model>_sq_error``; runs without it give the logged whole-set R² when every
    test image is learnable. None where that cannot be known: some images unlearnable without
    per-image errors, or, for ``learnable``, an online CAE's moving forward codes with some
    images unlearnable (its logged whole-set baseline serves ``all``)."""
    if reference not in R2_REFERENCES:
        raise ValueError(f"reference = {reference!r}; choose one of {', '.join(R2_REFERENCES)}")
    learnable = test_learnable(record)
    per_image = record.get(f"eval_{model}_sq_error")
    if per_image is not None:
        mse = per_image[:, learnable].mean(axis=1)
    elif learnable.all():
        mse = record[f"eval_{model}_mse"]
    else:
        return None
    reference_images = learnable if reference == "learnable" else np.ones(len(learnable), bool)
    baseline: float | np.ndarray
    if model == "inverse":
        motor = MotorSpace.of_setup(record).to_motor(record["test_position_mm"][reference_images])
        baseline = mean_predictor_mse(motor)
    elif "eval_forward_mean_predictor_mse" in record:  # an online CAE: the codes change
        if not reference_images.all():
            return None
        baseline = record["eval_forward_mean_predictor_mse"]
    else:
        baseline = mean_predictor_mse(record["test_code"][reference_images])
    return np.asarray(r_squared(mse, baseline))


def learnable_r2(record: Record, model: str, reference: str = "learnable") -> float | None:
    """:func:`learnable_r2_curve` over the last 20 % of evaluations."""
    curve = learnable_r2_curve(record, model, reference)
    return None if curve is None else float(np.mean(curve[last_evaluations(len(curve))]))


def learnable_r2_early_late(record: Record, model: str, span: str) -> float | None:
    """:func:`learnable_r2_curve`'s mean over the run's first (``span`` "early") or last
    ("late") 1000 iterations, a fifth of a shorter run (agent.learner.early_late); None where
    the curve or the span has no value."""
    curve = learnable_r2_curve(record, model)
    if curve is None:
        return None
    return early_late(curve, record["eval_iteration"], len(record["it_goal"]))[span]


def travel_mm(record: Record) -> float | None:
    """Mean distance between consecutive commands (the first move's start is not logged)."""
    commands = record["it_command"]
    if len(commands) < 2:
        return None
    return float(
        np.linalg.norm(np.diff(commands, axis=0), axis=1).mean() * MotorSpace.of_setup(record).span_mm
    )


def same_goal_share(record: Record) -> float | None:
    """The share of iterations that chose the goal of the iteration before."""
    goals = record["it_goal"]
    return float(np.mean(goals[1:] == goals[:-1])) if len(goals) > 1 else None


def recovery_iterations(record: Record) -> float | None:
    """Mean iterations the changed goals' error took to come back after each change of the bed
    (agent.results.recovery.recovery_times); None for runs without growth, or where a change
    was never recovered from."""
    if not bed_changed(record):
        return None
    times = recovery_times(record, record)
    return None if None in times else float(np.mean(times))


def forgetting_mm(record: Record) -> float | None:
    """The mean change of a goal's error from the first evaluation after it was last chosen,
    at least 100 iterations later (agent.learner.retention.forgetting); None without such pairs."""
    return forgetting(goal_errors_mm(record), record["eval_iteration"], record["it_goal"])["mean_change"]


def goal_density_windows(record: Record) -> list[float | None] | None:
    """The commands' concentration within 50 mm of the learnable goals against a uniform
    command's, in each fifth of the run (agent.learner.retention.goal_density)."""
    learnable = goal_classes(record) == GOAL_LEARNABLE
    if not learnable.any() or len(record["it_command"]) == 0:
        return None
    motor = MotorSpace.of_setup(record)
    density = goal_density(
        motor.to_mm(record["it_command"]), record["goal_position_mm"][learnable], motor.low_mm, motor.high_mm
    )
    return density["by_window"]


def goal_density_late(record: Record) -> float | None:
    """:func:`goal_density_windows` over the run's last fifth."""
    windows = goal_density_windows(record)
    return None if windows is None else windows[-1]


def block_forgetting_summary(record: Record) -> dict | None:
    """Under a blocked goal schedule, each block's goal error (mm) at the end of its phase and
    of the run (agent.learner.retention.block_forgetting); None for a free schedule."""
    if "goal_block" not in record:
        return None
    return block_forgetting(
        goal_errors_mm(record), record["eval_iteration"], record["goal_block"], record["block_phase_end"]
    )


def block_forgetting_mm(record: Record) -> float | None:
    """:func:`block_forgetting_summary`'s mean rise of a block's goal error from the end of its
    phase to the end of the run, over every block but the last; None for a free schedule."""
    summary = block_forgetting_summary(record)
    return None if summary is None else summary["mean_rise"]


def _last_memory(record: Record, key: str) -> float | None:
    """The last evaluation's ``eval_memory_<key>``; None for runs that did not log it (-1 or NaN)."""
    values = record.get(f"eval_memory_{key}")
    if values is None or not len(values) or not np.isfinite(values[-1]) or values[-1] < 0:
        return None
    return float(values[-1])


def memory_duplicate_share(record: Record) -> float | None:
    """The share of the memory's samples at the last evaluation that repeat another's position
    (agent.learner.memory.duplicate_share); None for an empty memory or a run that did not log it."""
    distinct = _last_memory(record, "distinct")
    return None if distinct is None else duplicate_share(int(distinct), int(record["eval_memory_fill"][-1]))


def memory_code_variance(record: Record) -> float | None:
    """The total variance of the memory's codes at the last evaluation; None for an empty
    memory or a run that did not log it."""
    fill = record.get("eval_memory_fill")
    return None if fill is None or not len(fill) or fill[-1] == 0 else _last_memory(record, "code_variance")


def recovery_beyond_noise_iterations(record: Record) -> float | None:
    """Mean iterations the changed goals' error took to come back into its noise band, over the
    changes after which it rose beyond it (agent.results.recovery.recovery_beyond_noise); None
    for runs without growth, where no change raised it, or where one was never recovered from."""
    if not bed_changed(record):
        return None
    risen = [iterations for rose, iterations in recovery_times_beyond_noise(record, record) if rose]
    return None if not risen or None in risen else float(np.mean(risen))


@dataclass(frozen=True)
class RunMetric:
    """How to compute one metric of a run, and which way is better."""

    compute: Callable[[Record], float | None]
    higher_is_better: bool
    unit: str


RUN_METRICS = {
    "off_learnable_goal_share": RunMetric(off_learnable_goal_share, False, "share"),
    "late_off_learnable_goal_share": RunMetric(late_off_learnable_goal_share, False, "share"),
    "learnable_goal_error_mm": RunMetric(learnable_goal_error_mm, False, "mm"),
    "learnable_goal_error_median_mm": RunMetric(learnable_goal_error_median_mm, False, "mm"),
    "learnable_goal_failure_share": RunMetric(learnable_goal_failure_share, False, "share"),
    "learnable_forward_r2": RunMetric(lambda record: learnable_r2(record, "forward"), True, "R²"),
    "learnable_inverse_r2": RunMetric(lambda record: learnable_r2(record, "inverse"), True, "R²"),
    "learnable_forward_common_r2": RunMetric(
        lambda record: learnable_r2(record, "forward", "all"), True, "R²"
    ),
    "learnable_inverse_common_r2": RunMetric(
        lambda record: learnable_r2(record, "inverse", "all"), True, "R²"
    ),
    "travel_mm": RunMetric(travel_mm, False, "mm"),
    "same_goal_share": RunMetric(same_goal_share, False, "share"),
    "recovery_iterations": RunMetric(recovery_iterations, False, "iterations"),
    "recovery_beyond_noise_iterations": RunMetric(recovery_beyond_noise_iterations, False, "iterations"),
    "changed_goal_share": RunMetric(changed_goal_share, True, "share"),
    "forgetting_mm": RunMetric(forgetting_mm, False, "mm"),
    "goal_density_late": RunMetric(goal_density_late, True, "ratio"),
    "block_forgetting_mm": RunMetric(block_forgetting_mm, False, "mm"),
    **{
        f"{span}_{model}_r2": RunMetric(partial(learnable_r2_early_late, model=model, span=span), True, "R²")
        for model in ("forward", "inverse")
        for span in ("early", "late")
    },
    "memory_duplicate_share": RunMetric(memory_duplicate_share, False, "share"),
    "memory_code_variance": RunMetric(memory_code_variance, True, "latent units²"),
}
