"""The run configuration: typed sections whose defaults reproduce the paper, read from TOML.

Each section lives with the stage that reads it (agent.networks.config, agent.learner.config);
this module holds the sections of the run's inputs and :class:`RunConfig`, which gathers them.

A TOML file has one table per section (``[memory]``, ``[interest]``, ...) and ``seed`` and
``iterations`` at the top. Unknown keys, wrong types and out-of-range values are rejected
with the dotted field name. Shipped presets live in ``agent/configs`` (see
:func:`shipped_presets`) and can be named instead of a path.
"""

from __future__ import annotations

import difflib
import json
import tomllib
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from agent.config_checks import check_choice as _check_choice
from agent.config_checks import check_range as _check_range
from agent.learner.config import GoalsConfig, InterestConfig, LoopConfig, MemoryConfig, ModalityConfig
from agent.learner.growth_config import GrowthConfig
from agent.networks.config import CAEConfig, ModelsConfig
from agent.runs.world_config import SCREEN, WorldConfig
from lettuce_mj.gantry_driver.config import Calibration, DriverConfig, parse_crop

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"


@dataclass(frozen=True)
class SimulatorConfig:
    """Where observations come from."""

    kind: str = "replay"
    """``replay``: a recorded grid answers every sample with its nearest image (the paper's
    simulator; lettuce_mj.datasets.replay); ``live``: MuJoCo renders every sample; ``grbl``: a
    real Grbl gantry and its camera (lettuce_mj.gantry_driver), from ``port`` and ``camera``."""
    layout: str = ""
    """The bed layout JSON; empty for the default bed."""
    mode: str = "kinematic"
    """Sampling along a move: ``kinematic`` (the whole path), ``physics``, or ``endpoint``
    (only the target, as the authors' code effectively did)."""
    spacing_mm: float = 5.0
    """Kinematic mode: distance between samples along a move, in mm (paper: 5, its grid)."""
    dataset: str = ""
    """Replay: the recorded grid, a Zarr scan (``lettuce-mj scan``) or an image-set ``.npz``;
    empty scans ``layout`` every ``scan_spacing_mm`` once and caches the scan."""
    scan_spacing_mm: float = 5.0
    """Replay without a dataset: spacing of the cached scan of ``layout`` (paper: 5 mm over
    0..785 mm, 24,964 images)."""
    port: str = ""
    """``grbl``: the controller's serial device (``/dev/ttyACM0``) or a pyserial URL
    (``socket://HOST:PORT``)."""
    camera: str = ""
    """``grbl``: a camera device index (``0``), a video file or a stream URL
    (``http://HOST:PORT/stream.mjpg``)."""
    sampling: str = "stop-and-shoot"
    """``grbl``: ``stop-and-shoot`` (one frame after each move settles) or ``along-move`` (also
    the frames taken while moving, ``spacing_mm`` apart, at positions interpolated from status
    reports)."""
    machine_space: str = "auto"
    """``grbl``: Grbl's machine coordinates after homing: ``auto`` (per axis, from the build
    options ``$I`` lists and the homing directions ``$23``), ``negative`` (stock Grbl 1.1, MPos
    in [-$130, 0]) or ``positive`` ([0, $130]: HOMING_FORCE_SET_ORIGIN builds homing low, and
    ``lettuce-mj grbl``)."""
    feed_mm_min: float = 0.0
    """``grbl``: the moves' feed (G1) in mm/min; 0 moves at the machine's rapid rates (G0)."""
    camera_crop: str = ""
    """``grbl``: ``X,Y,WIDTH,HEIGHT`` of the camera frame to keep (pixels); empty: the whole
    frame. The crop is resized to the CAE's 64x64 input."""
    camera_gray: str = "luma"
    """``grbl``: gray from ``luma`` (BT.601, as the simulator's images) or one of ``red``,
    ``green``, ``blue``."""
    camera_pixel_mm: float = 0.0
    """``grbl``: the bed's extent of one pixel of the 64x64 image, mm (0: not measured)."""
    camera_latency_s: float = 0.0
    """``grbl``: the camera's delay from exposure to a frame's arrival, in seconds."""

    def __post_init__(self) -> None:
        _check_choice("simulator", "kind", self.kind, ("live", "replay", "grbl"))
        _check_choice("simulator", "mode", self.mode, ("kinematic", "physics", "endpoint"))
        _check_range("simulator", "spacing_mm", self.spacing_mm, 1.0)
        _check_range("simulator", "scan_spacing_mm", self.scan_spacing_mm, 1.0)
        if self.kind == "replay" and self.mode == "physics":
            raise ValueError(
                "simulator.mode = 'physics' needs simulator.kind = 'live' (a replay has no dynamics)"
            )
        if self.kind == "grbl":
            try:
                self.driver_config()
            except ValueError as error:
                raise ValueError(f"simulator.{error}") from None

    def driver_config(self) -> DriverConfig:
        """What ``kind = 'grbl'`` connects to, its sampling and the camera's calibration."""
        calibration = Calibration(
            crop=parse_crop(self.camera_crop),
            gray=self.camera_gray,
            pixel_mm=self.camera_pixel_mm,
            latency_s=self.camera_latency_s,
        )
        return DriverConfig(
            port=self.port,
            camera=self.camera,
            sampling=self.sampling,
            spacing_mm=self.spacing_mm,
            feed_mm_min=self.feed_mm_min,
            machine_space=self.machine_space,
            calibration=calibration,
        )


TEST_SOURCES = ("auto", "off-grid", "all", "cae-held-out")


@dataclass(frozen=True)
class DataConfig:
    """The image set (with positions) that goals and test images are drawn from."""

    images: str = ""
    """An ``.npz`` with ``gray`` and ``positions_mm``; empty renders a grid of the scene (cached)."""
    grid_spacing_mm: float = 15.0
    """Rendered grid: spacing in mm (15 mm gives 51 x 51 = 2601 images)."""
    test_size: int = 50
    """Test images with known positions for the forward/inverse MSE."""
    test_from: str = "auto"
    """``off-grid``: images rendered at the centres of the image set's grid cells inside the
    reachable workspace, never a sample the agent sees (agent.runs.test_images); ``all``: any
    image of the set (the paper: in-sample on a replay); ``cae-held-out``: only images the CAE
    was not trained on (needs a CAE trained by lettuce-agent on this image set); ``auto``:
    ``off-grid`` where the bed can be rendered, ``all`` on the replay of a recorded
    ``simulator.dataset`` (setup.npz's ``test_from`` says which a run used)."""
    test_seed: int = -1
    """-1: each seed draws its own test set; a seed >= 0: one test set for every run (the
    paper's "same test dataset")."""

    def test_source(self, simulator: SimulatorConfig) -> str:
        """``test_from`` with ``auto`` resolved for runs on ``simulator``."""
        if self.test_from != "auto":
            return self.test_from
        recorded = simulator.kind == "grbl" or (simulator.kind == "replay" and simulator.dataset)
        return "all" if recorded else "off-grid"

    def __post_init__(self) -> None:
        _check_choice("data", "test_from", self.test_from, TEST_SOURCES)
        _check_range("data", "test_seed", self.test_seed, -1)
        _check_range("data", "grid_spacing_mm", self.grid_spacing_mm, 1.0)
        _check_range("data", "test_size", self.test_size, 1)


@dataclass(frozen=True)
class RunConfig:
    """One curiosity run."""

    seed: int = 0
    """Every random draw of the run derives from this."""
    iterations: int = 5000
    """Iterations of the loop (paper: 5000)."""
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)
    data: DataConfig = field(default_factory=DataConfig)
    cae: CAEConfig = field(default_factory=CAEConfig)
    goals: GoalsConfig = field(default_factory=GoalsConfig)
    interest: InterestConfig = field(default_factory=InterestConfig)
    models: ModelsConfig = field(default_factory=ModelsConfig)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    modality: ModalityConfig = field(default_factory=ModalityConfig)
    growth: GrowthConfig = field(default_factory=GrowthConfig)
    world: WorldConfig = field(default_factory=WorldConfig)

    def __post_init__(self) -> None:
        _check_range("run", "seed", self.seed, 0)
        _check_range("run", "iterations", self.iterations, 1)
        if self.goals.strategy == "som-online" and len(self.modality.names) > 1:
            raise ValueError(
                f"goals.strategy = 'som-online' maps the codes of one modality; modality.use = "
                f"{self.modality.use!r} has {len(self.modality.names)}: choose gray or depth"
            )
        if self.interest.mode == "regions" and len(self.modality.names) > 1:
            raise ValueError(
                f"interest.mode = 'regions' splits the goals' codes of one modality; modality.use = "
                f"{self.modality.use!r} has {len(self.modality.names)}: choose gray or depth"
            )
        if self.goals.unreachable and self.simulator.kind == "grbl":
            raise ValueError(
                "goals.unreachable renders another bed, which a real gantry cannot show: "
                "set goals.unreachable = 0"
            )
        if self.goals.unreachable and self.modality.use != "gray":
            raise ValueError(
                f"goals.unreachable images another bed in gray; modality.use = {self.modality.use!r}: "
                "set modality.use = 'gray' or goals.unreachable = 0"
            )
        if self.simulator.kind == "grbl" and not self.data.images:
            raise ValueError(
                "simulator.kind = 'grbl' needs data.images: an image set of the bed with positions, e.g. "
                "a scan through the driver (`lettuce-mj scan run BED.zarr --grbl PORT --camera URL`)"
            )
        if self.simulator.kind == "grbl" and self.modality.use != "gray":
            raise ValueError(
                f"simulator.kind = 'grbl' gives gray camera images; modality.use = {self.modality.use!r}: "
                "set modality.use = 'gray'"
            )
        if (self.cae.online or self.cae.start == "random") and self.modality.use != "gray":
            raise ValueError(
                f"cae.online and cae.start = 'random' apply to the gray CAE; modality.use = "
                f"{self.modality.use!r}: set modality.use = 'gray' or leave the CAE pretrained and frozen"
            )
        self._check_goals_inside()
        self._check_schedule()
        never = [iteration for iteration in self.growth.at if iteration >= self.iterations]
        if never:
            cap = " at the latest" if self.loop.budget != "iterations" else ""
            raise ValueError(
                f"growth.at = {self.growth.at}: the change at iteration {never[0]} never happens: the "
                f"run ends after iterations = {self.iterations}{cap}; give changes below "
                f"{self.iterations} or raise iterations"
            )
        if self.growth.at and self.world.active:
            raise ValueError(
                f"growth.at with world.distractor = {self.world.distractor!r}: one change of the bed at a "
                "time; leave growth.at empty or set world.distractor = 'none'"
            )
        if self.growth.at and self.simulator.kind == "grbl":
            raise ValueError(
                "growth.at changes a simulated bed; a real gantry's bed grows by itself: "
                "leave growth.at empty"
            )
        if self.growth.at and self.cae.online:
            raise ValueError(
                "growth.at with cae.online = true: the online CAE re-encodes the goal images of the "
                "first bed; leave growth.at empty or set cae.online = false"
            )
        if self.growth.at and self.simulator.kind == "replay" and self.simulator.dataset:
            raise ValueError(
                f"growth.at on the replay of simulator.dataset = {self.simulator.dataset!r}: a growing "
                "bed replays a scan of each stage of simulator.layout; leave simulator.dataset empty"
            )

    def _check_schedule(self) -> None:
        schedule = self.goals.schedule
        if schedule == "free":
            return
        if self.loop.budget != "iterations":
            raise ValueError(
                f"goals.schedule = {schedule!r} splits the run's iterations into phases; loop.budget = "
                f"{self.loop.budget!r} ends a run after an unknown number of them: set loop.budget = "
                "'iterations' or goals.schedule = 'free'"
            )
        if self.iterations < self.goals.blocks:
            raise ValueError(
                f"iterations = {self.iterations} is fewer than goals.blocks = {self.goals.blocks}: every "
                "phase needs an iteration; raise iterations or lower goals.blocks"
            )
        if self.world.active:
            raise ValueError(
                f"goals.schedule = {schedule!r} with world.distractor = {self.world.distractor!r}: "
                "the blocks' forgetting would mix in goals that see the distractor; set "
                "world.distractor = 'none' or goals.schedule = 'free'"
            )
        if self.interest.mode in ("regions", "oracle"):
            raise ValueError(
                f"goals.schedule = {schedule!r} with interest.mode = {self.interest.mode!r}: the schedule "
                "chooses among one block's goals, which that mode cannot (regions span blocks; a "
                "block may hold no learnable goal); set interest.mode = 'lp' or goals.schedule = 'free'"
            )

    def _check_goals_inside(self) -> None:
        inside = self.world.goals_inside
        if inside < 0:
            return
        if not self.world.active:
            raise ValueError(
                f"world.goals_inside = {inside} with world.distractor = 'none': no goal can see a "
                "distractor; choose a world.distractor or set world.goals_inside = -1"
            )
        if self.world.distractor != SCREEN:
            why = {
                "noisy-tv": "the plants standing in a noisy TV show through its tiles",
                "wind": "wind moves the plants a few mm and leaves the rest of the view as it is",
                "flicker": "a flickering light dims or brightens a view whose bed stays in sight",
            }[self.world.distractor]
            raise ValueError(
                f"world.goals_inside = {inside} places goals whose whole view is redrawn every sample; "
                f"with world.distractor = {self.world.distractor!r} none is ({why}): set "
                f"world.distractor = '{SCREEN}' or world.goals_inside = -1"
            )
        if self.simulator.kind != "live":
            raise ValueError(
                f"world.goals_inside = {inside} with simulator.kind = {self.simulator.kind!r}: the replay "
                "answers a view in world.variants recorded variants, the goal's own image among them, so "
                "its goals inside could be learnt; set simulator.kind = 'live' (every render a new draw)"
            )
        if inside > self.goals.count:
            raise ValueError(
                f"world.goals_inside = {inside} exceeds goals.count = {self.goals.count}; give at most "
                f"{self.goals.count}"
            )
        if self.goals.strategy != "dataset":
            raise ValueError(
                f"world.goals_inside = {inside} draws goals at random; goals.strategy = "
                f"{self.goals.strategy!r} places them by their codes: set goals.strategy = 'dataset' "
                "or world.goals_inside = -1"
            )


_TYPE_NAMES = {
    int: "an integer",
    float: "a number",
    str: "a string",
    bool: "a boolean (true or false)",
    list: "a list",
}


INDEX_KEYS = ("simulator.camera",)
"""String settings that also take a whole number: a camera index (``camera = 0`` is ``"0"``)."""


def _coerce(name: str, value: Any, default: Any) -> Any:
    """``value`` as the type of ``default``; ints are accepted for floats, and as the text of
    an index for :data:`INDEX_KEYS`."""
    kind = type(default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if name in INDEX_KEYS and type(value) is int and value >= 0:
        return str(value)
    if type(value) is not kind:
        raise ValueError(
            f"{name} = {value!r} is {_TYPE_NAMES.get(type(value), type(value).__name__)}; "
            f"it must be {_TYPE_NAMES.get(kind, kind.__name__)}"
        )
    return value


def _build(cls: type, values: dict, prefix: str) -> Any:
    defaults = cls()
    known = {f.name: f for f in fields(cls)}
    kwargs = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if key not in known:
            raise ValueError(f"unknown config key {name!r}; known keys here: {', '.join(known)}")
        default = getattr(defaults, key)
        if is_dataclass(default):
            if not isinstance(value, dict):
                raise ValueError(f"{name} must be a table ([{name}])")
            kwargs[key] = _build(type(default), value, f"{name}.")
        else:
            kwargs[key] = _coerce(name, value, default)
    return cls(**kwargs)


def config_from_dict(values: dict) -> RunConfig:
    """A validated :class:`RunConfig` from nested dicts (as TOML gives)."""
    return _build(RunConfig, values, "")


def shipped_presets() -> list[str]:
    """The names of the config presets in ``agent/configs``."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.toml"))


def resolve_config_path(name: str | Path) -> Path:
    """A path as given, or the shipped preset of that name (see :func:`shipped_presets`)."""
    path = Path(name)
    if path.is_file():
        return path
    shipped = CONFIG_DIR / f"{name}.toml"
    if shipped.is_file():
        return shipped
    presets = ", ".join(shipped_presets())
    raise FileNotFoundError(f"config {name} is neither a file nor a shipped preset ({presets})")


def load_config(name: str | Path, overrides: dict[str, Any] | None = None) -> RunConfig:
    """Read a TOML config (path or preset name) and apply dotted overrides like ``memory.p_em``."""
    path = resolve_config_path(name)
    try:
        values = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"config {path} is not valid TOML: {error}") from error
    try:
        config = config_from_dict(values)
    except ValueError as error:
        raise ValueError(f"config {path}: {error}") from error
    return with_overrides(config, overrides or {})


def with_overrides(config: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """A copy of ``config`` with dotted keys (``seed``, ``memory.mem_size``) replaced, validated."""
    values = to_dict(config)
    for dotted, value in overrides.items():
        *sections, key = dotted.split(".")
        table = values
        for section in sections:
            if not isinstance(table.get(section), dict):
                raise ValueError(
                    f"unknown config key {dotted!r}{_did_you_mean(dotted, values)}; "
                    f"sections: {', '.join(_sections())}"
                )
            table = table[section]
        if key not in table:
            hint = _did_you_mean(dotted, values)
            raise ValueError(f"unknown config key {dotted!r}{hint}; known keys here: {', '.join(table)}")
        table[key] = value
    return config_from_dict(values)


def _did_you_mean(dotted: str, values: dict) -> str:
    """`` (did you mean 'memory.mem_size'?)`` for the closest known dotted key, or nothing."""
    known = [
        f"{section}.{key}" if isinstance(table, dict) else section
        for section, table in values.items()
        for key in (table if isinstance(table, dict) else [None])
    ]
    match = difflib.get_close_matches(dotted, known, n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


def _sections() -> list[str]:
    return [f.name for f in fields(RunConfig) if is_dataclass(getattr(RunConfig(), f.name))]


def to_dict(config: Any) -> dict:
    """Nested dicts of a config dataclass."""
    values = {f.name: getattr(config, f.name) for f in fields(config)}
    return {name: to_dict(value) if is_dataclass(value) else value for name, value in values.items()}


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):  # JSON's escapes are TOML's, but for DEL, which TOML forbids raw
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    return repr(value)


def to_toml(config: RunConfig) -> str:
    """The resolved config as TOML that :func:`load_config` reads back to an equal config."""
    values = to_dict(config)
    lines = [f"{k} = {_toml_value(v)}" for k, v in values.items() if not isinstance(v, dict)]
    for section, table in values.items():
        if isinstance(table, dict):
            lines += ["", f"[{section}]", *(f"{k} = {_toml_value(v)}" for k, v in table.items())]
    return "\n".join(lines) + "\n"
