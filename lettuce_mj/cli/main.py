"""``lettuce-mj``: the simulator's command line (scenes, layouts, scans, viewers)."""

from __future__ import annotations

import typer

from lettuce_mj.cli import grbl as cli_grbl
from lettuce_mj.cli import layout as cli_layout
from lettuce_mj.cli import scan as cli_scan
from lettuce_mj.cli import view as cli_view
from lettuce_mj.cli.app import run_app

app = typer.Typer(
    help="Simulate the LettuceThink camera gantry: render beds, build layouts, scan datasets.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
app.add_typer(cli_layout.app, name="layout")
app.add_typer(cli_scan.app, name="scan")
app.command("view")(cli_view.view)
app.command("grbl")(cli_grbl.grbl)


def main() -> None:
    """Console entry point: user errors print one line and exit with status 2 (see lettuce_mj.cli.app)."""
    run_app(app)
