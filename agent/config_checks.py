"""Range and choice checks of config values; their errors name the dotted key."""

from __future__ import annotations


def check_range(section: str, name: str, value: float, low: float, high: float = float("inf")) -> None:
    if not low <= value <= high:
        bound = f">= {low:g}" if high == float("inf") else f"in [{low:g}, {high:g}]"
        raise ValueError(f"{section}.{name} = {value!r} is out of range; it must be {bound}")


def check_choice(section: str, name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{section}.{name} = {value!r}; choose one of {', '.join(choices)}")
