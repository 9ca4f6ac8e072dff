"""A short live run on the ``assets`` fixture's grid and CAE (tests/conftest.py), for the
test modules that start runs of their own."""

from __future__ import annotations

from agent.runs.config import RunConfig, with_overrides


def small_run_config(assets, **overrides) -> RunConfig:
    """Live rendering every 100 mm on the fixture's images and CAE, then ``overrides``."""
    values = {
        "simulator.kind": "live",
        "simulator.spacing_mm": 100.0,
        "data.images": str(assets / "images.npz"),
        "cae.checkpoint": str(assets / "cae" / "cae.pt"),
    }
    return with_overrides(RunConfig(), values | overrides)
