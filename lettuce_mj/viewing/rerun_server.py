"""rerun's gRPC server and web viewer on a chosen address, as a child process.

The SDK's ``serve_grpc`` and ``serve_web_viewer`` always listen on every interface; rerun's
own command line (the ``rerun`` binary of the ``rerun_cli`` package that rerun-sdk installs)
takes ``--bind``, so ``serve`` runs ``rerun --serve-web`` on the chosen address and the
recording streams to it as a client.
"""

from __future__ import annotations

import socket
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import rerun_cli

START_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class RerunServer:
    """A running server: ``grpc_uri`` for this machine's SDKs and viewers, ``web_url`` for browsers."""

    grpc_uri: str
    web_url: str


def _free_port(bind: str) -> int:
    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    with socket.socket(family) as probe:
        probe.bind((bind, 0))
        return probe.getsockname()[1]


def _dial_host(bind: str) -> str:
    """The host this machine dials for a server bound to ``bind``."""
    return {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(bind, bind)


def _public_host(bind: str) -> str:
    """The host, as a URL writes it, that a browser dials for a server bound to ``bind``."""
    host = socket.gethostname() if bind in ("0.0.0.0", "::") else bind
    return f"[{host}]" if ":" in host else host


def _wait_listening(process: subprocess.Popen, host: str, ports: tuple[int, ...]) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    waiting = list(ports)
    while waiting:
        if process.poll() is not None:
            raise RuntimeError(
                f"rerun's server exited ({process.returncode}) before listening on {host} ports "
                f"{', '.join(map(str, ports))}; is one of them in use? Choose another with serve:PORT"
            )
        if time.monotonic() > deadline:
            raise RuntimeError(
                f"rerun's server did not listen on {host}:{waiting[0]} within {START_TIMEOUT_S:g} s"
            )
        try:
            socket.create_connection((host, waiting[0]), timeout=0.5).close()
            waiting.pop(0)
        except OSError:
            time.sleep(0.1)


@contextmanager
def rerun_server(bind: str, web_port: int) -> Iterator[RerunServer]:
    """A rerun gRPC server (on a free port) and web viewer (on ``web_port``), both listening on
    ``bind`` only, for the duration of the ``with`` block."""
    grpc_port = _free_port(bind)
    command = [str(Path(rerun_cli.__file__).with_name("rerun")), "--serve-web", "--bind", bind]
    command += ["--port", str(grpc_port)]
    command += ["--web-viewer-port", str(web_port)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    try:
        _wait_listening(process, _dial_host(bind), (grpc_port, web_port))
        dial, public = (_dial_host(bind), _public_host(bind))
        dial = f"[{dial}]" if ":" in dial else dial
        browser_uri = quote(f"rerun+http://{public}:{grpc_port}/proxy", safe="")
        yield RerunServer(
            f"rerun+http://{dial}:{grpc_port}/proxy", f"http://{public}:{web_port}/?url={browser_uri}"
        )
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
