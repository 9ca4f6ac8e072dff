"""``lettuce-mj layout``: make, inspect and picture plant-bed layouts."""

from __future__ import annotations

from dataclasses import replace
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
import typer

from lettuce_mj.beds.layout import load_layout, save_layout
from lettuce_mj.beds.layout_generators import PlantMix, grid_layout, random_layout, rows_layout
from lettuce_mj.beds.plants import (
    AGE_DAYS_RANGE,
    DEFAULT_LOD,
    LEAF_COUNT_RANGE,
    LODS,
    RUFFLE_RANGE,
    SIZE_RANGE,
)
from lettuce_mj.beds.species import SPECIES
from lettuce_mj.cli.app import deprecated_alias
from lettuce_mj.files import atomic_write

app = typer.Typer(
    help="Plant-bed layouts: generate one (grid, crop rows, random), picture, export, list species.",
    no_args_is_help=True,
)


Lod = StrEnum("Lod", {name: name for name in LODS})  # type: ignore[misc]  # members from LODS
DEFAULT_LOD_CHOICE = Lod(DEFAULT_LOD)


class Kind(StrEnum):
    grid = "grid"
    rows = "rows"
    random = "random"


ForceAlias = Annotated[bool, typer.Option("--force", hidden=True, help="Deprecated: use --overwrite.")]


def _refuse_overwrite(path: Path, overwrite: bool, force: bool) -> None:
    if path.exists() and not deprecated_alias(overwrite, force, False, "--force", "--overwrite"):
        raise FileExistsError(f"{path} exists; pass --overwrite to replace it")


@app.command()
def new(
    output: Annotated[Path, typer.Option("--output", "-o", help="Layout JSON file to write.")],
    kind: Annotated[Kind, typer.Option(help="grid; rows (crop rows); random (Poisson disk).")] = Kind.rows,
    seed: Annotated[int, typer.Option(help="Seed of every random draw (species, ages, jitter, soil).")] = 0,
    species: Annotated[
        str, typer.Option(help="Comma-separated species to draw from; repeat one to draw it more often.")
    ] = "butterhead,romaine,oakleaf,brassica",
    age_min: Annotated[float, typer.Option(help="Youngest plant age, days.")] = 24.0,
    age_max: Annotated[float, typer.Option(help="Oldest plant age, days.")] = 34.0,
    size_min: Annotated[float, typer.Option(help="Smallest size factor (scales the canopy).")] = 0.85,
    size_max: Annotated[float, typer.Option(help="Largest size factor.")] = 1.1,
    columns: Annotated[int, typer.Option(help="grid: plants per row.")] = 5,
    rows: Annotated[int, typer.Option(help="grid and rows: number of rows.")] = 4,
    spacing_mm: Annotated[float, typer.Option(help="grid: distance between neighbours, mm.")] = 150.0,
    row_spacing_mm: Annotated[float, typer.Option(help="rows: distance between rows, mm.")] = 180.0,
    in_row_spacing_mm: Annotated[float, typer.Option(help="rows: plant spacing in a row, mm.")] = 150.0,
    jitter_mm: Annotated[float, typer.Option(help="rows: largest random shift of a plant, mm.")] = 10.0,
    gap_probability: Annotated[float, typer.Option(help="rows: chance that a plant is missing.")] = 0.1,
    count: Annotated[int, typer.Option(help="random: largest number of plants.")] = 25,
    min_spacing_mm: Annotated[float, typer.Option(help="random: closest two plants, mm.")] = 120.0,
    name: Annotated[str, typer.Option(help="Name stored in the layout (default: kind and seed).")] = "",
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace OUTPUT if it exists.")] = False,
    force: ForceAlias = False,
) -> None:
    """Generate a seeded layout and write it as JSON. Plants too big for the spacing are shrunk."""
    _refuse_overwrite(output, overwrite, force)
    mix = PlantMix(
        species=tuple(s.strip() for s in species.split(",") if s.strip()),
        age_days=(age_min, age_max),
        size=(size_min, size_max),
    )
    if kind is Kind.grid:
        layout = grid_layout(seed, columns, rows, spacing_mm, mix)
    elif kind is Kind.rows:
        layout = rows_layout(seed, rows, row_spacing_mm, in_row_spacing_mm, jitter_mm, gap_probability, mix)
    else:
        layout = random_layout(seed, count, min_spacing_mm, mix)
    save_layout(replace(layout, name=name) if name else layout, output)
    typer.echo(f"wrote {output}: {len(layout.plants)} plants ({kind.value}, seed {seed})")


@app.command()
def show(
    layout: Annotated[
        Path | None, typer.Argument(help="Layout JSON file; omitted: the default bed.", show_default=False)
    ] = None,
    output: Annotated[Path, typer.Option("--output", "-o", help="PNG to write.")] = Path("bed.png"),
    strip: Annotated[
        Path | None,
        typer.Option(help="Write the camera views here, not below the overview.", show_default=False),
    ] = None,
    size: Annotated[int, typer.Option(help="Overview width and height, pixels (64..1024).")] = 768,
    views: Annotated[int, typer.Option(help="Number of 64x64 camera views in the strip (1..12).")] = 6,
    camera_height_m: Annotated[float, typer.Option(help="Camera height over the bed, metres.")] = 0.4,
) -> None:
    """Render a top-down overview of the whole bed (gantry hidden) and a strip of camera views.

    The strip shows the 64x64 images the agent sees, in RGB (top row) and grayscale
    (bottom row), enlarged 3x; each view's camera footprint is outlined and numbered on the
    overview.
    """
    # Imported here: they load mujoco and a GL backend, which `new` and `species` do not need.
    from lettuce_mj.beds.bed import load_scene
    from lettuce_mj.beds.bed_picture import bed_picture, stacked

    if not 64 <= size <= 1024:
        raise ValueError(f"--size {size}: use 64..1024 pixels")
    if not 1 <= views <= 12:
        raise ValueError(f"--views {views}: use 1..12")
    scene = load_scene(layout, camera_height_m)
    overview, strip_image = bed_picture(scene, size, views, camera_height_m)
    if strip is None:
        _write_png(output, stacked(overview, strip_image))
    else:
        _write_png(output, overview)
        _write_png(strip, strip_image)
        typer.echo(f"wrote {strip}")
    typer.echo(f"wrote {output}: {len(scene.object_names)} plants, {scene.metadata['triangles']} triangles")


def _write_png(path: Path, image: np.ndarray) -> None:
    """Encode, then write to a temporary file and rename, so a failure leaves no partial PNG."""
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"could not encode {path} as PNG")
    atomic_write(path, lambda stream: stream.write(encoded.tobytes()))


@app.command()
def check(layout: Annotated[Path, typer.Argument(help="Layout JSON file to validate.")]) -> None:
    """Validate a layout file; print a summary, or the first problem (exit status 2)."""
    loaded = load_layout(layout)
    counts = {s: sum(p.species == s for p in loaded.plants) for s in SPECIES}
    summary = ", ".join(f"{n} {s}" for s, n in counts.items() if n)
    typer.echo(f"{layout}: valid, {len(loaded.plants)} plants ({summary or 'none'})")


@app.command("export")
def export(
    layout: Annotated[Path, typer.Argument(help="Layout JSON file.")],
    output: Annotated[
        Path,
        typer.Option(
            "--output", "-o", help="bed.glb (glTF binary, +Y up), bed.ply, or bed.sdf (Gazebo world)."
        ),
    ],
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing output file.")] = False,
    force: ForceAlias = False,
    lod: Annotated[
        Lod, typer.Option(help="Plant detail: gantry (coarse, top faces only) up to high (any view).")
    ] = DEFAULT_LOD_CHOICE,
) -> None:
    """Export the bed's plants and soil for Blender, Gazebo, Isaac and other 3D tools: GLB (+Y up),
    PLY, or an SDF world for Gazebo over OBJ meshes (z up)."""
    from lettuce_mj.beds.bed_export import export_bed

    loaded = load_layout(layout)
    _refuse_overwrite(output, overwrite, force)
    export_bed(loaded, output, lod.value)
    typer.echo(f"wrote {len(loaded.plants)} plants and the soil to {output}")


@app.command("species")
def species_list() -> None:
    """List the plant species and the parameter ranges a layout accepts."""
    for name, info in SPECIES.items():
        typer.echo(f"{name:<11} {info.description}")
        typer.echo(
            f"{'':<11} mature diameter {info.max_diameter_mm:g} mm at size 1, ~{info.maturity_days:g} days, "
            f"up to {info.max_leaves} leaves"
        )
    typer.echo(
        f"\nparameters: age_days {AGE_DAYS_RANGE[0]:g}..{AGE_DAYS_RANGE[1]:g}, "
        f"size {SIZE_RANGE[0]:g}..{SIZE_RANGE[1]:g}, ruffle {RUFFLE_RANGE[0]:g}..{RUFFLE_RANGE[1]:g}, "
        f"leaf_count {LEAF_COUNT_RANGE[0]}..{LEAF_COUNT_RANGE[1]} (default: from age), "
        "color [r, g, b] in 0..1 (default: the species' colour); see docs/layouts.md"
    )
