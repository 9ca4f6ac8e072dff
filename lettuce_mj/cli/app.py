"""What both command-line tools share: ``--version``, and how they end on an error.

An error ends in one line on stderr and an exit status: 2 for bad input or a file problem
the user can fix (named in the message), 3 for no rendering backend or another
environment problem. Tracebacks are kept for bugs.
"""

from __future__ import annotations

import errno
import sys
from typing import Annotated, TypeVar

import typer

from lettuce_mj import __version__

T = TypeVar("T")

UseRayOption = Annotated[
    bool, typer.Option("--ray", help="Run the work as Ray tasks (local Ray unless --ray-address).")
]
RayAddressOption = Annotated[
    str | None,
    typer.Option("--ray-address", help="A running Ray cluster (implies --ray): host:port or auto."),
]

USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, NotImplementedError)


def _os_message(error: OSError) -> str:
    where = f" {error.filename}" if error.filename else ""
    reason = error.strerror or str(error)
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        return f"cannot write{where}: {reason}; free some space or write elsewhere"
    if error.errno == errno.EROFS:
        return f"cannot write{where}: {reason}; choose a folder you can write to"
    if error.errno in (errno.EACCES, errno.EPERM):
        return f"no permission for{where}: {reason}; check the owner and mode, or choose another path"
    return f"{reason}{':' + where if where else ''}"


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"lettuce-mj {__version__}")
        raise typer.Exit()


def _root_options(
    version: Annotated[
        bool,
        typer.Option(
            "--version", help="Print the lettuce-mj version and exit.", callback=_print_version, is_eager=True
        ),
    ] = False,
) -> None:
    """Options every tool has before its command."""


def run_app(app: typer.Typer) -> None:
    """Run ``app`` with ``--version``; user errors print ``error: ...`` and exit 2, environment
    errors exit 3."""
    if app.registered_callback is None:
        app.callback()(_root_options)
    try:
        app()
    except USER_ERRORS as error:
        typer.echo(f"error: {error}", err=True)
        sys.exit(2)
    except OSError as error:  # a full or read-only disk, a permission
        typer.echo(f"error: {_os_message(error)}", err=True)
        sys.exit(2)
    except MemoryError as error:
        typer.echo(
            f"error: out of memory ({error or 'an allocation failed'}): a damaged file or too large a "
            "setting",
            err=True,
        )
        sys.exit(2)
    except RuntimeError as error:  # RenderBackendError and friends
        typer.echo(f"error: {error}", err=True)
        sys.exit(3)


def image_size(text: str) -> tuple[int, int]:
    """``64`` or ``48x64`` (height x width) -> (height, width)."""
    parts = text.lower().split("x")
    try:
        size = tuple(int(p) for p in parts) * (2 if len(parts) == 1 else 1)
    except ValueError:
        size = ()
    if len(size) != 2 or min(size) < 1:
        raise typer.BadParameter(f"{text!r}: give a size as N or HEIGHTxWIDTH, e.g. 64 or 48x64")
    return size


def deprecated_alias(value: T, alias_value: T, default: T, alias: str, name: str) -> T:
    """The value of option ``name``; a hidden, deprecated ``alias`` given instead (its value is
    not the default) wins, with a warning on stderr naming the option to use."""
    if alias_value == default:
        return value
    typer.echo(f"warning: {alias} is deprecated; use {name}", err=True)
    return alias_value
