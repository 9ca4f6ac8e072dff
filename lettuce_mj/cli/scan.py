"""``lettuce-mj scan``: scan a layout into a dataset store, verify it, export it, import photos."""

from __future__ import annotations

import os
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from lettuce_mj.cli.app import RayAddressOption, UseRayOption, deprecated_alias, image_size
from lettuce_mj.datasets.photo_size import MAX_PIXELS

app = typer.Typer(
    help="Grid scans of a layout: render the camera at every grid point into a Zarr store, "
    "check a store, export it as the original dataset's image folder, import recorded photos.",
    no_args_is_help=True,
)


class ExportFormat(StrEnum):
    folder = "folder"


@app.command("run")
def run(
    output: Annotated[Path, typer.Argument(help="Folder of the Zarr store to write (e.g. bed.zarr).")],
    layout: Annotated[
        Path | None,
        typer.Option("--layout", "-l", help="Layout JSON file; the shipped default bed if omitted."),
    ] = None,
    spacing_mm: Annotated[float, typer.Option("--spacing", help="Grid spacing, mm.")] = 5.0,
    low_mm: Annotated[float, typer.Option("--low", help="First grid coordinate on x (and y), mm.")] = 0.0,
    high_mm: Annotated[
        float, typer.Option("--high", help="Last grid coordinate on x (and y), mm (past 750, up to the bed).")
    ] = 785.0,
    y_low_mm: Annotated[
        float | None, typer.Option("--y-low", help="First grid coordinate on y, mm. Default: --low.")
    ] = None,
    y_high_mm: Annotated[
        float | None, typer.Option("--y-high", help="Last grid coordinate on y, mm. Default: --high.")
    ] = None,
    channels: Annotated[
        str, typer.Option("--channels", "-c", help="Comma-separated: gray, rgb, depth, segmentation.")
    ] = "gray",
    gray_size: Annotated[str, typer.Option(help="Gray, depth and segmentation image size: N or HxW.")] = "64",
    rgb_size: Annotated[str, typer.Option(help="RGB image size: N or HxW.")] = "256",
    camera_height_m: Annotated[
        float, typer.Option("--camera-height-m", help="Camera above the bed, m.")
    ] = 0.4,
    camera_height_alias: Annotated[
        float, typer.Option("--camera-height", hidden=True, help="Deprecated: use --camera-height-m.")
    ] = 0.4,
    z_mm: Annotated[
        float,
        typer.Option("--z", help="Z carriage height from home, mm (negative: lowered, a narrower view)."),
    ] = 0.0,
    workers: Annotated[
        int, typer.Option("--workers", "-j", help="Render processes (1: this process). Default: all cores.")
    ] = os.cpu_count() or 1,
    ray: UseRayOption = False,
    ray_address: RayAddressOption = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue an interrupted scan in OUTPUT.")] = False,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace the scan store at OUTPUT.")] = False,
    chunk_len: Annotated[
        int | None,
        typer.Option(help="Positions per chunk (unit of work and resume); default: ~8 MiB chunks."),
    ] = None,
    progress: Annotated[bool, typer.Option(help="Show a progress bar with rate and ETA.")] = True,
    grbl: Annotated[
        str | None,
        typer.Option(
            "--grbl",
            help="Scan the real bed instead: the Grbl gantry at this serial device or socket://HOST:PORT.",
        ),
    ] = None,
    camera: Annotated[
        str | None,
        typer.Option(help="With --grbl: the camera, a device index, video file or stream URL (MJPEG)."),
    ] = None,
    machine_space: Annotated[
        str,
        typer.Option(
            help="With --grbl: MPos after homing: auto (from $I and $23), negative (stock Grbl) "
            "or positive (HOMING_FORCE_SET_ORIGIN homing low, and the emulator)."
        ),
    ] = "auto",
    camera_crop: Annotated[
        str, typer.Option(help="With --grbl: X,Y,WIDTH,HEIGHT of the frame to keep, in pixels.")
    ] = "",
) -> None:
    """Render the camera at every grid point of a layout and store the images with their positions.

    Default: gray 64x64 every 5 mm over 0..785 mm (158 x 158 = 24,964 images); --y-low and
    --y-high give y an extent of its own (a rectangular grid). Stop it
    at any time (Ctrl-C, or a killed process) and rerun it with --resume. With --grbl and
    --camera, the real gantry visits the grid and its camera's gray images are stored; a
    resumed one shoots at the machine positions it began with, whatever the work offset is now.
    """
    from lettuce_mj.datasets.grid import Grid

    grid = Grid(spacing_mm, low_mm, high_mm, y_low_mm, y_high_mm)
    if grbl is not None or camera is not None:
        if layout is not None or z_mm != 0 or ray or ray_address is not None:
            raise ValueError("--grbl scans the real bed: --layout, --z and --ray are for rendered scans")
        from lettuce_mj.gantry_driver.scan import scan_with_options

        scanned = scan_with_options(
            output,
            grid,
            port=grbl,
            camera=camera,
            machine_space=machine_space,
            crop=camera_crop,
            channels=channels,
            gray_size=image_size(gray_size),
            chunk_len=chunk_len,
            resume=resume,
            overwrite=overwrite,
            progress=progress,
        )
        typer.echo(f"wrote {len(scanned)} positions (gray, shot through {grbl}) to {output}")
        return
    camera_height_m = deprecated_alias(
        camera_height_m, camera_height_alias, 0.4, "--camera-height", "--camera-height-m"
    )
    from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan

    config = ScanConfig(
        grid=grid,
        channels=tuple(c.strip() for c in channels.split(",") if c.strip()),
        gray_size=image_size(gray_size),
        rgb_size=image_size(rgb_size),
        camera_height_m=camera_height_m,
        z_mm=z_mm,
        chunk_len=chunk_len,
    )
    dataset = scan(
        output,
        SceneSource.from_file(layout),
        config,
        workers=workers,
        use_ray=ray or ray_address is not None,
        ray_address=ray_address,
        resume=resume,
        overwrite=overwrite,
        progress=progress,
    )
    typer.echo(f"wrote {len(dataset)} positions ({', '.join(dataset.channels)}) to {output}")


@app.command("verify")
def verify(path: Annotated[Path, typer.Argument(help="Scan store to check.")]) -> None:
    """Check that a scan finished and that every chunk is present, readable and on the grid."""
    from lettuce_mj.datasets.dataset import verify_dataset

    typer.echo(f"{path}: {verify_dataset(path)}")


@app.command("export")
def export(
    path: Annotated[Path, typer.Argument(help="Finished scan store to export.")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder to create.")],
    format: Annotated[
        ExportFormat,
        typer.Option("--format", help="folder: one x{XXX}_y{YYY}.jpeg per position, as the original."),
    ] = ExportFormat.folder,
    quality: Annotated[int, typer.Option(help="JPEG quality, 0..100.")] = 95,
    image_format: Annotated[
        str,
        typer.Option(
            "--image-format",
            help="jpeg (the original's files) or png (lossless: import gives the store back).",
        ),
    ] = "jpeg",
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace an earlier export at OUTPUT.")
    ] = False,
    channel: Annotated[
        str,
        typer.Option("--channel", help="gray, rgb, or depth (16-bit PNG in mm: with --image-format png)."),
    ] = "gray",
    progress: Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")] = True,
) -> None:
    """Export a scan's images (gray by default) as the original dataset's image folder."""
    from lettuce_mj.datasets.export import export_folder

    export_folder(
        path,
        output,
        quality=quality,
        overwrite=overwrite,
        progress=progress,
        image_format=image_format,
        channel=channel,
    )
    typer.echo(f"exported {path} to {output} ({format.value})")


@app.command("import")
def import_photos(
    folder: Annotated[
        Path,
        typer.Argument(
            help="Folder of photos named x{XXX}_y{YYY}.jpeg (.jpg, .png; mm), or any names with --positions."
        ),
    ],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="Folder of the Zarr store to write (e.g. photos.zarr).")
    ],
    positions: Annotated[
        Path | None,
        typer.Option(
            "--positions", help="CSV of file,x,y rows (mm; files relative to FOLDER) placing the photos."
        ),
    ] = None,
    channels: Annotated[
        str | None,
        typer.Option(
            "--channels",
            "-c",
            help="gray, or gray,rgb. Default: gray,rgb for colour photos, gray for gray ones.",
        ),
    ] = None,
    gray_size: Annotated[str, typer.Option(help="Gray image size in the store: N or HxW.")] = "64",
    rgb_size: Annotated[str, typer.Option(help="RGB image size in the store: N or HxW.")] = "256",
    tolerance_mm: Annotated[
        float, typer.Option("--tolerance-mm", help="How far a position may be from its grid point, mm.")
    ] = 0.01,
    camera_height_m: Annotated[
        float | None,
        typer.Option(
            "--camera-height-m", help="Camera above the bed when the photos were taken, m (recorded)."
        ),
    ] = None,
    max_pixels: Annotated[
        int,
        typer.Option(
            "--max-pixels",
            help="The most pixels a photo may have (read from its header before it is decoded).",
        ),
    ] = MAX_PIXELS,
    mixed_sizes: Annotated[
        bool, typer.Option("--mixed-sizes", help="Accept photos of several sizes (default: one size).")
    ] = False,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace the scan store at OUTPUT.")] = False,
    progress: Annotated[bool, typer.Option(help="Show a progress bar with rate and ETA.")] = True,
) -> None:
    """Import photos taken on a grid (e.g. by the robot) into a scan store for replay and the agent.

    The positions must form a complete grid with one spacing on x and y (its extents on x and
    y may differ); the spacing and extents are inferred and recorded.
    Photos are resized to the store's sizes; colour photos give gray (BT.601 luma) and rgb.
    Only PNG and JPEG files inside FOLDER are read (no links or CSV paths out of it).
    """
    from lettuce_mj.datasets.import_photos import import_photos as import_folder

    dataset = import_folder(
        folder,
        output,
        positions_csv=positions,
        channels=None if channels is None else tuple(c.strip() for c in channels.split(",") if c.strip()),
        gray_size=image_size(gray_size),
        rgb_size=image_size(rgb_size),
        tolerance_mm=tolerance_mm,
        camera_height_m=camera_height_m,
        max_pixels=max_pixels,
        mixed_sizes=mixed_sizes,
        overwrite=overwrite,
        progress=progress,
    )
    grid = dataset.grid
    (ny, nx), (x_low, x_high), (y_low, y_high) = grid.shape, grid.x_extent_mm, grid.y_extent_mm
    typer.echo(
        f"imported {len(dataset)} photos ({', '.join(dataset.channels)}) on a {grid.spacing_mm:g} mm grid, "
        f"{nx} x {ny} (x by y) over x {x_low:g}..{x_high:g} mm and y {y_low:g}..{y_high:g} mm, to {output}"
    )
