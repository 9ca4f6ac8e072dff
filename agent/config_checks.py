"""Range and choice checks of config values; their errors name the dotted key (and how to
lower a count the inputs cannot give)."""

from __future__ import annotations

import math


def check_range(section: str, name: str, value: float, low: float, high: float = float("inf")) -> None:
    """``low <= value <= high``, and ``value`` finite (inf and nan are never a setting)."""
    bound = f">= {low:g}" if high == float("inf") else f"in [{low:g}, {high:g}]"
    if not math.isfinite(value):
        raise ValueError(f"{section}.{name} = {value!r} is not a finite number; it must be {bound}")
    if not low <= value <= high:
        raise ValueError(f"{section}.{name} = {value!r} is out of range; it must be {bound}")


def check_choice(section: str, name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{section}.{name} = {value!r}; choose one of {', '.join(choices)}")


def lower_to(key: str, most: int) -> str:
    """How to lower the count ``key`` to at most ``most``: on the command line or in the config."""
    return f"lower it with --set {key}=N (N at most {most}) or {key} in the config"
