"""Run directories: start, checkpoint, resume and summarise a curiosity run.

A run directory holds::

    config.toml      the resolved config (``lettuce-agent run --config`` reads it back)
    setup.npz        goal indices, images, codes and positions; test positions and codes
    inputs.json      the digests of the CAE checkpoint and image set (resume refuses others)
    metrics.npz      columnar metrics (see :meth:`agent.learner.loop_state.Log.arrays`), at each checkpoint
    checkpoint.pt    models, optimisers, memory, interest, RNG states, log (atomic, periodic)
    summary.json     written when the run finishes
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import torch
from tqdm import tqdm

from agent.checkpoint import (
    atomic_write,
    exclusive_lock,
    load_checkpoint,
    save_json,
    save_npz,
    save_torch,
)
from agent.learner.budget import Budget
from agent.learner.codes import code_columns
from agent.learner.early_late import early_late
from agent.learner.goals import GOAL_DISTRACTED, GOAL_LEARNABLE, GOAL_UNREACHABLE, choose_goals
from agent.learner.interest_diagnostics import interest_diagnostics
from agent.learner.loop import IterationObserver, new_state, run_iterations
from agent.learner.loop_state import OLD_LOG_NAMES, Log, LoopState
from agent.learner.lp_rules import rms_code_norm
from agent.learner.memory import duplicate_share
from agent.learner.motor import MotorSpace
from agent.learner.online_cae import cae_from_state, random_cae
from agent.learner.part_table import build_parts
from agent.learner.parts import PartInputs
from agent.learner.retention import block_forgetting, forgetting, goal_density
from agent.learner.schedule import GoalSchedule, goal_schedule, schedule_setup
from agent.learner.simulator import Simulator
from agent.learner.targets import Targets
from agent.networks.cae import CAE, IMAGE_SIZE
from agent.networks.cae_train import held_out_of
from agent.runs import run_files
from agent.runs.config import RunConfig, load_config, to_dict, to_toml
from agent.runs.config_diff import config_differences
from agent.runs.data import ImageSet
from agent.runs.image_counts import check_goal_count, check_image_counts, check_test_size
from agent.runs.input_digests import check_inputs, record_inputs
from agent.runs.modality_inputs import modality_codes, modality_setup
from agent.runs.provenance import provenance
from agent.runs.run_inputs import cae_preset, contaminated, wholly_inside
from agent.runs.shipped_inputs import LocalInputs, RunInputs
from agent.runs.test_images import (
    grid_spacing,
    noise_goal_images,
    test_positions,
    unreachable_goal_positions,
)


class Recorder(Protocol):
    """Opens a live recording of the run in ``out_dir`` as it goes: an observer of the loop
    (agent.recording.run_recorder, bound to its sink, is one)."""

    def __call__(
        self, out_dir: Path, sim: Simulator, cae: CAE
    ) -> AbstractContextManager[IterationObserver]: ...


@runtime_checkable
class StatefulSimulator(Protocol):
    """A simulator with a state of its own beyond its position (the streams a world's
    distractors are drawn from): the checkpoint holds it, so a resume draws on as before."""

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


CHECKPOINT_FORMAT = "lettuce-agent-run"
LOCAL_INPUTS = LocalInputs()


def _is_run_file(name: str) -> bool:
    """A run's own file, its recording, or a temporary file of an atomic write."""
    return name in run_files.ALL or name.endswith((".rrd", ".tmp"))


def make_targets(
    config: RunConfig,
    images: ImageSet,
    cae: CAE,
    rng: np.random.Generator,
    motor: MotorSpace,
    more_caes: Sequence[CAE] = (),
    test_images: ImageSet | None = None,
    unreachable_goals: ImageSet | None = None,
    distracted: np.ndarray | None = None,
    inside: np.ndarray | None = None,
) -> tuple[Targets, dict]:
    """Goals and test set as motor values in ``motor``, both inside its reachable workspace,
    and the arrays to save. The test set is ``test_images`` (off the grid: ``data.test_from =
    "off-grid"``), else drawn from the image set disjoint from the goals; goals are drawn
    from the rest, then ``unreachable_goals`` (gray only: images of another bed) after them.
    ``more_caes``: those of the modalities after the first (the codes are those of every
    modality, side by side). ``distracted``: (N,) whether each image's view meets the world's
    distractor, and ``inside``: whether it lies wholly inside a noise screen, which
    ``world.goals_inside`` needs (its goals inside are class 1 by construction)."""
    caes = [cae, *more_caes]
    per_modality = modality_codes(config.modality.names, caes, images)
    codes = np.concatenate(per_modality, axis=1)
    reachable = np.flatnonzero(motor.reaches(images.positions_mm))
    source = config.data.test_source(config.simulator)
    if test_images is None:
        if source == "off-grid":
            raise ValueError("data.test_from = 'off-grid': give the rendered test images (test_images)")
        pool = reachable if source == "all" else np.intersect1d(reachable, held_out_of(cae, len(images)))
        check_test_size(config, len(pool), motor)
        test = pool[rng.choice(len(pool), config.data.test_size, replace=False)]
        test_per_modality = [modality[test] for modality in per_modality]
        test_positions = images.positions_mm[test]
    else:
        test = np.full(len(test_images), -1)
        test_per_modality = modality_codes(config.modality.names, caes, test_images)
        test_positions = test_images.positions_mm
    rest = np.setdiff1d(reachable, test)
    check_goal_count(config, len(rest))
    goals = _draw_goals(config, codes, rest, distracted, inside, rng)
    goal_codes, goal_positions, goal_gray = codes[goals], images.positions_mm[goals], images.gray[goals]
    goal_class = np.zeros(len(goals), np.int64)
    if config.world.goals_inside >= 0:
        assert inside is not None  # _draw_goals refuses it missing
        goal_class[inside[goals]] = GOAL_DISTRACTED
    if unreachable_goals is not None:
        goal_codes = np.concatenate([goal_codes, cae.encode(unreachable_goals.gray)])
        goal_positions = np.concatenate([goal_positions, unreachable_goals.positions_mm])
        goal_gray = np.concatenate([goal_gray, unreachable_goals.gray])
        goal_class = np.concatenate([goal_class, np.full(len(unreachable_goals), GOAL_UNREACHABLE)])
        goals = np.concatenate([goals, np.full(len(unreachable_goals), -1)])
    targets = Targets(
        goal_codes=goal_codes,
        goal_motor=motor.to_motor(goal_positions),
        test_codes=np.concatenate(test_per_modality, axis=1),
        test_motor=motor.to_motor(test_positions),
        motor=motor,
    )
    saved = {
        "goal_index": goals,
        "goal_position_mm": goal_positions,
        "goal_gray": goal_gray,
        "goal_code": goal_codes[:, code_columns(0)],
        "goal_class": goal_class,
        "test_index": test,
        "test_position_mm": test_positions,
        "test_code": test_per_modality[0],
        "test_learnable": np.ones(len(test), bool),
        "test_from": np.array(source),
        "workspace_mm": np.array([motor.low_mm, motor.high_mm]),
    }
    return targets, saved | modality_setup(config.modality, images, per_modality, test_per_modality, goals)


def _draw_goals(
    config: RunConfig,
    codes: np.ndarray,
    rest: np.ndarray,
    distracted: np.ndarray | None,
    inside: np.ndarray | None,
    rng: np.random.Generator,
) -> np.ndarray:
    """The goals' indices among the images ``rest``: ``world.goals_inside`` of them whose whole
    view lies inside a noise screen and the others whose view misses the distractor (none
    sees part of it), or (-1) as goals.strategy draws."""
    wanted_inside = config.world.goals_inside
    if wanted_inside < 0:
        return rest[choose_goals(codes[rest], config.goals.count, config.goals.strategy, rng)]
    if distracted is None or inside is None:
        raise ValueError(
            f"world.goals_inside = {wanted_inside}: give which images see the distractor (distracted) "
            "and which lie wholly inside it (inside)"
        )
    pools = {
        "lies wholly inside": (rest[inside[rest]], wanted_inside),
        "misses": (rest[~distracted[rest]], config.goals.count - wanted_inside),
    }
    for where, (pool, wanted) in pools.items():
        if len(pool) < wanted:
            raise ValueError(
                f"world.goals_inside = {wanted_inside}: the reachable image set has {len(pool)} images "
                f"whose view {where} the distractor besides the test set; {wanted} are needed (change "
                "world.goals_inside or world.dose, or use a finer data.grid_spacing_mm)"
            )
    return np.sort(
        np.concatenate(
            [pool[rng.choice(len(pool), wanted, replace=False)] for pool, wanted in pools.values()]
        )
    )


def configure_torch(config: RunConfig) -> None:
    """Fixed thread count and deterministic kernels: same seed, same numbers."""
    torch.set_num_threads(config.loop.threads)
    torch.use_deterministic_algorithms(True)


def start_run(
    config: RunConfig,
    out_dir: Path,
    progress: bool = True,
    recorder: Recorder | None = None,
    inputs: RunInputs = LOCAL_INPUTS,
) -> dict:
    """A new run in ``out_dir`` (which must not hold a run yet); returns the summary.

    ``recorder`` (optional) records the run as it goes (see agent.recording.run_recorder);
    ``inputs``: where the simulator, image set and CAEs come from (another node's, shipped here).
    """
    out_dir = Path(out_dir)
    with exclusive_lock(out_dir, "run directory"):
        return _start_run(config, out_dir, progress, recorder, inputs)


def _start_run(
    config: RunConfig, out_dir: Path, progress: bool, recorder: Recorder | None, inputs: RunInputs
) -> dict:
    foreign = (
        sorted(p.name for p in out_dir.iterdir() if not _is_run_file(p.name)) if out_dir.is_dir() else []
    )
    if foreign:
        raise FileExistsError(
            f"{out_dir} holds files that are not a run's ({', '.join(foreign[:5])}); "
            "give an empty or new folder as -o"
        )
    if (out_dir / run_files.CONFIG).exists():
        raise FileExistsError(
            f"{out_dir} already holds a run; continue it with `lettuce-agent resume {out_dir}` "
            "or choose another -o"
        )
    configure_torch(config)
    sim = inputs.simulator(config, progress)
    try:
        cae, state, targets, saved, origin = _prepare(config, sim, progress, inputs)
        save_npz(out_dir / run_files.SETUP, saved)
        record_inputs(out_dir, origin)
        atomic_write(out_dir / run_files.CONFIG, lambda file: file.write(to_toml(config).encode()))
        return _continue(config, out_dir, sim, cae, targets, state, origin, progress, recorder)
    finally:
        sim.close()


def resume_run(
    out_dir: Path, progress: bool = True, recorder: Recorder | None = None, inputs: RunInputs = LOCAL_INPUTS
) -> dict:
    """Continue the run in ``out_dir`` from its last checkpoint (or from the start)."""
    out_dir = Path(out_dir)
    with exclusive_lock(out_dir, "run directory"):
        return _resume_run(out_dir, progress, recorder, inputs)


def load_run_checkpoint(path: Path) -> dict:
    """A run's checkpoint.pt; the log's class is also accepted under its module paths of
    earlier releases (:data:`OLD_LOG_NAMES`)."""
    allowed = (Log, *((Log, name) for name in OLD_LOG_NAMES))
    return load_checkpoint(path, CHECKPOINT_FORMAT, "`lettuce-agent run` (start the run again)", allowed)


def online_cae_of(run_dir: Path) -> CAE:
    """The CAE of a ``cae.online`` run as its last checkpoint holds it."""
    state = load_run_checkpoint(Path(run_dir) / run_files.CHECKPOINT)["state"]
    return cae_from_state(state["online_cae"])


def _resume_run(out_dir: Path, progress: bool, recorder: Recorder | None, inputs: RunInputs) -> dict:
    if not (out_dir / run_files.CONFIG).exists():
        raise FileNotFoundError(
            f"{out_dir} holds no run (no config.toml); start one with `lettuce-agent run`"
        )
    if (out_dir / run_files.SUMMARY).exists():
        raise ValueError(
            f"the run in {out_dir} has finished already (summary.json exists); nothing to resume"
        )
    for temporary in out_dir.glob(".*.tmp"):  # half-written by a killed run; nobody else writes here
        temporary.unlink()
    config = load_config(out_dir / run_files.CONFIG)
    checkpoint = out_dir / run_files.CHECKPOINT
    saved = None
    if checkpoint.exists():
        saved = load_run_checkpoint(checkpoint)
        _check_same_config(saved.get("config"), config, out_dir)
    configure_torch(config)
    sim = inputs.simulator(config, progress)
    try:
        cae, state, targets, _, origin = _prepare(config, sim, progress, inputs)
        check_inputs(out_dir, config, origin)
        if saved is not None:
            _restore(state, saved, checkpoint)
            sim.render_at(*saved["position_mm"])  # put the camera back where the run left it
            if isinstance(sim, StatefulSimulator) and saved.get("simulator") is not None:
                sim.load_state_dict(saved["simulator"])  # after that render: the draws go on as before
        return _continue(config, out_dir, sim, cae, targets, state, origin, progress, recorder)
    finally:
        sim.close()


def _restore(state: LoopState, saved: dict, checkpoint: Path) -> None:
    """Load a checkpoint's loop state, or say plainly that the file does not hold one."""
    try:
        state.load_state_dict(saved["state"])
        np.asarray(saved["position_mm"], dtype=float).reshape(2)
    except (KeyError, TypeError, ValueError, IndexError, RuntimeError, MemoryError) as error:
        raise ValueError(
            f"{checkpoint} does not hold a whole run state ({type(error).__name__}: {error}); "
            "it is damaged: delete it and resume to start the run again from iteration 0"
        ) from error


def _check_same_config(saved: dict | None, config: RunConfig, out_dir: Path) -> None:
    """Refuse to resume when config.toml is not the config the checkpoint was written with."""
    if saved is None:
        raise ValueError(
            f"{out_dir}/checkpoint.pt records no config (written by an older version); "
            f"start the run again with `lettuce-agent run`"
        )
    differing = [
        f"{key} (checkpoint {before!r}, config.toml {now!r})"
        for key, before, now in config_differences(saved, config)
    ]
    if differing:
        raise ValueError(
            f"{out_dir}/config.toml differs from the config its checkpoint was written with: "
            f"{'; '.join(differing)}. Restore config.toml, or start a new run with `lettuce-agent run`"
        )


def _prepare(
    config: RunConfig, sim: Simulator, progress: bool, inputs: RunInputs
) -> tuple[CAE, LoopState, Targets, dict, dict]:
    """The CAE, a fresh loop state, the goals and test set (and the arrays to save), and the
    provenance of the inputs: the same for a start and a resume."""
    if tuple(sim.gray_shape) != (IMAGE_SIZE, IMAGE_SIZE):
        raise ValueError(
            f"the simulator's gray images are {'x'.join(map(str, sim.gray_shape))}; the CAE takes "
            f"{IMAGE_SIZE}x{IMAGE_SIZE}: replay a store scanned with "
            f"`lettuce-mj scan run --gray-size {IMAGE_SIZE}`"
        )
    images = inputs.images(config, sim, progress)
    motor = MotorSpace(*sim.workspace_mm)
    check_image_counts(config, images.positions_mm, motor)
    sim.render_at(0.0, 0.0)  # home: rendering the image set on first use moved the camera
    if config.cae.start == "random":  # gray only (checked in the config)
        cae, more_caes = random_cae(cae_preset(config), config.seed), []
    else:
        cae, *more_caes = inputs.caes(config, images, progress)
    state = new_state(config)
    test_images = None
    if config.data.test_source(config.simulator) == "off-grid":
        positions = test_positions(
            config, sim.workspace_mm, grid_spacing(images.positions_mm), state.rngs["setup"]
        )
        test_images = inputs.test_images(config, positions)
    unreachable = None
    if config.goals.unreachable:
        positions = unreachable_goal_positions(config, sim.workspace_mm, grid_spacing(images.positions_mm))
        unreachable = (
            noise_goal_images(config, positions, IMAGE_SIZE)
            if config.goals.unreachable_kind == "noise"
            else inputs.other_bed_images(config, positions)
        )
    distracted, inside = None, None
    if config.world.goals_inside >= 0:
        distracted = contaminated(config, images.positions_mm)
        inside = wholly_inside(config, images.positions_mm)
    targets, saved = make_targets(
        config,
        images,
        cae,
        state.rngs["setup"],
        motor,
        more_caes,
        test_images,
        unreachable,
        distracted,
        inside,
    )
    if config.world.active:  # what the distractor's view spoils no model can learn
        if config.world.goals_inside < 0:  # the first sweeps' labels: the view meets it
            seen = contaminated(config, saved["goal_position_mm"]) & (saved["goal_class"] == GOAL_LEARNABLE)
            saved["goal_class"][seen] = GOAL_DISTRACTED
        saved["test_learnable"] = ~contaminated(config, saved["test_position_mm"])
    goals = config.goals
    schedule = goal_schedule(goals.schedule, goals.blocks, config.iterations, targets.goal_motor)
    saved |= schedule_setup(schedule, len(targets.goal_motor))
    state.interest.code_scale = rms_code_norm(targets.goal_codes, len(config.modality.names))
    state.interest.goal_class = np.repeat(saved["goal_class"], len(config.modality.names))
    if config.interest.mode == "regions":  # one modality (the config checks it): its codes span the goals
        state.interest.set_goal_points(targets.goal_codes)
    if config.interest.mode == "oracle" and not (saved["goal_class"] == GOAL_LEARNABLE).any():
        raise ValueError(
            "interest.mode = 'oracle' draws among the learnable goals, and this run has none: "
            "lower world.goals_inside or the distractor's world.dose, or choose another mode"
        )
    test_gray = images.gray[saved["test_index"]] if test_images is None else test_images.gray
    part_inputs = PartInputs(cae, [cae, *more_caes], targets, saved["goal_gray"], test_gray, state.pairs)
    state.parts = build_parts(config, part_inputs)
    return cae, state, targets, saved, provenance(cae.checkpoint_path, images.gray, images.positions_mm)


def retention_summary(
    log: Log, targets: Targets, goal_class: np.ndarray, schedule: GoalSchedule | None
) -> dict:
    """The summary's ``forgetting`` of every goal, ``block_forgetting`` under a blocked goal
    schedule (else None) and ``goal_density`` around the learnable ones
    (agent.learner.retention), in mm of the workspace."""
    motor = targets.motor
    errors = np.linalg.norm(np.array(log.eval_goal_prediction) - targets.goal_motor, axis=2) * motor.span_mm
    goals_mm = motor.to_mm(targets.goal_motor)[goal_class == GOAL_LEARNABLE]
    commands_mm = motor.to_mm(np.array(log.command).reshape(-1, 2))
    eval_iteration = np.array(log.eval_iteration)
    return {
        "forgetting": forgetting(errors, eval_iteration, np.array(log.goal, np.int64)),
        "block_forgetting": None
        if schedule is None
        else block_forgetting(
            errors, eval_iteration, schedule.goal_block(len(errors[0])), schedule.phase_ends
        ),
        "goal_density": goal_density(commands_mm, goals_mm, motor.low_mm, motor.high_mm)
        if len(goals_mm)
        else None,
    }


def early_late_summary(log: Log, iterations: int) -> dict:
    """Each model's test MSE over the run's first and last 1000 iterations (a fifth of a
    shorter run: agent.learner.early_late, whose ``iterations`` says which), under ``early_late``."""
    eval_iteration = np.array(log.eval_iteration)
    return {
        "early_late": {
            f"{model}_mse": early_late(np.array(values), eval_iteration, iterations)
            for model, values in (("forward", log.eval_forward_mse), ("inverse", log.eval_inverse_mse))
        }
    }


def save_checkpoint(out_dir: Path, config: RunConfig, state: LoopState, sim: Simulator) -> None:
    save_npz(out_dir / run_files.METRICS, state.arrays())
    save_torch(
        out_dir / run_files.CHECKPOINT,
        {
            "format": CHECKPOINT_FORMAT,
            "config": to_dict(config),
            "state": state.state_dict(),
            "position_mm": sim.position().tolist(),
            "simulator": sim.state_dict() if isinstance(sim, StatefulSimulator) else None,
        },
    )


class _Checkpoints:
    """The loop's observer that advances the progress bar and checkpoints the run when due."""

    def __init__(self, out_dir: Path, config: RunConfig, sim: Simulator, bar: tqdm, budget: Budget) -> None:
        self.out_dir, self.config, self.sim, self.bar, self.budget = out_dir, config, sim, bar, budget

    def on_iteration(self, state: LoopState, *_: object) -> None:
        self.bar.update(min(self.budget.spent(state.log), self.budget.total) - self.bar.n)
        config = self.config
        if state.iteration % config.loop.checkpoint_every == 0 or self.budget.finished(state):
            save_checkpoint(self.out_dir, config, state, self.sim)
            self.bar.set_postfix(
                fwd=f"{state.log.eval_forward_mse[-1]:.3g}",
                inv=f"{state.log.eval_inverse_mse[-1]:.3g}",
                mem=state.memory.size,
            )


def _continue(
    config: RunConfig,
    out_dir: Path,
    sim: Simulator,
    cae: CAE,
    targets: Targets,
    state: LoopState,
    origin: dict,
    progress: bool,
    recorder: Recorder | None = None,
) -> dict:
    started = time.perf_counter()
    first = state.iteration
    budget = Budget(config)
    unit = {"iterations": "it", "samples": "sample", "fits": "fit"}[budget.kind]
    bar = tqdm(
        total=budget.total,
        initial=min(budget.spent(state.log), budget.total),
        unit=unit,
        desc="curiosity",
        disable=not progress,
    )
    checkpoints = _Checkpoints(out_dir, config, sim, bar, budget)
    with nullcontext() if recorder is None else recorder(out_dir, sim, cae) as live:
        observers = [checkpoints] if live is None else [live, checkpoints]
        run_iterations(state, config, sim, cae, targets, observers)
    bar.close()
    seconds = time.perf_counter() - started
    log = state.log
    schedule = goal_schedule(
        config.goals.schedule, config.goals.blocks, config.iterations, targets.goal_motor
    )
    summary = {
        "iterations": state.iteration,
        "samples": int(sum(len(s) for s in log.sample_iteration)),
        "fits": int(sum(log.fits)),
        "budget": {"kind": budget.kind, "amount": budget.total, "spent": budget.spent(log)},
        "forward_mse": {"first": log.eval_forward_mse[0], "last": log.eval_forward_mse[-1]},
        "inverse_mse": {"first": log.eval_inverse_mse[0], "last": log.eval_inverse_mse[-1]},
        "forward_mean_predictor_mse": targets.forward_baseline,
        "inverse_mean_predictor_mse": targets.inverse_baseline,
        "forward_r2": {"first": log.eval_forward_r2[0], "last": log.eval_forward_r2[-1]},
        "inverse_r2": {"first": log.eval_inverse_r2[0], "last": log.eval_inverse_r2[-1]},
        "goal_error_mm": (
            np.linalg.norm(log.eval_goal_prediction[-1] - targets.goal_motor, axis=1) * targets.motor.span_mm
        ).tolist(),
        "mean_goal_error_mm": log.eval_goal_error_mm[-1],
        "memory_fill": state.memory.size,
        "random_goal_share": float(np.mean(log.goal_random)),
        "interest_diagnostics": interest_diagnostics(
            state.arrays(), state.interest.goal_class[:: len(config.modality.names)]
        ),
        "interest_regions": state.interest.regions.count if state.interest.regions is not None else None,
        **retention_summary(log, targets, state.interest.goal_class[:: len(config.modality.names)], schedule),
        **early_late_summary(log, state.iteration),
        "memory_duplicate_share": duplicate_share(log.eval_memory_distinct[-1], log.eval_memory_fill[-1]),
        "random_command_share": float(np.mean(log.command_random)),
        "sampling_this_session": sim.sampling_report(),
        "fit_path_this_session": state.pairs[0].describe(),
        "seconds_this_session": seconds,
        "iterations_per_s_this_session": (state.iteration - first) / seconds if seconds else None,
        "seconds_by_part_all_sessions": log.seconds,
        "provenance": origin,
    }
    save_json(out_dir / run_files.SUMMARY, summary)
    return summary
