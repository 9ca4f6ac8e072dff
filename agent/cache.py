"""The agent's cache folder (scans, image sets, trained CAEs, measured CAE precisions)."""

from __future__ import annotations

from pathlib import Path

from lettuce_mj.files import cache_root  # stdlib only: no MuJoCo here


def cache_dir() -> Path:
    """``$LETTUCE_MJ_CACHE/agent`` or ``~/.cache/lettuce-mj/agent``."""
    return cache_root() / "agent"
