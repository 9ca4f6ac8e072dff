"""The CAE's precision on this machine: bf16 autocast where it trains faster than float32.

bf16 autocast is 2-3x faster than float32 on CPUs with AVX512-BF16 or AMX (and on recent
GPUs), and about as much slower on CPUs without them. The choice is measured once per
device model, torch version and CAE preset (a few Adam steps in each precision) and cached
in ``$LETTUCE_MJ_CACHE/agent/precision.json``. The environment variable
``LETTUCE_AGENT_CAE_PRECISION`` (``bf16`` or ``float32``) overrides it; ``auto`` or unset
measures.
"""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Callable
from pathlib import Path

import torch

from agent.cache import cache_dir
from agent.checkpoint import save_json

ENV_VAR = "LETTUCE_AGENT_CAE_PRECISION"
PRECISIONS = ("bf16", "float32")

Measure = Callable[[str, str, str], float]
"""(precision, preset, device type) -> training images/s."""

_measurements: dict[tuple[str, str], str] = {}  # (cache file, key) -> precision, in this process
_used: dict[str, str] = {}  # "cpu fast" -> the precision this process used


def autocast_in(precision: str, device: torch.device | str) -> torch.autocast:
    """bf16 autocast on ``device`` for ``bf16``; a disabled one (float32) for ``float32``."""
    return torch.autocast(torch.device(device).type, dtype=torch.bfloat16, enabled=precision == "bf16")


def synchronize(device: str) -> None:
    """Wait for the device's queued work (CUDA); nothing on the CPU."""
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize(device)


def device_model(device: str = "cpu") -> str:
    """The GPU's name, or the CPU's model name (``/proc/cpuinfo``, else ``platform.processor()``)."""
    if torch.device(device).type == "cuda":
        return torch.cuda.get_device_name(device)
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.partition(":")[2].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def faster(timings: dict[str, float]) -> str:
    """``bf16`` if it trains more images/s than ``float32``, else ``float32``."""
    return "bf16" if timings["bf16"] > timings["float32"] else "float32"


def cae_precision(device: torch.device | str, preset: str, measure: Measure) -> str:
    """The precision the CAE trains and encodes in: ``LETTUCE_AGENT_CAE_PRECISION`` when set to
    ``bf16`` or ``float32``, else the faster one by ``measure`` on this machine (cached;
    agent.networks.cae.training_speed measures the CAE itself)."""
    kind = torch.device(device).type
    precision = _override() or _measured(kind, preset, measure)
    _used[f"{kind} {preset}"] = precision
    return precision


def _override() -> str | None:
    value = os.environ.get(ENV_VAR, "").strip().lower()
    if value in ("", "auto"):
        return None
    if value not in PRECISIONS:
        raise ValueError(f"{ENV_VAR}={value!r}; choose auto, {' or '.join(PRECISIONS)}")
    return value


def _measured(kind: str, preset: str, measure: Measure) -> str:
    path = _cache_file()
    key = f"{device_model(kind)} | torch {torch.__version__} | {kind} | {preset}"
    if (str(path), key) not in _measurements:
        _measurements[str(path), key] = _cached_or_measured(path, key, lambda p: measure(p, preset, kind))
    return _measurements[str(path), key]


def _cache_file() -> Path:
    return cache_dir() / "precision.json"


def _cached_or_measured(path: Path, key: str, measure: Callable[[str], float]) -> str:
    try:
        cached = json.loads(path.read_text())
    except (OSError, ValueError):
        cached = {}
    if isinstance(cached, dict) and cached.get(key, {}).get("precision") in PRECISIONS:
        return cached[key]["precision"]
    timings = {precision: measure(precision) for precision in PRECISIONS}
    chosen = faster(timings)
    entry = {"precision": chosen, "images_per_s": timings}
    save_json(path, (cached if isinstance(cached, dict) else {}) | {key: entry})
    return chosen


def chosen_precisions() -> dict[str, str]:
    """The precisions this process has used so far, by device type and preset (``cpu fast``),
    for a run's provenance."""
    return dict(_used)
