"""The CAE trained during a run (``cae.online``), and how the codes stay consistent with it.

The encoder learns from a buffer of the most recent camera images: after every fit of the
forward and inverse models it takes ``cae.online_steps`` Adam steps on minibatches drawn
uniformly from the buffer. Codes go stale when the encoder changes, so:

- new samples are always encoded by the current encoder (a replay's table of codes is not used);
- the episodic memory and the fit batcher keep each sample's image, and every
  ``cae.online_reencode_every`` iterations their codes and the goal codes are re-encoded;
- each evaluation encodes the test images with the current encoder, so R² is always against
  the mean predictor of the codes the models are trained on now.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from agent.learner.codes import SampleCodes
from agent.learner.config import LearnerConfig
from agent.learner.memory import EpisodicMemory, FitBatcher
from agent.learner.parts import CodesOf, LoopPart, LoopView, PartInputs, Step
from agent.learner.simulator import Simulator
from agent.learner.targets import Targets
from agent.networks.cae import CAE
from agent.networks.cae_train import held_out_mse, reconstruction_step
from agent.networks.config import CAEConfig

SEED_STREAM = 101
"""The spawn key of the online CAE's random stream: apart from the loop's streams, so that a
run without ``cae.online`` draws exactly as before."""


def online_seed(run_seed: int) -> np.random.SeedSequence:
    """The online CAE's seed sequence for a run's seed (weights of a random start, minibatches)."""
    return np.random.SeedSequence(run_seed, spawn_key=(SEED_STREAM,))


def random_cae(preset: str, run_seed: int) -> CAE:
    """A CAE of ``preset`` with seeded random weights (``cae.start = "random"``)."""
    with torch.random.fork_rng():
        torch.manual_seed(int(online_seed(run_seed).generate_state(1)[0]))
        model = CAE(preset)
    model.checkpoint_path = None
    return model.to(memory_format=torch.channels_last).eval()


def cae_from_state(state: dict) -> CAE:
    """The CAE an online run's checkpointed state holds (``LoopState.state_dict()["online_cae"]``)."""
    model = CAE(state["preset"])
    model.load_state_dict(state["cae"])
    model.checkpoint_path = None
    return model.to(memory_format=torch.channels_last).eval()


class ImageBuffer:
    """The last ``capacity`` images seen, oldest overwritten first."""

    def __init__(self, capacity: int, image_shape: tuple[int, ...]) -> None:
        self.images = np.zeros((capacity, *image_shape), np.uint8)
        self.size = 0
        self.next = 0

    def add(self, images: np.ndarray) -> None:
        for image in images[-len(self.images) :]:
            self.images[self.next] = image
            self.next = (self.next + 1) % len(self.images)
            self.size = min(self.size + 1, len(self.images))

    def contents(self) -> np.ndarray:
        return self.images[: self.size]

    def state_dict(self) -> dict:
        return {"images": self.images[: self.size].copy(), "size": self.size, "next": self.next}

    def load_state_dict(self, state: dict) -> None:
        self.size, self.next = int(state["size"]), int(state["next"])
        self.images[: self.size] = state["images"]


class OnlineCAE(LoopPart):
    """The run's CAE with its optimiser and buffer, the goal and test images it re-encodes,
    and the goal codes it last gave: the loop's part for ``cae.online``."""

    key = "online_cae"
    keeps_images = True
    fit_seconds_key = "cae_fit"

    @classmethod
    def enabled(cls, config: LearnerConfig) -> bool:
        return config.cae.online

    @classmethod
    def build(cls, config: LearnerConfig, inputs: PartInputs) -> OnlineCAE:
        return cls(inputs.cae, config.cae, inputs.goal_gray, inputs.test_gray, config.seed)

    def __init__(
        self, cae: CAE, config: CAEConfig, goal_gray: np.ndarray, test_gray: np.ndarray, run_seed: int
    ) -> None:
        self.cae = cae
        self.config = config
        self.optimizer = torch.optim.Adam(cae.parameters(), lr=config.online_lr)
        self.buffer = ImageBuffer(config.online_buffer, goal_gray.shape[1:])
        self.draws = np.random.default_rng(online_seed(run_seed).spawn(1)[0])
        self.goal_gray, self.test_gray = goal_gray, test_gray
        self.goal_codes = cae.encode(goal_gray)
        self.steps = 0
        self.evaluations: list[tuple[float, float, float]] = []  # test loss, recent loss, baseline

    def encoder(self, codes_of: CodesOf, sim: Simulator, cae: CAE) -> CodesOf:
        """Every sample encoded as it arrives, by the current encoder."""
        return SampleCodes(sim, cae, frozen=False)

    def aimed_goal_codes(self, codes: np.ndarray) -> np.ndarray:
        return self.goal_codes

    def learning_rates(self, config: LearnerConfig) -> dict[str, float]:
        return {"cae.online_lr": config.cae.online_lr}

    def on_samples(self, step: Step) -> None:
        self.observe(step.samples.gray)

    def after_fit(self) -> None:
        self.fit()

    def after_iteration(self, state: LoopView) -> None:
        if state.iteration % self.config.online_reencode_every == 0:
            self.reencode(state.memory, state.batcher)

    def evaluation_targets(self, targets: Targets) -> Targets:
        goal_codes, test_codes = self.current_codes()
        return dataclasses.replace(targets, goal_codes=goal_codes, test_codes=test_codes)

    def on_evaluation(self, state: LoopView, targets: Targets) -> None:
        self.record(targets.forward_baseline)

    def observe(self, gray: np.ndarray) -> None:
        """Camera images to learn from."""
        self.buffer.add(gray)

    def fit(self) -> None:
        """``online_steps`` Adam steps on minibatches of the buffer."""
        images = self.buffer.contents()
        self.cae.train()
        for _ in range(self.config.online_steps):
            picked = self.draws.integers(len(images), size=min(self.config.online_batch, len(images)))
            reconstruction_step(self.cae, self.optimizer, images[picked])
            self.steps += 1
        self.cae.eval()

    def reencode(self, memory: EpisodicMemory, batcher: FitBatcher) -> None:
        """Codes of the goals, the memory and the waiting samples from the current encoder."""
        self.goal_codes = self.cae.encode(self.goal_gray)
        memory.recode(self.cae.encode)
        batcher.recode(self.cae.encode)

    def current_codes(self) -> tuple[np.ndarray, np.ndarray]:
        """(goal codes, test codes) of the current encoder, for an evaluation."""
        return self.cae.encode(self.goal_gray), self.cae.encode(self.test_gray)

    def record(self, forward_baseline: float) -> None:
        """At an evaluation: the reconstruction MSE per pixel of the test images and of the
        buffer (NaN while it is empty), and the forward model's baseline on the current codes."""
        recent = self.buffer.contents()
        recent_loss = held_out_mse(self.cae, recent) if len(recent) else np.nan
        self.evaluations.append((held_out_mse(self.cae, self.test_gray), recent_loss, forward_baseline))

    def arrays(self) -> dict[str, np.ndarray]:
        """``eval_cae_test_loss``, ``eval_cae_recent_loss`` and ``eval_forward_mean_predictor_mse``."""
        values = np.array(self.evaluations, np.float64).reshape(-1, 3)
        names = ("eval_cae_test_loss", "eval_cae_recent_loss", "eval_forward_mean_predictor_mse")
        return {name: values[:, k] for k, name in enumerate(names)}

    def state_dict(self) -> dict:
        return {
            "preset": self.cae.preset,
            "cae": self.cae.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer": self.buffer.state_dict(),
            "draws": self.draws.bit_generator.state,
            "goal_codes": self.goal_codes.copy(),
            "steps": self.steps,
            "evaluations": list(self.evaluations),
        }

    def load_state_dict(self, state: dict) -> None:
        self.cae.load_state_dict(state["cae"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.draws.bit_generator.state = state["draws"]
        self.goal_codes = np.array(state["goal_codes"])
        self.steps = int(state["steps"])
        self.evaluations = [tuple(values) for values in state["evaluations"]]
