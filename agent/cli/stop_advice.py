"""How a run stopped by SIGTERM or Ctrl-C ends: one line on stderr with the command that
resumes it, and exit status 128 + the signal's number (143, 130), as a shell reports it."""

from __future__ import annotations

import shlex
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import typer

from agent.runs import run_files


class _Stopped(Exception):
    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _stop(signum: int, _frame: object) -> None:
    raise _Stopped(signum)


def advice(run_dir: Path) -> str:
    """What to do with ``run_dir`` after a stop: resume it once its config is written, else
    start it again (it stopped while its inputs were being prepared)."""
    if (run_dir / run_files.CONFIG).exists():
        return f"resume the run with: lettuce-agent resume {shlex.quote(str(run_dir))}"
    return "the run had not started its first iteration: run the same command again"


@contextmanager
def resume_advice_on_stop(run_dir: Path) -> Iterator[None]:
    """Within it, SIGTERM and Ctrl-C end the command with :func:`advice` for ``run_dir``.
    Files being written when the signal comes are left whole (agent.checkpoint writes atomically)."""
    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        yield
    except _Stopped as stopped:
        typer.echo(f"stopped by {stopped}; {advice(run_dir)}", err=True)
        raise typer.Exit(128 + stopped.signum) from None
    except KeyboardInterrupt:
        typer.echo(f"stopped by Ctrl-C; {advice(run_dir)}", err=True)
        raise typer.Exit(128 + signal.SIGINT) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
