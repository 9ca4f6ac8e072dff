"""Rerun recordings of curiosity runs: live from the loop (:class:`RunRecorder`), or afterwards
from a run directory (:func:`record_run_dir`). What they hold: :mod:`agent.run_logger`.
"""

from __future__ import annotations

import json
import tomllib
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from agent.checkpoint import load_npz
from agent.learner.camera_images import modality_images
from agent.learner.codes import code_columns
from agent.learner.modalities import Modalities
from agent.learner.simulator import Samples, Simulator
from agent.networks.cae import CAE
from agent.run_logger import (
    OBSERVATION,
    PREDICTION,
    RunLogger,
    run_blueprint,
    setup_modalities,
)
from agent.runs import run_files
from lettuce_mj.viewing.rerun_entities import (
    CHANNEL_ENTITIES,
    image_archetype,
)
from lettuce_mj.viewing.rerun_sink import RerunSink, open_recording

RUN_FILE_REMEDY = "is it a run directory of `lettuce-agent run`? Resume or rerun the run"

if TYPE_CHECKING:
    from agent.learner.loop_state import LoopState

DEFAULT_IMAGE_EVERY = 10
APPLICATION_ID = "lettuce-agent"
RUN_FILES = (run_files.CONFIG, run_files.SETUP, run_files.METRICS)  # what a recording needs


@dataclass(frozen=True)
class RerunOptions:
    """Where a run's recording goes and how often it logs images."""

    sink: RerunSink
    image_every: int = DEFAULT_IMAGE_EVERY
    """Iterations between logged images (camera, decoded codes) and convex hulls; also how
    often the series are sent."""

    def __post_init__(self) -> None:
        if self.image_every < 1:
            raise ValueError(f"image_every={self.image_every} must be >= 1")


class RunRecorder:
    """Called by the loop after each iteration: logs images when due, and every ``image_every``
    iterations (and on :meth:`flush`) sends the series, positions and gantry poses since the last send."""

    def __init__(
        self,
        recording: rr.RecordingStream,
        sim: Simulator,
        cae: CAE,
        setup: dict[str, np.ndarray],
        image_every: int = DEFAULT_IMAGE_EVERY,
        online_cae: bool = False,
    ) -> None:
        self.recording = recording
        self.cae = cae
        self.image_every = image_every
        self.logger = RunLogger(recording, sim, setup, online_cae)
        self._state: LoopState | None = None
        self._sent: int | None = None  # the first iteration not sent yet
        self._samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (positions, iterations, times)

    def on_iteration(
        self, state: LoopState, samples: Samples, predicted_code: np.ndarray, codes: np.ndarray
    ) -> None:
        """After iteration ``state.iteration - 1``: images when due; a send every ``image_every``."""
        iteration = state.iteration - 1
        self._state = state
        if self._sent is None:
            self._sent = iteration
        scene = self.logger.scene
        if scene is not None:  # a live gantry: its samples carry simulated times and all channels
            count = len(samples.positions_mm)
            self._samples.append((samples.positions_mm, np.full(count, iteration), samples.times_s))
        if iteration % self.image_every == 0:
            if scene is not None:
                scene.log_sample_images(samples, iteration)
            else:
                self.recording.set_time("iteration", sequence=iteration)
                self.recording.log(CHANNEL_ENTITIES["gray"], image_archetype("gray", samples.gray[-1]))
            cae, columns = self._chosen(state)
            observation, prediction = cae.decode(np.stack([codes[-1, columns], predicted_code]))
            self.recording.log(OBSERVATION, rr.Image(observation, color_model="L"))
            self.recording.log(PREDICTION, rr.Image(prediction, color_model="L"))
        if state.iteration - self._sent >= self.image_every:
            self.flush()

    def _chosen(self, state: LoopState) -> tuple[CAE, slice]:
        """The CAE and code columns of the modality chosen at the last iteration."""
        modalities = state.part(Modalities.key)
        if not isinstance(modalities, Modalities):
            return self.cae, code_columns(0)
        modality = modalities.chosen[-1]
        return modalities.caes[modality], code_columns(modality)

    def flush(self) -> None:
        """Send what the iterations since the last send logged."""
        state = self._state
        if state is None or self._sent is None or state.iteration <= self._sent:
            return
        self.logger.send(state.arrays(), self._sent, state.iteration, poses=False)
        if self._samples and self.logger.scene is not None:
            positions, iterations, times = (
                np.concatenate(column) for column in zip(*self._samples, strict=True)
            )
            self.logger.scene.send_samples(positions, iterations, times)
            self._samples.clear()
        self._sent = state.iteration


def run_identity(run_dir: Path) -> dict:
    """``open_recording`` keywords naming a run: a recording id derived from the run directory
    and its config (so a resumed run's recording merges with the first one's in the viewer),
    a name, and the config, seed, layout and package versions as recording properties."""
    from agent.runs.provenance import git_commit, package_versions

    run_dir = Path(run_dir).resolve()
    config_text = (run_dir / run_files.CONFIG).read_text()
    try:
        config = tomllib.loads(config_text)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{run_dir / run_files.CONFIG} is not valid TOML ({error})") from error
    layout = config.get("simulator", {}).get("layout") or "the default bed"
    # A finished run's own provenance; a run being recorded live runs with this code.
    summary = run_dir / run_files.SUMMARY
    origin = json.loads(summary.read_text()).get("provenance", {}) if summary.is_file() else {}
    packages = origin.get("versions") or package_versions()
    commit = origin.get("git_commit") if origin else git_commit()
    versions = " ".join(f"{name}={version}" for name, version in packages.items() if version)
    return {
        "recording_id": str(uuid.uuid5(uuid.NAMESPACE_URL, f"lettuce-agent:{run_dir}:{config_text}")),
        "name": f"{run_dir.name} (seed {config.get('seed', 0)})",
        "properties": {
            "run_dir": str(run_dir),
            "seed": str(config.get("seed", 0)),
            "layout": str(layout),
            "config_toml": config_text,
            "versions": versions,
            "git_commit": commit or "",
        },
    }


@contextmanager
def run_recorder(options: RerunOptions, out_dir: Path, sim: Simulator, cae: CAE) -> Iterator[RunRecorder]:
    """A live recorder for the run in ``out_dir``, connected to ``options.sink``."""
    setup = load_npz(Path(out_dir) / run_files.SETUP, RUN_FILE_REMEDY)
    blueprint = run_dir_blueprint(out_dir)
    with open_recording(options.sink, APPLICATION_ID, blueprint, **run_identity(out_dir)) as recording:
        recorder = RunRecorder(recording, sim, cae, setup, options.image_every, _trains_its_cae(out_dir))
        yield recorder
        recorder.flush()


def run_dir_blueprint(run_dir: Path) -> rrb.Blueprint:
    """The blueprint of the run in ``run_dir``: its views follow the run's modalities and options."""
    setup = load_npz(Path(run_dir) / run_files.SETUP, RUN_FILE_REMEDY)
    return run_blueprint(setup_modalities(setup), online_cae=_trains_its_cae(run_dir))


def _trains_its_cae(run_dir: Path) -> bool:
    """Whether the run in ``run_dir`` trains its CAE (``cae.online``)."""
    from agent.runs.config import load_config

    return load_config(Path(run_dir) / run_files.CONFIG).cae.online


def check_run_dir(run_dir: Path) -> None:
    """Raise FileNotFoundError unless ``run_dir`` holds a run's config, setup and metrics."""
    missing = [name for name in RUN_FILES if not (Path(run_dir) / name).is_file()]
    if missing:
        raise FileNotFoundError(
            f"{run_dir} is not a run directory with logs (missing {', '.join(missing)}); "
            "give a directory written by `lettuce-agent run`, after its first checkpoint"
        )


def record_run_dir(
    recording: rr.RecordingStream,
    run_dir: Path,
    image_every: int = DEFAULT_IMAGE_EVERY,
    progress: bool = True,
) -> int:
    """Turn a run directory's logs into ``recording``; return the number of iterations recorded."""
    from tqdm import tqdm

    from agent.runs.config import load_config
    from agent.runs.run import online_cae_of
    from agent.runs.run_inputs import image_set, modality_caes, run_simulator

    run_dir = Path(run_dir)
    check_run_dir(run_dir)
    config = load_config(run_dir / run_files.CONFIG)
    setup = load_npz(run_dir / run_files.SETUP, RUN_FILE_REMEDY)
    arrays = load_npz(run_dir / run_files.METRICS, RUN_FILE_REMEDY)
    sim = run_simulator(config)  # its world too
    first = config.modality.names[0]  # its decoding is shown
    try:
        if config.cae.online:  # decoded as the run's CAE ended
            cae = online_cae_of(run_dir)
        else:
            cae = modality_caes(config, image_set(config, sim, progress), progress)[0]
        logger = RunLogger(recording, sim, setup, config.cae.online)
        total = len(arrays["it_pe"])
        last_sample = {int(i): n for n, i in enumerate(arrays["sample_iteration"])}
        for start in tqdm(range(0, total, image_every), desc="rerun", unit="chunk", disable=not progress):
            logger.send(arrays, start, min(start + image_every, total), poses=True)
            samples = sim.render_at(*arrays["sample_position_mm"][last_sample[start]])
            recording.set_time("iteration", sequence=start)
            for channel, images in samples.images.items():  # gray, and depth when it is a modality
                recording.log(CHANNEL_ENTITIES[channel], image_archetype(channel, images[-1]))
            (observation,) = cae.decode(cae.encode(modality_images(samples.images, first)[-1:]))
            recording.log(OBSERVATION, rr.Image(observation, color_model="L"))
    finally:
        sim.close()
    return total
