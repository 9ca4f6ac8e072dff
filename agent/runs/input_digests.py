"""The digests of a run's input files (CAE checkpoint, image set), recorded when the run
starts and checked when it resumes: a resumed run never mixes two encoders or two image sets."""

from __future__ import annotations

import json
from pathlib import Path

from agent.checkpoint import save_json
from agent.runs import run_files
from agent.runs.config import RunConfig


def _digests(origin: dict) -> dict[str, str | None]:
    """``origin`` (see :func:`agent.runs.provenance.provenance`) -> input kind -> sha256."""
    cae = origin["cae_checkpoint"]
    return {"cae": None if cae is None else cae["sha256"], "images": origin["image_set_sha256"]}


def record_inputs(out_dir: Path, origin: dict) -> None:
    """Write the input digests of a run that starts into ``out_dir/inputs.json``."""
    save_json(out_dir / run_files.INPUTS, _digests(origin))


def _image_source(config: RunConfig) -> str:
    if config.data.images:
        return config.data.images
    if config.simulator.kind == "replay" and config.simulator.dataset:
        return config.simulator.dataset
    return "the cached image set"


def check_inputs(out_dir: Path, config: RunConfig, origin: dict) -> None:
    """Refuse to resume the run in ``out_dir`` when an input file differs from the one it
    started with (a run started before inputs.json was recorded is not checked)."""
    record = out_dir / run_files.INPUTS
    if not record.is_file():
        return
    before, now = json.loads(record.read_text()), _digests(origin)
    sources = {
        "cae": origin["cae_checkpoint"] and origin["cae_checkpoint"]["path"],
        "images": _image_source(config),
    }
    mixes = {"cae": "two encoders", "images": "two image sets"}
    for kind in ("images", "cae"):
        if before.get(kind) != now[kind]:
            raise ValueError(
                f"{sources[kind]} has changed since the run started (sha256 {str(before.get(kind))[:12]}, "
                f"now {str(now[kind])[:12]}); resuming would mix {mixes[kind]}. Put the original file "
                f"back, or start a new run with "
                f"`lettuce-agent run -c {out_dir / run_files.CONFIG} -o NEW_FOLDER`"
            )
