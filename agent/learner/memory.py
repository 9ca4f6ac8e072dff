"""Episodic memory of (normalised motor position, latent code) samples, and fit batching.

The memory fills with new samples until it holds ``capacity``. After that, the paper's
rule: each new sample visits every element and replaces it with probability ``p_em`` (so
one sample can fill several slots: duplicates are intended). The authors' code
(``one-slot``): with probability ``p_em`` a new sample replaces one random element.

With an ``image_shape``, the memory and the batcher also keep each sample's image, so that
an encoder trained during the run (``cae.online``) can re-encode what they hold.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from agent.learner.metrics import mean_predictor_mse, sample_spread
from agent.networks.cae import LATENT_SIZE
from agent.networks.models import MOTOR_SIZE

SPREAD_CELL = 1 / 15  # of the normalised travel: 50 mm cells of the 750 mm workspace


def _no_images(image_shape: tuple[int, ...] | None) -> np.ndarray | None:
    return None if image_shape is None else np.zeros((0, *image_shape), np.uint8)


def duplicate_share(distinct: int, size: int) -> float | None:
    """The share of ``size`` samples that repeat an earlier one's position, ``distinct`` of them
    different (:meth:`EpisodicMemory.content_summary`); None for an empty memory or an unknown
    count (``distinct`` -1: a run from before it was logged)."""
    return None if size == 0 or distinct < 0 else 1.0 - distinct / size


class EpisodicMemory:
    """Fixed-capacity store of samples; ``capacity`` 0 disables it. ``code_size``: the width of
    a sample's codes (those of every modality in use, side by side)."""

    def __init__(
        self,
        capacity: int,
        p_em: float,
        replacement: str = "paper",
        code_size: int = LATENT_SIZE,
        image_shape: tuple[int, ...] | None = None,
        wait_until_full: bool = False,
    ) -> None:
        self.capacity = capacity
        self.wait_until_full = wait_until_full
        self.p_em = p_em
        self.replacement = replacement
        self.motor = np.zeros((capacity, MOTOR_SIZE), np.float32)
        self.code = np.zeros((capacity, code_size), np.float32)
        self.gray = None if image_shape is None else np.zeros((capacity, *image_shape), np.uint8)
        self.size = 0

    def add(
        self, motor: np.ndarray, code: np.ndarray, rng: np.random.Generator, gray: np.ndarray | None = None
    ) -> int:
        """Offer samples (in order) to the memory, with their images if it keeps them;
        returns the number of slots written."""
        if self.capacity == 0:
            return 0
        written = 0
        for i, (m, c) in enumerate(zip(motor, code, strict=True)):
            if self.size < self.capacity:
                slots = np.array([self.size])
                self.size += 1
            elif self.replacement == "one-slot":
                replace = rng.random() < self.p_em
                slots = rng.integers(self.capacity, size=int(replace))
            else:
                slots = np.flatnonzero(rng.random(self.capacity) < self.p_em)
            self.motor[slots], self.code[slots] = m, c
            if self.gray is not None:
                self.gray[slots] = gray[i]
            written += len(slots)
        return written

    def recode(self, encode: Callable[[np.ndarray], np.ndarray]) -> None:
        """Replace the codes with ``encode`` of the kept images."""
        if self.size:
            self.code[: self.size] = encode(self.gray[: self.size])

    @property
    def full(self) -> bool:
        return self.size == self.capacity

    @property
    def ready(self) -> bool:
        """Whether the models fit and follow the inverse model now: always (the paper), or
        only once memory is full (``wait_until_full``, the authors' code)."""
        return self.full or not self.wait_until_full

    def contents(self) -> tuple[np.ndarray, np.ndarray]:
        return self.motor[: self.size], self.code[: self.size]

    def content_summary(self) -> tuple[int, float, float]:
        """(distinct samples, their cover of the workspace, the variance of their codes): how
        many different positions the memory holds (the paper's rule keeps duplicates), how
        evenly they spread over the travel (agent.learner.metrics.sample_spread in motor units,
        cells of a fifteenth of the travel) and the codes' total variance; zeros when empty."""
        motor, code = self.contents()
        if not len(motor):
            return 0, 0.0, 0.0
        distinct = len(np.unique(motor, axis=0))
        return distinct, sample_spread(motor, 0.0, 1.0, SPREAD_CELL), mean_predictor_mse(code)

    def state_dict(self) -> dict:
        images = {} if self.gray is None else {"gray": self.gray.copy()}
        return {"motor": self.motor.copy(), "code": self.code.copy(), "size": self.size} | images

    def load_state_dict(self, state: dict) -> None:
        self.motor, self.code = np.array(state["motor"]), np.array(state["code"])
        if self.gray is not None:
            self.gray = np.array(state["gray"])
        self.size = int(state["size"])


class FitBatcher:
    """Collects new samples and says when a fit is due and on what.

    ``paper``: a fit every ``batch`` new samples, on exactly those; they then go to memory.
    ``sliding`` (the authors' code): once ``batch`` samples exist, a fit after every
    observation on the last ``batch`` samples, all of which are offered to memory again.
    """

    def __init__(
        self, batch: int, mode: str, code_size: int = LATENT_SIZE, image_shape: tuple[int, ...] | None = None
    ) -> None:
        self.batch = batch
        self.mode = mode
        self.motor = np.zeros((0, MOTOR_SIZE), np.float32)
        self.code = np.zeros((0, code_size), np.float32)
        self.gray = _no_images(image_shape)

    @property
    def keeps_images(self) -> bool:
        return self.gray is not None

    def push(
        self, motor: np.ndarray, code: np.ndarray, gray: np.ndarray | None = None
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
        """Add one observation's samples (with their images if the batcher keeps them);
        return the batches (motor, code, images or None) to fit on now, in order."""
        self.motor = np.concatenate([self.motor, motor.astype(np.float32)])
        self.code = np.concatenate([self.code, code.astype(np.float32)])
        if self.gray is not None:
            self.gray = np.concatenate([self.gray, gray])
        if self.mode == "sliding":
            if len(self.motor) < self.batch:
                return []
            self._keep(slice(-self.batch, None))
            return [self._take(slice(None))]
        batches = []
        while len(self.motor) >= self.batch:
            batches.append(self._take(slice(self.batch)))
            self._keep(slice(self.batch, None))
        return batches

    def _take(self, part: slice) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        gray = None if self.gray is None else self.gray[part].copy()
        return self.motor[part].copy(), self.code[part].copy(), gray

    def _keep(self, part: slice) -> None:
        self.motor, self.code = self.motor[part], self.code[part]
        if self.gray is not None:
            self.gray = self.gray[part]

    def recode(self, encode: Callable[[np.ndarray], np.ndarray]) -> None:
        """Replace the waiting samples' codes with ``encode`` of their images."""
        if len(self.code):
            self.code = encode(self.gray).astype(np.float32)

    def state_dict(self) -> dict:
        images = {} if self.gray is None else {"gray": self.gray.copy()}
        return {"motor": self.motor.copy(), "code": self.code.copy()} | images

    def load_state_dict(self, state: dict) -> None:
        self.motor, self.code = np.array(state["motor"]), np.array(state["code"])
        if self.gray is not None:
            self.gray = np.array(state["gray"])
