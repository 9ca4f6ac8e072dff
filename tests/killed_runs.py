"""A `lettuce-agent` command killed (SIGKILL) or stopped (SIGTERM) mid-run (shared by the resume
tests)."""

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


def signal_after_first_checkpoint(run_dir: Path, signum: int, *args: str) -> subprocess.Popen:
    """Run ``lettuce-agent ARGS`` (writing ``run_dir``) and send it ``signum`` once its first
    checkpoint is written, before it finishes; the process, ended."""
    process = lettuce_agent(*args)
    deadline = time.monotonic() + 120
    while not (run_dir / "checkpoint.pt").exists():
        assert process.poll() is None, process.stderr.read().decode()
        assert time.monotonic() < deadline, "no checkpoint within 2 minutes"
        time.sleep(0.05)
    os.kill(process.pid, signum)
    process.wait(timeout=120)
    assert not (run_dir / "summary.json").exists(), "stopped mid-way"
    return process


def kill_after_first_checkpoint(run_dir: Path, *args: str) -> None:
    """:func:`signal_after_first_checkpoint` with SIGKILL."""
    signal_after_first_checkpoint(run_dir, signal.SIGKILL, *args)


def run_arrays(path: Path) -> dict:
    """Every array of an ``.npz`` (a run's metrics or setup), read whole."""
    import numpy as np

    with np.load(path) as data:
        return {key: data[key] for key in data.files}


def assert_a_killed_run_resumes_identically(run_dir: Path, reference: dict, *run_options: str) -> None:
    """``lettuce-agent run -o run_dir RUN_OPTIONS``, SIGKILLed after its first checkpoint and
    resumed, ends with metrics equal (every array) to ``reference``."""
    import numpy as np

    from agent.runs.run import resume_run

    kill_after_first_checkpoint(run_dir, "run", "-o", str(run_dir), "--quiet", *run_options)
    resume_run(run_dir, progress=False)
    resumed = run_arrays(run_dir / "metrics.npz")
    assert resumed.keys() == reference.keys()
    for key in reference:
        np.testing.assert_array_equal(resumed[key], reference[key], err_msg=key)


def view_recording(run_dir: Path, recording: Path) -> None:
    """``lettuce-agent view RUN_DIR`` saved to ``recording``."""
    process = lettuce_agent("view", str(run_dir), "-q", "--rerun", f"save:{recording}")
    assert process.wait() == 0, process.stderr.read().decode()
