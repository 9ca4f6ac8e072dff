"""A `lettuce-agent` command killed with SIGKILL mid-run (shared by the resume tests)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def lettuce_agent(*args: str) -> subprocess.Popen:
    """``lettuce-agent ARGS`` in a subprocess, stderr captured."""
    command = [sys.executable, "-c", "from agent.cli.main import main; main()", *args]
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def kill_after_first_checkpoint(run_dir: Path, *args: str) -> None:
    """Run ``lettuce-agent ARGS`` (writing ``run_dir``) and SIGKILL it once its first
    checkpoint is written, before it finishes."""
    process = lettuce_agent(*args)
    deadline = time.monotonic() + 120
    while not (run_dir / "checkpoint.pt").exists():
        assert process.poll() is None, process.stderr.read().decode()
        assert time.monotonic() < deadline, "no checkpoint within 2 minutes"
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert not (run_dir / "summary.json").exists(), "killed mid-way"
