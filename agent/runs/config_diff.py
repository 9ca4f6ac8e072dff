"""Which keys of a resolved config differ from a config recorded earlier (a checkpoint's, a sweep's)."""

from __future__ import annotations

from typing import Any

from agent.runs.config import RunConfig, to_dict


def _flat(values: dict, prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            flat |= _flat(value, f"{prefix}{key}.")
        else:  # a tuple recorded in JSON reads back as a list
            flat[f"{prefix}{key}"] = list(value) if isinstance(value, tuple) else value
    return flat


def config_differences(recorded: dict, config: RunConfig) -> list[tuple[str, Any, Any]]:
    """``(dotted key, recorded value, value in config)`` for every key that differs, in key
    order (``'absent'`` for a missing one); a field added since ``recorded`` was written (nested
    dicts of :func:`agent.runs.config.to_dict`) is the same if it has its default."""
    before, now = _flat(recorded), _flat(to_dict(config))
    defaults = _flat(to_dict(RunConfig()))
    before |= {key: defaults[key] for key in now.keys() - before.keys() if key in defaults}
    return [
        (key, before.get(key, "absent"), now.get(key, "absent"))
        for key in sorted(set(before) | set(now))
        if before.get(key) != now.get(key)
    ]
