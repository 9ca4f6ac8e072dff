"""Episodic memory of (normalised motor position, latent code) samples, and fit batching.

The memory fills with new samples until it holds ``capacity``. After that, the paper's
rule: each new sample visits every element and replaces it with probability ``p_em`` (so
one sample can fill several slots: duplicates are intended). The authors' code
(``one-slot``): with probability ``p_em`` a new sample replaces one random element.
"""

from __future__ import annotations

import numpy as np

from agent.networks.cae import LATENT_SIZE
from agent.networks.models import MOTOR_SIZE


class EpisodicMemory:
    """Fixed-capacity store of samples; ``capacity`` 0 disables it. ``code_size``: the width of
    a sample's codes (those of every modality in use, side by side)."""

    def __init__(
        self, capacity: int, p_em: float, replacement: str = "paper", code_size: int = LATENT_SIZE
    ) -> None:
        self.capacity = capacity
        self.p_em = p_em
        self.replacement = replacement
        self.motor = np.zeros((capacity, MOTOR_SIZE), np.float32)
        self.code = np.zeros((capacity, code_size), np.float32)
        self.size = 0

    def add(self, motor: np.ndarray, code: np.ndarray, rng: np.random.Generator) -> int:
        """Offer samples (in order) to the memory; returns the number of slots written."""
        if self.capacity == 0:
            return 0
        written = 0
        for m, c in zip(motor, code, strict=True):
            if self.size < self.capacity:
                slots = np.array([self.size])
                self.size += 1
            elif self.replacement == "one-slot":
                replace = rng.random() < self.p_em
                slots = rng.integers(self.capacity, size=int(replace))
            else:
                slots = np.flatnonzero(rng.random(self.capacity) < self.p_em)
            self.motor[slots], self.code[slots] = m, c
            written += len(slots)
        return written

    @property
    def full(self) -> bool:
        return self.size == self.capacity

    def contents(self) -> tuple[np.ndarray, np.ndarray]:
        return self.motor[: self.size], self.code[: self.size]

    def state_dict(self) -> dict:
        return {"motor": self.motor.copy(), "code": self.code.copy(), "size": self.size}

    def load_state_dict(self, state: dict) -> None:
        self.motor, self.code = np.array(state["motor"]), np.array(state["code"])
        self.size = int(state["size"])


class FitBatcher:
    """Collects new samples and says when a fit is due and on what.

    ``paper``: a fit every ``batch`` new samples, on exactly those; they then go to memory.
    ``sliding`` (the authors' code): once ``batch`` samples exist, a fit after every
    observation on the last ``batch`` samples, all of which are offered to memory again.
    """

    def __init__(self, batch: int, mode: str, code_size: int = LATENT_SIZE) -> None:
        self.batch = batch
        self.mode = mode
        self.motor = np.zeros((0, MOTOR_SIZE), np.float32)
        self.code = np.zeros((0, code_size), np.float32)

    def push(self, motor: np.ndarray, code: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Add one observation's samples; return the batches to fit on now, in order."""
        self.motor = np.concatenate([self.motor, motor.astype(np.float32)])
        self.code = np.concatenate([self.code, code.astype(np.float32)])
        if self.mode == "sliding":
            if len(self.motor) < self.batch:
                return []
            self.motor, self.code = self.motor[-self.batch :], self.code[-self.batch :]
            return [(self.motor.copy(), self.code.copy())]
        batches = []
        while len(self.motor) >= self.batch:
            batches.append((self.motor[: self.batch], self.code[: self.batch]))
            self.motor, self.code = self.motor[self.batch :], self.code[self.batch :]
        return batches

    def state_dict(self) -> dict:
        return {"motor": self.motor.copy(), "code": self.code.copy()}

    def load_state_dict(self, state: dict) -> None:
        self.motor, self.code = np.array(state["motor"]), np.array(state["code"])
