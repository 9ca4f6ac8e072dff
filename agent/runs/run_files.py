"""The files of a run directory (``lettuce-agent run -o DIR``), named once."""

from __future__ import annotations

from pathlib import Path

CONFIG = "config.toml"  # the full config, written when the run starts
SETUP = "setup.npz"  # goals and test set: indices, images, codes, positions; the workspace
INPUTS = "inputs.json"  # the digests of the CAE checkpoint and image set the run started with
METRICS = "metrics.npz"  # the log's columns, at every checkpoint
CHECKPOINT = "checkpoint.pt"  # models, optimisers, memory, interest model, RNG streams
SUMMARY = "summary.json"  # written last: its presence means the run finished
FIGURES = "figures"
ALL = (CONFIG, SETUP, INPUTS, METRICS, CHECKPOINT, SUMMARY, FIGURES)


def run_status(run_dir: Path) -> str:
    """``done``, ``interrupted`` (started, not finished) or ``new``."""
    if (run_dir / SUMMARY).exists():
        return "done"
    if (run_dir / CONFIG).exists():
        return "interrupted"
    return "new"
