"""Plant-bed layouts: a versioned JSON schema and strict validation (generators: layout_generators).

A layout lists the bed, its soil and lighting, the plants (species, growth parameters,
seed, position in mm on the bed, rotation) and, optionally, distractors: parts of the bed
that change before every camera sample (a noisy TV, wind, a flickering light; built by
lettuce_mj.beds.distractors, drawn by lettuce_mj.sim.distractor_draws). The schema is documented in
``docs/layouts.md``; :data:`SCHEMA_VERSION` is written into every file. Loading checks
every field and raises :class:`LayoutError` naming the offending plant index and field.

Positions are gantry workspace millimetres (the workspace spans 0..750 mm on x and y).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from lettuce_mj.beds.plants import (
    AGE_DAYS_RANGE,
    LEAF_COUNT_RANGE,
    RUFFLE_RANGE,
    SIZE_RANGE,
    SPECIES,
    PlantParams,
    canopy_radius_mm,
)
from lettuce_mj.files import atomic_write

SCHEMA_NAME = "lettuce-mj/layout"
SCHEMA_VERSION = 1


class LayoutError(ValueError):
    """A layout that does not follow the schema; the message names the field at fault."""


MAX_BED_SIDE_MM = 100_000.0  # 100 m: past ~180 m MuJoCo refuses the overview camera's field of view


@dataclass(frozen=True)
class Bed:
    """The soil rectangle, in workspace mm. The default extends past the 0..750 mm workspace
    by more than half a camera footprint, so images taken at the workspace edge see soil."""

    center_mm: tuple[float, float] = (375.0, 375.0)
    size_mm: tuple[float, float] = (1150.0, 1150.0)

    def contains(self, x_mm: float, y_mm: float) -> bool:
        (cx, cy), (w, h) = self.center_mm, self.size_mm
        return abs(x_mm - cx) <= w / 2 and abs(y_mm - cy) <= h / 2


@dataclass(frozen=True)
class Soil:
    """Procedural soil texture: base colour (RGB 0..1), clod contrast, pebble density, seed."""

    color: tuple[float, float, float] = (0.34, 0.24, 0.16)
    roughness: float = 0.5  # contrast of the clod pattern, 0 (flat colour) .. 1
    pebbles: float = 0.3  # density of light pebbles, 0 .. 1
    seed: int = 0


@dataclass(frozen=True)
class Lighting:
    """The directional sun: direction it shines along (world, z up) and diffuse intensity."""

    direction: tuple[float, float, float] = (0.3, 0.2, -1.0)
    intensity: float = 0.6
    ambient: float = 0.35  # headlight ambient level


@dataclass(frozen=True)
class Plant:
    """One plant: its growth parameters plus where it stands (mm) and its rotation (deg)."""

    species: str
    x_mm: float
    y_mm: float
    seed: int = 0
    rotation_deg: float = 0.0
    age_days: float = 35.0
    leaf_count: int | None = None
    size: float = 1.0
    ruffle: float | None = None
    color: tuple[float, float, float] | None = None

    @property
    def params(self) -> PlantParams:
        return PlantParams(
            species=self.species,
            seed=self.seed,
            age_days=self.age_days,
            leaf_count=self.leaf_count,
            size=self.size,
            ruffle=self.ruffle,
            color=self.color,
        )

    @property
    def radius_mm(self) -> float:
        return canopy_radius_mm(self.params)


DISTRACTOR_KINDS = ("noisy-tv", "wind", "flicker")
DISTRACTOR_PARAMS = {
    "noisy-tv": ("tiles",),
    "wind": ("shift_mm", "turn_deg"),
    "flicker": ("intensity", "height_mm"),
}
"""The parameters each kind of distractor takes besides ``kind`` and ``region_mm``."""
MAX_FLICKER_LIGHTS = 6  # OpenGL's fixed-function lighting has 8, the sun and the headlight use 2


@dataclass(frozen=True)
class Distractor:
    """Part of the bed redrawn before every camera sample, inside ``region_mm`` = (x0, y0, x1, y1).

    ``noisy-tv``: ``tiles`` x ``tiles`` coloured tiles on the soil, each a new colour every
    sample. ``wind``: the plants standing in the region shift by up to ``shift_mm`` on x and y
    and turn by up to ``turn_deg``. ``flicker``: a spotlight ``height_mm`` over the region's
    centre lights the largest circle inside it with an intensity drawn from ``intensity``
    (negative values take light away: the sun and headlight already saturate the soil).
    """

    kind: str
    region_mm: tuple[float, float, float, float]
    tiles: int = 8
    shift_mm: float = 4.0
    turn_deg: float = 5.0
    intensity: tuple[float, float] = (-1.0, 0.5)
    height_mm: float = 600.0

    def to_dict(self) -> dict[str, Any]:
        own = {name: getattr(self, name) for name in DISTRACTOR_PARAMS[self.kind]}
        return _as_json({"kind": self.kind, "region_mm": self.region_mm} | own)


@dataclass(frozen=True)
class Layout:
    """A whole bed. ``allow_overlap`` lets plant canopies intersect."""

    plants: tuple[Plant, ...] = ()
    bed: Bed = field(default_factory=Bed)
    soil: Soil = field(default_factory=Soil)
    lighting: Lighting = field(default_factory=Lighting)
    allow_overlap: bool = False
    name: str = ""
    distractors: tuple[Distractor, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        document = {
            "schema": SCHEMA_NAME,
            "version": SCHEMA_VERSION,
            "name": self.name,
            "allow_overlap": self.allow_overlap,
            "bed": _as_json(asdict(self.bed)),
            "soil": _as_json(asdict(self.soil)),
            "lighting": _as_json(asdict(self.lighting)),
            "plants": [_as_json(asdict(p)) for p in self.plants],
        }
        if self.distractors:  # a bed without them writes the same file as before they existed
            document["distractors"] = [d.to_dict() for d in self.distractors]
        return document


def _as_json(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _as_json(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_as_json(v) for v in value]
    return value


# --- validation -------------------------------------------------------------------------


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _number(where: str, value: Any, low: float | None = None, high: float | None = None) -> float:
    if not _is_number(value):
        raise LayoutError(f"{where}: expected a finite number, got {value!r}")
    if low is not None and value < low or high is not None and value > high:
        bounds = f"[{low:g}, {high:g}]" if high is not None else f">= {low:g}"
        raise LayoutError(f"{where}: {value!r} is outside {bounds}")
    return float(value)


def _integer(where: str, value: Any, low: int | None = None, high: int | None = None) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        raise LayoutError(f"{where}: expected an integer, got {value!r}")
    _number(where, value, low, high)
    return value


def _vector(
    where: str, value: Any, length: int, low: float | None = None, high: float | None = None
) -> tuple:
    if not isinstance(value, list | tuple) or len(value) != length:
        raise LayoutError(f"{where}: expected a list of {length} numbers, got {value!r}")
    return tuple(_number(f"{where}[{i}]", v, low, high) for i, v in enumerate(value))


def _check_keys(where: str, data: Any, allowed: set[str], required: set[str]) -> None:
    if not isinstance(data, dict):
        raise LayoutError(f"{where}: expected an object, got {type(data).__name__}")
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise LayoutError(f"{where}: unknown key {unknown[0]!r}; allowed keys: {', '.join(sorted(allowed))}")
    missing = sorted(required - set(data))
    if missing:
        raise LayoutError(f"{where}: missing required key {missing[0]!r}")


def _section(cls: type, where: str, data: Any, checks: dict[str, Any]) -> Any:
    names = {f.name for f in fields(cls)}
    _check_keys(where, data, names, set())
    return cls(**{k: checks[k](f"{where}.{k}", v) for k, v in data.items()})


def _unless_none(check: Callable[[str, Any], Any]) -> Callable[[str, Any], Any]:
    """``check`` for a field that may also be null (left to its default)."""
    return lambda where, value: None if value is None else check(where, value)


def _parse_plant(index: int, data: Any, bed: Bed) -> Plant:
    where = f"plants[{index}]"
    names = {f.name for f in fields(Plant)}
    _check_keys(where, data, names, {"species", "x_mm", "y_mm"})
    species = data["species"]
    if not isinstance(species, str) or species not in SPECIES:
        raise LayoutError(f"{where}.species: unknown species {species!r}; known: {', '.join(SPECIES)}")
    optional = {
        "leaf_count": lambda w, v: _integer(w, v, *LEAF_COUNT_RANGE),
        "ruffle": lambda w, v: _number(w, v, *RUFFLE_RANGE),
        "color": lambda w, v: _vector(w, v, 3, 0.0, 1.0),
    }
    checks: dict[str, Callable[[str, Any], Any]] = {
        "x_mm": lambda w, v: _number(w, v),
        "y_mm": lambda w, v: _number(w, v),
        "seed": lambda w, v: _integer(w, v, 0),
        "rotation_deg": lambda w, v: _number(w, v),
        "age_days": lambda w, v: _number(w, v, *AGE_DAYS_RANGE),
        "size": lambda w, v: _number(w, v, *SIZE_RANGE),
        **{k: _unless_none(check) for k, check in optional.items()},
    }
    values = {k: checks[k](f"{where}.{k}", v) for k, v in data.items() if k != "species"}
    plant = Plant(species=species, **values)
    if not bed.contains(plant.x_mm, plant.y_mm):
        raise LayoutError(
            f"{where}.x_mm/y_mm: position ({plant.x_mm:g}, {plant.y_mm:g}) mm is outside the bed "
            f"(centre {bed.center_mm}, size {bed.size_mm} mm)"
        )
    return plant


def _interval(where: str, value: Any) -> tuple[float, float]:
    low, high = _vector(where, value, 2, -2.0, 2.0)
    if low > high:
        raise LayoutError(f"{where}: {list(value)!r} is not [low, high] with low <= high")
    return low, high


_DISTRACTOR_CHECKS: dict[str, Callable[[str, Any], Any]] = {
    "tiles": lambda w, v: _integer(w, v, 1, 32),
    "shift_mm": lambda w, v: _number(w, v, 0.0, 5.0),  # within the view culler's margin
    "turn_deg": lambda w, v: _number(w, v, 0.0, 5.0),
    "intensity": _interval,
    "height_mm": lambda w, v: _number(w, v, 200.0, 5000.0),
}


def _parse_distractor(index: int, data: Any, bed: Bed) -> Distractor:
    where = f"distractors[{index}]"
    _check_keys(where, data, set(data) if isinstance(data, dict) else set(), {"kind", "region_mm"})
    kind = data["kind"]
    if not isinstance(kind, str) or kind not in DISTRACTOR_KINDS:
        raise LayoutError(f"{where}.kind: unknown kind {kind!r}; known: {', '.join(DISTRACTOR_KINDS)}")
    own = DISTRACTOR_PARAMS[kind]  # the keys this kind takes; another kind's are unknown here
    _check_keys(where, data, {"kind", "region_mm", *own}, set())
    x0, y0, x1, y1 = region = _vector(f"{where}.region_mm", data["region_mm"], 4)
    if not (x0 < x1 and y0 < y1):
        raise LayoutError(
            f"{where}.region_mm: {list(region)} is an empty region; give [x0, y0, x1, y1] with "
            "x0 < x1 and y0 < y1"
        )
    if not (bed.contains(x0, y0) and bed.contains(x1, y1)):
        raise LayoutError(
            f"{where}.region_mm: {list(region)} mm leaves the bed (centre {bed.center_mm}, size "
            f"{bed.size_mm} mm); keep the region on the soil"
        )
    values = {k: _DISTRACTOR_CHECKS[k](f"{where}.{k}", data[k]) for k in own if k in data}
    return Distractor(kind, region, **values)


def _parse_distractors(data: Any, bed: Bed) -> tuple[Distractor, ...]:
    if not isinstance(data, list):
        raise LayoutError(f"layout.distractors: expected a list, got {type(data).__name__}")
    distractors = tuple(_parse_distractor(i, d, bed) for i, d in enumerate(data))
    if sum(d.kind == "flicker" for d in distractors) > MAX_FLICKER_LIGHTS:
        raise LayoutError(
            f"layout.distractors: more than {MAX_FLICKER_LIGHTS} flicker lights; the renderer "
            "lights a scene with at most 8 (the sun and the headlight among them)"
        )
    return distractors


def check_overlaps(plants: tuple[Plant, ...]) -> None:
    """Raise LayoutError for the first pair of plants whose canopy circles intersect.

    Candidate pairs come from a k-d tree (within twice the largest radius), so a bed of
    hundreds of thousands of plants is checked in memory proportional to its size.
    """
    if len(plants) < 2:
        return
    from scipy.spatial import cKDTree  # here: scipy takes a second to import, most commands need none

    xy = np.array([(p.x_mm, p.y_mm) for p in plants])
    radius = np.array([p.radius_mm for p in plants])
    pairs = cKDTree(xy).query_pairs(2 * radius.max(), output_type="ndarray")
    i, j = pairs.min(axis=1), pairs.max(axis=1)
    distance = np.hypot(*(xy[i] - xy[j]).T)
    clash = np.flatnonzero(distance < radius[i] + radius[j])
    if clash.size:
        first = clash[np.lexsort((j[clash], i[clash]))[0]]
        a, b = int(i[first]), int(j[first])
        raise LayoutError(
            f"plants[{b}].x_mm/y_mm: canopy (radius {radius[b]:.0f} mm) overlaps plants[{a}] "
            f"(radius {radius[a]:.0f} mm, {distance[first]:.0f} mm apart); move them apart, make them "
            "younger or smaller, or set allow_overlap: true"
        )


def layout_from_dict(data: Any) -> Layout:
    """Validate a parsed JSON document and return the :class:`Layout` it describes."""
    top = {"schema", "version", "name", "allow_overlap", "bed", "soil", "lighting", "plants", "distractors"}
    _check_keys("layout", data, top, {"schema", "version", "plants"})
    if data["schema"] != SCHEMA_NAME:
        raise LayoutError(f"layout.schema: expected {SCHEMA_NAME!r}, got {data['schema']!r}")
    if type(data["version"]) is not int or data["version"] != SCHEMA_VERSION:  # not true, not 1.0
        raise LayoutError(
            f"layout.version: this lettuce-mj reads version {SCHEMA_VERSION}, "
            f"the file has {data['version']!r}"
        )
    name = data.get("name", "")
    if not isinstance(name, str):
        raise LayoutError(f"layout.name: expected a string, got {name!r}")
    allow_overlap = data.get("allow_overlap", False)
    if not isinstance(allow_overlap, bool):
        raise LayoutError(f"layout.allow_overlap: expected true or false, got {allow_overlap!r}")
    bed = _section(
        Bed,
        "bed",
        data.get("bed", {}),
        {
            "center_mm": lambda w, v: _vector(w, v, 2),
            "size_mm": lambda w, v: _vector(w, v, 2, 1.0, MAX_BED_SIDE_MM),
        },
    )
    soil = _section(
        Soil,
        "soil",
        data.get("soil", {}),
        {
            "color": lambda w, v: _vector(w, v, 3, 0.0, 1.0),
            "roughness": lambda w, v: _number(w, v, 0.0, 1.0),
            "pebbles": lambda w, v: _number(w, v, 0.0, 1.0),
            "seed": lambda w, v: _integer(w, v, 0),
        },
    )
    lighting = _section(
        Lighting,
        "lighting",
        data.get("lighting", {}),
        {
            "direction": lambda w, v: _vector(w, v, 3),
            "intensity": lambda w, v: _number(w, v, 0.0, 2.0),
            "ambient": lambda w, v: _number(w, v, 0.0, 1.0),
        },
    )
    if not any(lighting.direction):
        raise LayoutError("lighting.direction: must not be the zero vector")
    if not isinstance(data["plants"], list):
        raise LayoutError(f"layout.plants: expected a list, got {type(data['plants']).__name__}")
    plants = tuple(_parse_plant(i, p, bed) for i, p in enumerate(data["plants"]))
    if not allow_overlap:
        check_overlaps(plants)
    distractors = _parse_distractors(data.get("distractors", []), bed)
    return Layout(plants, bed, soil, lighting, allow_overlap, name, distractors)


def validate(layout: Layout) -> Layout:
    """Check a layout built in Python the way a loaded file is checked."""
    return layout_from_dict(json.loads(json.dumps(layout.to_dict())))


def load_layout(path: str | Path) -> Layout:
    """Read and validate a layout file."""
    path = Path(path)
    if path.is_dir():
        raise LayoutError(f"{path} is a folder; give the path of a layout .json file")
    if not path.is_file():
        raise LayoutError(
            f"layout file {path} does not exist; make one with `lettuce-mj layout new -o {path.name}`"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as error:
        raise LayoutError(f"{path}: not a UTF-8 text file ({error}); a layout is JSON text") from error
    except json.JSONDecodeError as error:
        raise LayoutError(f"{path}: not valid JSON ({error})") from error
    try:
        return layout_from_dict(data)
    except LayoutError as error:
        raise LayoutError(f"{path}: {error}") from None


def format_layout(layout: Layout) -> str:
    """The layout's JSON text: one line per section and per plant, so diffs stay readable."""
    document = layout.to_dict()
    plants = document.pop("plants")
    lines = [f"  {json.dumps(key)}: {json.dumps(value)}," for key, value in document.items()]
    rows = ",\n".join(f"    {json.dumps(plant)}" for plant in plants)
    lines.append(f'  "plants": [\n{rows}\n  ]' if plants else '  "plants": []')
    return "{\n" + "\n".join(lines) + "\n}\n"


def save_layout(layout: Layout, path: str | Path) -> Path:
    """Validate and write ``layout`` as JSON, atomically (temporary file, then rename)."""
    validate(layout)
    text = format_layout(layout)
    return atomic_write(path, lambda stream: stream.write(text.encode()))


# --- generators ---------------------------------------------------------------------------
