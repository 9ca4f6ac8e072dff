"""A run stopped by SIGTERM (or Ctrl-C) says, in one line, the command that resumes it, and
exits non-zero."""

from __future__ import annotations

import signal

import pytest
from killed_runs import signal_after_first_checkpoint
from small_runs import small_run_config

from agent.runs.config import to_toml
from agent.runs.run import load_run_checkpoint


@pytest.mark.parametrize(("signum", "name"), [(signal.SIGTERM, "SIGTERM"), (signal.SIGINT, "Ctrl-C")])
def test_a_stopped_run_prints_the_command_that_resumes_it(assets, tmp_path, signum, name):
    config = small_run_config(assets, iterations=100_000, **{"loop.checkpoint_every": 5})
    (tmp_path / "config.toml").write_text(to_toml(config))
    run_dir = tmp_path / "stopped"
    process = signal_after_first_checkpoint(
        run_dir, signum, "run", "--config", str(tmp_path / "config.toml"), "-o", str(run_dir), "--quiet"
    )
    lines = process.stderr.read().decode().splitlines()
    assert process.returncode == 128 + signum, lines
    assert lines[-1] == f"stopped by {name}; resume the run with: lettuce-agent resume {run_dir}"
    assert load_run_checkpoint(run_dir / "checkpoint.pt")["state"]["iteration"] >= 5
