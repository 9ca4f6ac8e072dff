"""``lettuce-mj grbl``: the simulated gantry behind a Grbl v1.1 serial port (and TCP, and HTTP)."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Annotated

import typer

from lettuce_mj.cli.app import image_size as parse_image_size

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""What stops the emulator cleanly (its handlers are restored when it stops)."""


def _address(option: str, text: str | None) -> tuple[str, int] | None:
    """``HOST:PORT`` or ``PORT`` (on 127.0.0.1) -> (host, port)."""
    if text is None:
        return None
    host, _, port = text.rpartition(":")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{option} {text!r}: give PORT or HOST:PORT, e.g. {option} 127.0.0.1:8080")
    return host or "127.0.0.1", int(port)


def grbl(
    port: Annotated[
        Path | None,
        typer.Option("--port", "-p", help="Also reach the pseudo-terminal at this path (a symbolic link)."),
    ] = None,
    layout: Annotated[
        Path | None,
        typer.Option("--layout", "-l", help="Layout JSON file; the shipped default bed if omitted."),
    ] = None,
    realtime_factor: Annotated[
        float, typer.Option("--realtime-factor", "-r", help="Simulated seconds per wall-clock second.")
    ] = 1.0,
    tcp: Annotated[str | None, typer.Option(help="Also serve the serial line on TCP at HOST:PORT.")] = None,
    camera: Annotated[
        str | None,
        typer.Option(
            help="Serve the camera over HTTP at HOST:PORT: /stream.mjpg (MJPEG, what the driver's "
            "--camera takes), /image.png and /state.json."
        ),
    ] = None,
    image_size: Annotated[str, typer.Option(help="Camera image size for --camera: N or HxW.")] = "480x640",
) -> None:
    """Run a Grbl v1.1 emulator of the gantry: open the printed serial port (115200 baud, any
    serial library) and send G-code as to the real X-Carve. Stops on Ctrl-C or SIGTERM."""
    from lettuce_mj.grbl.server import GrblServer, ServerConfig

    if not 0 < realtime_factor < float("inf"):
        raise ValueError(f"--realtime-factor {realtime_factor:g}: give a number > 0 (1 = wall-clock speed)")
    config = ServerConfig(
        realtime_factor=realtime_factor,
        port_link=port,
        tcp=_address("--tcp", tcp),
        camera=_address("--camera", camera),
        image_size=parse_image_size(image_size),
    )
    if layout is not None and not layout.is_file():
        raise FileNotFoundError(f"--layout {layout} does not exist; give a layout JSON file")
    from lettuce_mj.beds.bed import load_scene

    server = GrblServer(load_scene(layout), config)
    try:
        typer.echo(f"serial: {server.pty.path}" + (f" (also at {port})" if port else ""))
        if server.tcp:
            typer.echo(f"tcp: {server.tcp.address[0]}:{server.tcp.address[1]}")
        if server.camera:
            host, number = server.camera.address
            base = f"http://{host}:{number}"
            typer.echo(
                f"camera: {base}/stream.mjpg (the driver's --camera; also {base}/image.png, /state.json)"
            )
        typer.echo(f"ready, real-time factor {realtime_factor:g}")
        previous = {signum: signal.signal(signum, lambda *_: server.stop()) for signum in STOP_SIGNALS}
        try:
            server.serve()
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
    finally:
        server.close()
