"""What a run's results depend on besides its config: versions, code, CPU, CAE and image set."""

from __future__ import annotations

import os
import platform
import re
import subprocess
from importlib import metadata
from pathlib import Path

import numpy as np
import torch

from agent.networks.shipped_cae import is_shipped
from lettuce_mj.files import arrays_sha256, file_sha256  # stdlib + numpy only

PACKAGES = ("lettuce-mj", "torch", "numpy", "scipy", "mujoco", "dm-control", "zarr", "rerun-sdk")


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def package_versions() -> dict[str, str | None]:
    """The installed version of each package a result depends on (None: not installed)."""
    return {package: _version(package) for package in PACKAGES}


def git_commit() -> str | None:
    """The commit of the checkout this code runs from, with ``+dirty`` for local changes; None
    outside a git checkout."""
    folder = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=folder, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=folder,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if status.strip() else "")


def _cpu_model() -> str | None:
    try:
        with open("/proc/cpuinfo") as info:
            models = [line.split(":", 1)[1].strip() for line in info if line.startswith("model name")]
        return models[0] if models else None
    except OSError:  # not Linux
        return platform.processor() or None


def _mkl_version() -> str | None:
    if not torch.backends.mkl.is_available():
        return None
    found = re.search(r"Math Kernel Library Version ([\d.]+)", torch.__config__.show())
    return found.group(1) if found else None


def cpu() -> dict:
    """The CPU and how torch computes on it: a run's numbers depend on the kernels torch picks
    for the instruction set (its CPU capability, e.g. AVX2 or AVX512), the thread count and MKL."""
    return {
        "model": _cpu_model(),
        "logical_cores": os.cpu_count(),
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
        "torch_threads": torch.get_num_threads(),
        "mkl": _mkl_version(),
    }


def provenance(cae_checkpoint: Path | None, gray: np.ndarray, positions_mm: np.ndarray) -> dict:
    """Package versions, the code's git commit, the CPU (see :func:`cpu`), the CAE checkpoint
    (path and content hash; None for a CAE started from random weights), the content hash of
    the image set the goals and test set come from, and the CAE's precision by device and preset."""
    from agent.networks.precision import chosen_precisions  # torch: only when a run starts

    return {
        "python": platform.python_version(),
        "versions": package_versions(),
        "git_commit": git_commit(),
        "cpu": cpu(),
        "cae_checkpoint": None
        if cae_checkpoint is None
        else {
            "path": str(cae_checkpoint),
            "sha256": file_sha256(cae_checkpoint),
            "shipped": is_shipped(cae_checkpoint),
        },
        "image_set_sha256": arrays_sha256(gray, positions_mm),
        "cae_precision": chosen_precisions(),
    }
