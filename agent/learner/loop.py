"""The learning loop of the paper, its twelve steps in order, in :func:`run_iterations`.

Units: positions on the simulator side are mm; the networks see normalised motor values
(:class:`agent.learner.motor.MotorSpace`, [0, 1] over the travel) and the CAE's latent codes.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np
import torch

from agent.learner.budget import Budget
from agent.learner.codes import SampleCodes, code_columns
from agent.learner.config import LearnerConfig
from agent.learner.evaluation import evaluate
from agent.learner.interest import InterestModel, choose_goal_and_modality
from agent.learner.loop_state import LoopState
from agent.learner.memory import EpisodicMemory, FitBatcher
from agent.learner.part_table import enabled_parts
from agent.learner.parts import CodesOf, Step
from agent.learner.schedule import goal_schedule
from agent.learner.simulator import Samples, Simulator
from agent.learner.targets import Targets
from agent.networks.cae import CAE, IMAGE_SIZE, LATENT_SIZE
from agent.networks.fit_paths import model_pair

RNG_STREAMS = ("setup", "interest", "command", "memory")

PE_REFERENCES: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "observation": lambda goal_code, codes: codes[-1],  # the image seen at the target (paper)
    "goal": lambda goal_code, codes: goal_code,  # the goal's code (authors' code)
}
"""``loop.pe``: what the forward model's prediction is compared with, from (goal code, codes)."""


def new_state(config: LearnerConfig) -> LoopState:
    """Fresh models, interest, memory and generators, all derived from ``config.seed`` (and
    ``loop.retest``, which redraws all but the setup stream); the parts are added once the
    run's inputs are ready (agent.learner.part_table.build_parts)."""
    seeds = np.random.SeedSequence(config.seed).spawn(len(RNG_STREAMS) + 2)
    if config.loop.retest:  # the setup stream (goals, test set) stays the seed's
        seeds = [seeds[0], *np.random.SeedSequence([config.seed, config.loop.retest]).spawn(len(seeds))[1:]]
    rngs = {name: np.random.default_rng(seed) for name, seed in zip(RNG_STREAMS, seeds, strict=False)}
    torch.manual_seed(int(seeds[-2].generate_state(1)[0]))
    mem = config.memory
    names = config.modality.names
    pairs = [model_pair(config.models) for _ in names]
    code_size = LATENT_SIZE * len(names)
    keeps_images = any(part.keeps_images for part in enabled_parts(config))
    images = (IMAGE_SIZE, IMAGE_SIZE) if keeps_images else None  # kept for a part to re-encode
    memory = EpisodicMemory(
        mem.mem_size * mem.batch, mem.p_em, mem.replacement, code_size, images, not mem.train_while_filling
    )
    return LoopState(
        pairs=pairs,
        interest=InterestModel(config.goals.total * len(names), config.interest),
        memory=memory,
        batcher=FitBatcher(config.memory.batch, config.memory.update, code_size, images),
        rngs=rngs,
        shuffle=torch.Generator().manual_seed(int(seeds[-1].generate_state(1)[0])),
    )


def check_finite(predicted_motor: np.ndarray, state: LoopState, config: LearnerConfig) -> None:
    """Stop a run whose models diverged, naming every learning rate in play (the models', and
    those of parts that train during the run)."""
    if np.isfinite(predicted_motor).all():
        return
    rates = {"models.lr": config.models.lr}
    for part in state.parts:
        rates |= part.learning_rates(config)
    lower = " or ".join(f"{key} (now {value:g})" for key, value in rates.items())
    raise ValueError(
        f"the models diverged by iteration {state.iteration} (the inverse model's command is "
        f"{predicted_motor.tolist()}); lower {lower} and start again in a new -o folder (this "
        "run's checkpoint holds the diverged models)"
    )


class IterationObserver(Protocol):
    """Something that follows the loop: progress and checkpoints, a rerun recording."""

    def on_iteration(
        self, state: LoopState, samples: Samples, predicted_code: np.ndarray, codes: np.ndarray
    ) -> None:
        """After iteration ``state.iteration - 1``, its log written: its camera samples, the
        forward model's prediction for its command and the codes of its samples."""
        ...


def run_iterations(
    state: LoopState,
    config: LearnerConfig,
    sim: Simulator,
    cae: CAE,
    targets: Targets,
    observers: Sequence[IterationObserver] = (),
) -> None:
    """Run the loop from ``state.iteration`` until the budget is spent (``loop.budget``),
    telling each observer, in order, after every iteration."""
    interest, memory, batcher, log = state.interest, state.memory, state.batcher, state.log
    pairs, parts = state.pairs, state.parts
    codes_of: CodesOf = SampleCodes(sim, cae)
    for part in parts:
        codes_of = part.encoder(codes_of, sim, cae)
    pe_reference = PE_REFERENCES[config.loop.pe]
    budget = Budget(config)
    goals = config.goals
    schedule = goal_schedule(goals.schedule, goals.blocks, config.iterations, targets.goal_motor)
    if state.iteration == 0 and not log.eval_iteration:
        evaluate(state, targets)
    while not budget.finished(state):
        spent_before = budget.spent(log)
        # 1. (set-up) the goals are encoded images; PE and LP start at 0 in the interest model.
        # 2. The interest model picks a goal (and modality): by LP, or a random one (among the
        # current block's goals under a blocked goals.schedule).
        if schedule is None:
            goal, modality, choice = choose_goal_and_modality(interest, state.rngs["interest"], len(pairs))
        else:
            goal, modality, choice = schedule.choose(
                interest, state.rngs["interest"], len(pairs), state.iteration
            )
        forward, inverse = pairs[modality].forward, pairs[modality].inverse
        columns = code_columns(modality)
        # 3. The inverse model maps the goal's code to a command; noise or a random command
        # (always random while the models wait for memory to fill, if they do).
        goal_codes = state.goal_codes(targets)
        goal_code = torch.from_numpy(goal_codes[goal : goal + 1, columns]).float()
        predicted_motor = inverse.predict(goal_code)[0].double().numpy()
        check_finite(predicted_motor, state, config)
        command, command_random = interest.command(predicted_motor, state.rngs["command"], not memory.ready)
        if schedule is not None:
            command = schedule.keep_command(command, command_random, state.iteration)
        # 4. The forward model predicts the code at the command actually sent.
        predicted_code = forward.predict(torch.from_numpy(command[None]).float())[0].numpy()
        # 5. The camera moves; every sample along the path is an observation.
        started = time.perf_counter()
        samples = sim.move_to(*targets.motor.to_mm(command), clip=True)
        # 6. The images are grabbed and encoded.
        encoded = time.perf_counter()
        codes = codes_of(samples)
        log.seconds["render"] += encoded - started
        log.seconds["encode"] += time.perf_counter() - encoded
        # 7. PE against the image seen at the target (or, as the authors did, the goal's code).
        pe = float(np.linalg.norm(predicted_code - pe_reference(goal_codes[goal], codes)[columns]))
        # 8. The goal's learning progress is updated with PE (and what was seen against the goal).
        lp_change = interest.observe(
            goal * len(pairs) + modality, pe, command_random, codes[-1, columns], goal_codes[goal, columns]
        )
        step = Step(state.iteration, goal, modality, samples, codes)
        for part in parts:
            part.on_samples(step)
        # 9-10. A fit of both models (of every modality) per batch of new samples, on the batch
        # plus all of memory;
        # 11. then the batch goes to the episodic memory.
        fitted = time.perf_counter()
        fits, part_seconds = 0, dict.fromkeys((p.fit_seconds_key for p in parts if p.fit_seconds_key), 0.0)
        gray = samples.gray if batcher.keeps_images else None
        for new_motor, new_codes, new_gray in batcher.push(
            targets.motor.to_motor(samples.positions_mm), codes, gray
        ):
            if memory.ready:
                memory_motor, memory_codes = memory.contents()
                motor = torch.from_numpy(np.concatenate([new_motor, memory_motor]))
                code = torch.from_numpy(np.concatenate([new_codes, memory_codes]))
                for m, pair in enumerate(pairs):
                    pair.fit(motor, code[:, code_columns(m)], state.shuffle)
                for part in parts:
                    part_started = time.perf_counter()
                    part.after_fit()
                    if part.fit_seconds_key:
                        part_seconds[part.fit_seconds_key] += time.perf_counter() - part_started
                fits += 1
            memory.add(new_motor, new_codes, state.rngs["memory"], new_gray)
        log.seconds["fit"] += time.perf_counter() - fitted - sum(part_seconds.values())
        for key, seconds in part_seconds.items():
            log.seconds[key] = log.seconds.get(key, 0.0) + seconds
        # 12. Record, and repeat until the last iteration.
        log.goal.append(goal)
        log.goal_random.append(choice.random)
        log.goal_fallback.append(choice.fallback)
        log.command.append(command)
        log.command_random.append(command_random)
        log.pe.append(pe)
        log.lp_change.append(lp_change)
        log.lp.append(interest.lp.copy())
        log.fits.append(fits)
        log.total_fits += fits
        log.total_samples += len(samples.positions_mm)
        log.sample_iteration.append(np.full(len(samples.positions_mm), state.iteration))
        log.sample_position_mm.append(np.asarray(samples.positions_mm, np.float64))
        state.iteration += 1
        for part in parts:
            part.after_iteration(state)
        if budget.evaluation_due(spent_before, state):
            evaluate(state, targets)
        for observer in observers:
            observer.on_iteration(state, samples, predicted_code, codes)
