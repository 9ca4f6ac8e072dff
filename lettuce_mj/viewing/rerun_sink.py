"""Where a rerun recording goes: the one parser of ``--rerun save:PATH.rrd | spawn | serve[:PORT]``.

Parse and check the sink before any work starts (:func:`parse_sink` raises ValueError for an
unknown mode or an unwritable path), then :func:`open_recording` it around the work:

- ``save:PATH.rrd`` streams to ``PATH.rrd.tmp`` and renames it to ``PATH.rrd`` once the work
  finished, so a failed run never leaves a half-written recording under the expected name;
- ``spawn`` starts a native rerun viewer on this machine and streams to it;
- ``serve[:PORT]`` starts rerun's gRPC server (on a free port) and its web viewer (on PORT,
  default 9090), both listening on the bind address only (``--rerun-bind``, default
  127.0.0.1: this machine; from another one, tunnel with ``ssh -L PORT:127.0.0.1:PORT`` or
  bind 0.0.0.0), and prints the URL to open; once the work is done the process keeps
  serving until interrupted with Ctrl-C.
"""

from __future__ import annotations

import ipaddress
import os
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import rerun as rr
import rerun.blueprint as rrb

from lettuce_mj.viewing.rerun_server import rerun_server
from lettuce_mj.viewing.sink_options import LOOPBACK, WEB_VIEWER_PORT

SinkMode = Literal["save", "spawn", "serve"]


@dataclass(frozen=True)
class RerunSink:
    """A checked rerun destination; ``path`` is set for ``save``, ``port`` and ``bind`` for ``serve``."""

    mode: SinkMode
    path: Path | None = None
    port: int | None = None
    bind: str | None = None

    def __str__(self) -> str:
        if self.mode == "serve":
            return f"serve:{self.port} on {self.bind}"
        return f"save:{self.path}" if self.path is not None else self.mode


def parse_sink(text: str, bind: str = LOOPBACK) -> RerunSink:
    """Parse ``save:PATH.rrd``, ``spawn`` or ``serve[:PORT]`` (listening on ``bind``); raise
    ValueError naming what to fix."""
    mode, colon, argument = text.partition(":")
    if mode == "save":
        return RerunSink("save", _check_writable(argument))
    if mode == "spawn" and not colon:
        _check_display()
        return RerunSink(mode)
    if mode == "serve":
        return RerunSink(
            mode, port=_check_port(text, argument) if colon else WEB_VIEWER_PORT, bind=_check_bind(bind)
        )
    raise ValueError(f"--rerun {text!r} is not a rerun sink; use save:PATH.rrd, spawn or serve[:PORT]")


def _check_port(text: str, argument: str) -> int:
    if not (argument.isdigit() and 1 <= int(argument) <= 65535):
        raise ValueError(
            f"--rerun {text}: PORT must be a whole number in 1..65535, e.g. serve:{WEB_VIEWER_PORT}"
        )
    return int(argument)


def _check_bind(bind: str) -> str:
    try:
        return str(ipaddress.ip_address(bind))
    except ValueError:
        raise ValueError(
            f"--rerun-bind {bind!r}: not an IP address; give {LOOPBACK} (this machine only) or "
            "0.0.0.0 (every interface)"
        ) from None


def _check_display() -> None:
    """A native viewer needs a screen; without one rerun's spawn fails and the command hangs."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise ValueError(
            "--rerun spawn needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set); on a "
            "headless machine use save:PATH.rrd or serve"
        )


def _check_writable(argument: str) -> Path:
    if not argument:
        raise ValueError("--rerun save: needs a file name, e.g. save:run.rrd")
    path = Path(argument).expanduser()
    if path.suffix != ".rrd":
        raise ValueError(f"--rerun save:{argument}: the recording file must end in .rrd")
    if path.is_dir():
        raise ValueError(f"--rerun save:{argument} is a directory; give a file name ending in .rrd")
    parent = path.parent
    if not parent.is_dir():
        raise ValueError(f"--rerun save:{argument}: directory {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ValueError(f"--rerun save:{argument}: {path} is not writable; choose another path")
    return path


@contextmanager
def open_recording(
    sink: RerunSink,
    application_id: str,
    blueprint: rrb.Blueprint | None = None,
    recording_id: str | None = None,
    name: str | None = None,
    properties: dict[str, str] | None = None,
) -> Iterator[rr.RecordingStream]:
    """A recording stream connected to ``sink`` for the duration of the ``with`` block.

    ``recording_id`` (default: a new one) lets the viewer merge recordings of the same
    thing; ``name`` and ``properties`` (strings, under the property ``run``) are shown with
    the recording."""
    with ExitStack() as stack:
        recording = rr.RecordingStream(application_id, recording_id=recording_id)
        temporary = None
        if sink.mode == "save":
            assert sink.path is not None
            temporary = sink.path.with_name(sink.path.name + ".tmp")
            recording.save(temporary, default_blueprint=blueprint)
        elif sink.mode == "spawn":
            recording.spawn(default_blueprint=blueprint)
        else:
            assert sink.bind is not None and sink.port is not None
            server = stack.enter_context(rerun_server(sink.bind, sink.port))
            recording.connect_grpc(server.grpc_uri, default_blueprint=blueprint)
            print(f"rerun: web viewer at {server.web_url}", flush=True)
        if name:
            recording.send_recording_name(name)
        if properties:
            recording.send_property("run", rr.AnyValues(**properties))
        try:
            yield recording
            recording.flush()
        except BaseException:
            recording.disconnect()
            if temporary is not None:
                temporary.unlink(missing_ok=True)
            raise
        if sink.mode == "serve":
            _serve_until_interrupted()
        recording.disconnect()
        if temporary is not None:
            os.replace(temporary, sink.path)


def _serve_until_interrupted() -> None:
    """Wait for Ctrl-C or SIGTERM (``kill``): either stops the served recording the same way,
    the rerun server with it."""
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        print("rerun: serving the recording; press Ctrl-C (or send SIGTERM) to stop", flush=True)
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt
