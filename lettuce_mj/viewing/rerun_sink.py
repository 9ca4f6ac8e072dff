"""Where a rerun recording goes: the one parser of ``--rerun save:PATH.rrd | spawn | serve``.

Parse and check the sink before any work starts (:func:`parse_sink` raises ValueError for an
unknown mode or an unwritable path), then :func:`open_recording` it around the work:

- ``save:PATH.rrd`` streams to ``PATH.rrd.tmp`` and renames it to ``PATH.rrd`` once the work
  finished, so a failed run never leaves a half-written recording under the expected name;
- ``spawn`` starts a native rerun viewer on this machine and streams to it;
- ``serve`` starts rerun's gRPC server and its web viewer (for a headless machine: open the
  printed URL from a browser that can reach this one); once the work is done the process
  keeps serving until interrupted with Ctrl-C.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Literal
from urllib.parse import quote

import rerun as rr
import rerun.blueprint as rrb

SinkMode = Literal["save", "spawn", "serve"]
SINK_HELP = "Rerun output: save:PATH.rrd (a file), spawn (a native viewer) or serve (gRPC + web viewer)."
WEB_VIEWER_PORT = 9090


@dataclass(frozen=True)
class RerunSink:
    """A checked rerun destination; ``path`` is set for ``save`` only."""

    mode: SinkMode
    path: Path | None = None

    def __str__(self) -> str:
        return f"save:{self.path}" if self.path is not None else self.mode


def parse_sink(text: str) -> RerunSink:
    """Parse ``save:PATH.rrd``, ``spawn`` or ``serve``; raise ValueError naming what to fix."""
    mode, _, argument = text.partition(":")
    if mode == "save":
        return RerunSink("save", _check_writable(argument))
    if mode == "spawn" and not argument:
        _check_display()
        return RerunSink(mode)
    if mode == "serve" and not argument:
        return RerunSink(mode)
    raise ValueError(f"--rerun {text!r} is not a rerun sink; use save:PATH.rrd, spawn or serve")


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
    recording = rr.RecordingStream(application_id, recording_id=recording_id)
    temporary = None
    if sink.mode == "save":
        assert sink.path is not None
        temporary = sink.path.with_name(sink.path.name + ".tmp")
        recording.save(temporary, default_blueprint=blueprint)
    elif sink.mode == "spawn":
        recording.spawn(default_blueprint=blueprint)
    else:
        uri = recording.serve_grpc(default_blueprint=blueprint)
        rr.serve_web_viewer(web_port=WEB_VIEWER_PORT, open_browser=False, connect_to=uri)
        url = f"http://localhost:{WEB_VIEWER_PORT}/?url={quote(uri, safe='')}"
        print(f"rerun: web viewer at {url}", flush=True)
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
    print("rerun: serving the recording; press Ctrl-C to stop", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
