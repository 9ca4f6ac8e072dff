"""A two-node Ray cluster on this machine, for the tests of sweeps across machines: a head
with no CPUs and a worker node with a HOME, cache, working and temporary folder of its own
(no file of the driver's reaches it but through Ray), both with the cluster's auth token."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import psutil

RAY = str(Path(sys.executable).with_name("ray"))


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _ray(*args: str, home: Path, **env: str) -> None:
    environment = os.environ | {"HOME": str(home), "TMPDIR": str(home / "tmp")} | env
    result = subprocess.run([RAY, *args], env=environment, cwd=home, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]


def _processes(root: Path) -> set[psutil.Process]:
    """The cluster's processes: those naming its folder, and their children (Ray's workers)."""
    found = set()
    for process in psutil.process_iter(["cmdline"]):
        if any(str(root) in part for part in process.info["cmdline"] or []):
            found.add(process)
    for process in list(found):
        with contextlib.suppress(psutil.NoSuchProcess):
            found |= set(process.children(recursive=True))
    return found


def home(root: Path, name: str, token: Path | None) -> Path:
    """A HOME of its own under ``root`` (with the cluster's token when given)."""
    folder = root / name
    (folder / "tmp").mkdir(parents=True)
    if token is not None:
        (folder / ".ray").mkdir()
        shutil.copyfile(token, folder / ".ray" / "auth_token")
    return folder


@contextlib.contextmanager
def two_node_cluster() -> Iterator[tuple[str, Path, Path]]:
    """``(address, root, token)``: the head's address, the folder of the cluster (the worker
    node's HOME is ``root/node``, its cache ``root/node/cache``) and the auth token file."""
    root = Path(tempfile.mkdtemp(prefix="ray2", dir="/tmp"))  # short: Ray's socket paths
    try:
        head = home(root, "head", None)
        _ray("get-auth-token", "--generate", home=head)
        token = head / ".ray" / "auth_token"
        port = _free_port()
        common = ["--node-ip-address=127.0.0.1", "--disable-usage-stats"]
        _ray(
            "start",
            "--head",
            f"--port={port}",
            "--num-cpus=0",
            "--include-dashboard=false",
            f"--temp-dir={head}/ray",
            *common,
            home=head,
            LETTUCE_MJ_CACHE=str(head / "cache"),
        )
        node = home(root, "node", token)
        _ray(
            "start",
            f"--address=127.0.0.1:{port}",
            "--num-cpus=2",
            f"--temp-dir={node}/ray",
            *common,
            home=node,
            LETTUCE_MJ_CACHE=str(node / "cache"),
        )
        yield f"127.0.0.1:{port}", root, token
    finally:
        processes = _processes(root)
        for process in processes:
            with contextlib.suppress(psutil.NoSuchProcess):
                process.terminate()
        _, alive = psutil.wait_procs(processes, timeout=15)
        for process in alive:
            process.kill()
        shutil.rmtree(root, ignore_errors=True)
