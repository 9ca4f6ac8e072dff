"""``lettuce-mj view``: a layout or a scan store as a rerun recording."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lettuce_mj.viewing.sink_options import BIND_HELP, LOOPBACK, SINK_HELP


def view(
    target: Annotated[Path, typer.Argument(help="A layout JSON file, or a scan store folder (bed.zarr).")],
    rerun: Annotated[str, typer.Option("--rerun", help=SINK_HELP)] = "spawn",
    rerun_bind: Annotated[str, typer.Option("--rerun-bind", help=BIND_HELP)] = LOOPBACK,
    channels: Annotated[
        str, typer.Option("--channels", "-c", help="Scans: comma-separated channels to show (gray, rgb...).")
    ] = "gray",
) -> None:
    """Show a layout (the bed in 3D with its plants, the camera's view from the bed centre) or a
    scan (the bed, every grid position, and the gantry and its images scrubbable on the 'sample'
    timeline) in rerun."""
    from lettuce_mj.viewing.rerun_sink import parse_sink  # rerun takes a second to import

    sink = parse_sink(rerun, rerun_bind)
    if target.is_dir():
        from lettuce_mj.datasets.dataset import open_dataset
        from lettuce_mj.viewing.recording import check_scan_channels

        dataset = open_dataset(target)
        wanted = tuple(c.strip() for c in channels.split(",") if c.strip())
        check_scan_channels(dataset, wanted)
    elif target.is_file():
        from lettuce_mj.beds.bed import load_scene

        scene = load_scene(target)
    else:
        raise FileNotFoundError(f"{target} does not exist; give a layout JSON file or a scan store folder")

    from lettuce_mj.viewing.recording import record_layout, record_scan, scene_blueprint
    from lettuce_mj.viewing.rerun_sink import open_recording

    with open_recording(sink, "lettuce-mj", scene_blueprint()) as recording:
        if target.is_dir():
            record_scan(recording, dataset, wanted)
        else:
            record_layout(recording, scene)
    typer.echo(f"rerun: {target} -> {sink}")
