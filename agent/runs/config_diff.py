"""Which keys of a resolved config differ from a config recorded earlier (a checkpoint's, a sweep's)."""

from __future__ import annotations

from typing import Any

from agent.runs.config import RunConfig, to_dict

DRIVER_KEYS = frozenset(
    f"simulator.{name}"
    for name in ("port", "camera", "sampling", "machine_space", "feed_mm_min")
    + ("camera_crop", "camera_gray", "camera_pixel_mm", "camera_latency_s")
)
"""The simulator's keys that only ``kind = 'grbl'`` (the driver of a real gantry) reads."""
ONLINE_CAE_KEYS = frozenset(
    f"cae.{name}"
    for name in ("online_steps", "online_batch", "online_lr", "online_buffer", "online_reencode_every")
)
"""The CAE's keys that only ``cae.online`` reads."""


def unread_keys(config: RunConfig) -> set[str]:
    """The dotted keys that a run of ``config`` never reads: the Grbl driver's settings off a
    real gantry, the online CAE's without ``cae.online``, ``goals.blocks`` under the free
    goal schedule, ``interest.region_split`` outside the regions mode, the distractor's
    placement keys without a distractor. A change of one of them changes
    nothing the run computes, so it must not tell two such configs apart."""
    unread: set[str] = set()
    if config.simulator.kind != "grbl":
        unread |= DRIVER_KEYS
    if not config.cae.online:
        unread |= ONLINE_CAE_KEYS
    if config.goals.schedule == "free":
        unread.add("goals.blocks")
    if config.interest.mode != "regions":
        unread.add("interest.region_split")
    if not config.world.active:
        unread |= {"world.mirrored", "world.goals_inside"}
    return unread


def _flat(values: dict, prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            flat |= _flat(value, f"{prefix}{key}.")
        else:  # a tuple recorded in JSON reads back as a list
            flat[f"{prefix}{key}"] = list(value) if isinstance(value, tuple) else value
    return flat


def recorded_values(recorded: dict) -> dict[str, Any]:
    """A recorded config (nested dicts, as TOML or JSON give) by dotted key, with the fields
    added since it was written at their defaults."""
    defaults = _flat(to_dict(RunConfig()))
    return defaults | _flat(recorded)


def config_differences(recorded: dict, config: RunConfig) -> list[tuple[str, Any, Any]]:
    """``(dotted key, recorded value, value in config)`` for every key that differs, in key
    order (``'absent'`` for a missing one); a field added since ``recorded`` was written (nested
    dicts of :func:`agent.runs.config.to_dict`) is the same if it has its default, and a key
    that the run of ``config`` never reads (:func:`unread_keys`) is not compared: where the
    setting that makes it read differs, that setting is."""
    before, now = recorded_values(recorded), _flat(to_dict(config))
    unread = unread_keys(config)
    return [
        (key, before.get(key, "absent"), now.get(key, "absent"))
        for key in sorted(set(before) | set(now))
        if key not in unread and before.get(key) != now.get(key)
    ]
