"""Notices before the long steps a run takes on first use (scanning the bed, rendering a grid,
training a CAE): what, about how long here (timed on a few steps), and how to skip it.

One line on stderr each, printed also under ``--quiet``: a first run may take hours, and
it should say so before it starts.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import numpy as np
import torch

from agent.networks.cae import CAE
from agent.networks.cae_train import CAETrainConfig, reconstruction_step, split


def seconds_per_step(step: Callable[[int], object], count: int = 3) -> float:
    """Mean seconds of ``step(1) .. step(count)``, after a warm-up ``step(0)``."""
    step(0)
    started = time.perf_counter()
    for index in range(1, count + 1):
        step(index)
    return (time.perf_counter() - started) / count


def duration(seconds: float) -> str:
    """``40 s``, ``12 min``, ``3.4 h``."""
    if seconds < 90:
        return f"{max(1, round(seconds))} s"
    if seconds < 90 * 60:
        return f"{round(seconds / 60)} min"
    return f"{seconds / 3600:.1f} h"


def announce(what: str, seconds: float, skip: str) -> None:
    """``first use: WHAT, about DURATION on this machine; SKIP`` on stderr."""
    line = f"first use: {what}, about {duration(seconds)} on this machine; {skip}"
    print(line, file=sys.stderr, flush=True)


def rendering_seconds(
    render: Callable[[float, float], object], positions_mm: np.ndarray, workers: int = 1
) -> float:
    """The time to render ``positions_mm`` in ``workers`` processes, from a few renders."""
    few = positions_mm[np.linspace(0, len(positions_mm) - 1, 4).astype(int)]
    return seconds_per_step(lambda index: render(*few[index])) * len(positions_mm) / workers


def cae_training_seconds(gray: np.ndarray, config: CAETrainConfig) -> float:
    """The time to train a CAE on ``gray`` with ``config``, from a few steps of a throwaway one."""
    device = "cuda" if torch.cuda.is_available() else "cpu"
    model = CAE(config.preset).to(device, memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    batch = gray[: config.batch_size]
    per_step = seconds_per_step(lambda _: reconstruction_step(model, optimizer, batch), count=2)
    steps_per_epoch = -(-len(split(len(gray), config.held_out, config.seed)[0]) // config.batch_size)
    return per_step * steps_per_epoch * config.epochs
