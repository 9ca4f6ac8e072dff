"""``lettuce-agent``: user errors give one clear message, exit status 2 and no files."""

from __future__ import annotations

import errno
import os
import re
import sys

import numpy as np
import pytest

from agent.checkpoint import save_torch
from agent.cli.main import main
from agent.networks.cae import CAE


def lettuce_agent(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    monkeypatch.setattr(sys, "argv", ["lettuce-agent", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    return exit_info.value.code, capsys.readouterr().err


@pytest.fixture
def inputs(tmp_path):
    rng = np.random.default_rng(0)
    np.savez(
        tmp_path / "images.npz",
        gray=rng.integers(0, 256, (64, 64, 64), dtype=np.uint8),
        positions_mm=rng.uniform(0, 750, (64, 2)),
    )
    np.savez(tmp_path / "no_positions.npz", gray=np.zeros((64, 64, 64), np.uint8))
    save_torch(
        tmp_path / "fast.pt",
        {"format": "lettuce-agent-cae", "preset": "fast", "model": CAE("fast").state_dict()},
    )
    (tmp_path / "corrupt.pt").write_bytes(b"\x00" * 100)
    (tmp_path / "bad.toml").write_text("[memory]\nmem_szie = 10\n")
    return tmp_path


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--config", "{d}/bad.toml"], "unknown config key 'memory.mem_szie'"),
        (["--mem-size", "-2"], "memory.mem_size = -2 is out of range"),
        (["--p-em", "1.5"], r"memory.p_em = 1.5 is out of range; it must be in \[0, 1\]"),
        (["--set", "interest.gain=-1"], "interest.gain = -1.0 is out of range"),
        (["--config", "nonesuch"], "config nonesuch is neither a file nor a shipped preset"),
        (["--images", "{d}/no_positions.npz"], "no_positions.npz has no array 'positions_mm'"),
        (
            ["--images", "{d}/images.npz", "--cae", "{d}/fast.pt", "--set", "cae.preset=paper"],
            "holds the 'fast' preset, not 'paper'",
        ),
        (["--images", "{d}/images.npz", "--cae", "{d}/corrupt.pt"], "corrupt.pt is corrupt"),
        (["--set", "simulator.mode=physics"], "needs simulator.kind = 'live'"),
        (["--set", "simulator.dataset={d}/missing.zarr"], "missing.zarr"),
    ],
)
def test_run_rejects_bad_input_without_writing(monkeypatch, capsys, inputs, args, message):
    out = inputs / "run"
    live = [] if any("simulator." in a for a in args) else ["--set", "simulator.kind=live"]
    code, error = lettuce_agent(
        monkeypatch, capsys, "run", "-o", str(out), "-q", *live, *(a.format(d=inputs) for a in args)
    )
    assert code == 2
    assert error.startswith("error: ") and len(error.strip().splitlines()) == 1
    assert re.search(message, error), error
    assert not out.exists()


def test_run_into_a_folder_of_other_files_is_refused(monkeypatch, capsys, inputs):
    out = inputs / "notes"
    out.mkdir()
    (out / "metrics.npz").write_bytes(b"someone else's")
    (out / "todo.txt").write_text("keep me")
    args = ["--set", "simulator.kind=live", "--images", str(inputs / "images.npz")]
    code, error = lettuce_agent(monkeypatch, capsys, "run", "-o", str(out), "-q", *args)
    assert code == 2 and "holds files that are not a run's (todo.txt)" in error, error
    assert (out / "metrics.npz").read_bytes() == b"someone else's"
    assert sorted(p.name for p in out.iterdir()) == ["metrics.npz", "todo.txt"]


def test_resume_and_figures_of_a_missing_run(monkeypatch, capsys, tmp_path):
    code, error = lettuce_agent(monkeypatch, capsys, "resume", str(tmp_path / "nothing"))
    assert code == 2 and "holds no run" in error
    code, error = lettuce_agent(monkeypatch, capsys, "figures", str(tmp_path / "nothing"))
    assert code == 2 and "metrics.npz does not exist" in error


def test_train_cae_rejects_a_bad_preset(monkeypatch, capsys, inputs):
    code, error = lettuce_agent(
        monkeypatch,
        capsys,
        "train-cae",
        "-o",
        str(inputs / "cae"),
        "--dataset",
        str(inputs / "images.npz"),
        "--preset",
        "huge",
    )
    assert code == 2 and "--preset 'huge' is unknown" in error
    assert not (inputs / "cae").exists()


@pytest.mark.parametrize("command", ["train-cae", "run", "resume", "figures", "demo"])
def test_every_command_has_help(monkeypatch, capsys, command):
    monkeypatch.setattr(sys, "argv", ["lettuce-agent", command, "--help"])
    with pytest.raises(SystemExit) as exit_info:
        main()
    assert exit_info.value.code == 0
    assert "Usage" in capsys.readouterr().out


def test_demo_writes_figures_and_a_recording_then_redraws_them(monkeypatch, capsys, assets, tmp_path):
    """Run again, a finished demo keeps its live recording (one rebuilt from the logs lacks the
    forward model's decoded predictions and the simulator's time), and rebuilds a missing one."""
    config = tmp_path / "demo.toml"
    config.write_text(
        f'iterations = 40\n[data]\nimages = "{assets / "images.npz"}"\n'
        f'[cae]\ncheckpoint = "{assets / "cae" / "cae.pt"}"\n[loop]\ncheckpoint_every = 20\n'
    )
    out = tmp_path / "demo"
    code, _ = lettuce_agent(monkeypatch, capsys, "demo", "-o", str(out), "-c", str(config), "-q")
    assert code in (0, None)
    recording = out / "recording.rrd"
    assert recording.stat().st_size > 100_000
    assert {p.name for p in (out / "figures").iterdir()} >= {"explored.png", "mse.png"}
    live = recording.read_bytes()
    monkeypatch.setattr(sys, "argv", ["lettuce-agent", "demo", "-o", str(out), "-c", str(config), "-q"])
    with pytest.raises(SystemExit) as exit_info:
        main()
    assert exit_info.value.code in (0, None)
    assert recording.read_bytes() == live
    assert f"keeping its recording {recording}" in capsys.readouterr().out
    recording.unlink()
    code, _ = lettuce_agent(monkeypatch, capsys, "demo", "-o", str(out), "-c", str(config), "-q")
    assert code in (0, None)
    assert recording.stat().st_size > 100_000


@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_figures_of_a_damaged_metrics_file_is_one_line(monkeypatch, capsys, tmp_path, damage):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    np.savez(run_dir / "metrics.npz", eval_iteration=np.arange(1000.0))
    data = bytearray((run_dir / "metrics.npz").read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 3]
    else:
        data[len(data) // 2] ^= 0xFF
    (run_dir / "metrics.npz").write_bytes(bytes(data))
    code, error = lettuce_agent(monkeypatch, capsys, "figures", str(run_dir))
    assert code == 2 and len(error.strip().splitlines()) == 1, error
    assert "metrics.npz is damaged or not an .npz" in error and "Resume or rerun" in error


@pytest.mark.parametrize(
    ("error", "message"),
    [
        (OSError(28, "No space left on device", "runs/m20/metrics.npz"), "free some space"),
        (OSError(30, "Read-only file system", "runs/m20"), "choose a folder you can write to"),
        (MemoryError(), "out of memory"),
    ],
)
def test_disk_and_memory_errors_are_one_line_with_exit_2(monkeypatch, capsys, tmp_path, error, message):
    def fail(*args, **kwargs):
        raise error

    monkeypatch.setattr("agent.results.figures.run_figures", fail)
    code, text = lettuce_agent(monkeypatch, capsys, "figures", str(tmp_path))
    assert code == 2 and text.startswith("error: ") and len(text.strip().splitlines()) == 1, text
    assert message in text


@pytest.mark.parametrize(
    ("tool", "name"),
    [("lettuce_mj.cli.main", "lettuce-mj {}"), ("agent.cli.main", "lettuce-agent {} (package lettuce-mj)")],
)
def test_both_tools_print_their_name_and_the_package_version(tool, name):
    import subprocess
    from importlib.metadata import version

    result = subprocess.run(
        [sys.executable, "-c", f"from {tool} import main; main()", "--version"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0 and result.stdout.strip() == name.format(version("lettuce-mj"))


def test_help_names_every_command():
    from agent.cli.main import app

    for command in ("run", "resume", "sweep", "report", "view", "figures", "demo"):
        assert command in app.info.help, command


def test_a_shipped_sweep_is_named_like_a_preset_and_takes_seeds_and_iterations():
    from agent.cli.sweep import shipped_sweeps, sweep_spec

    assert {"paper", "one-slot"} <= set(shipped_sweeps())
    spec = sweep_spec("one-slot", seeds=[3, 7], iterations=20)
    assert spec.base == "one-slot" and spec.seeds == (3, 7)
    assert spec.overrides["iterations"] == 20 and "interest.mode" in spec.grid
    assert sweep_spec("one-slot").seeds == (0, 1, 2, 3, 4)


def test_sweep_refuses_an_unknown_name_and_repeated_seeds(monkeypatch, capsys, tmp_path):
    code, error = lettuce_agent(monkeypatch, capsys, "sweep", "nonesuch", "-o", str(tmp_path / "s"))
    assert code == 2 and "sweep nonesuch is neither a file nor a shipped sweep (" in error, error
    assert "one-slot" in error
    args = ("sweep", "one-slot", "--seeds", "1", "--seeds", "1", "-o", str(tmp_path / "s"))
    code, error = lettuce_agent(monkeypatch, capsys, *args)
    assert code == 2 and "--seeds [1, 1]: give distinct seeds >= 0" in error, error
    assert not (tmp_path / "s").exists()


class _FullDisk:
    """A file whose writes fail as on a full disk (the first block goes through)."""

    def __init__(self, stream) -> None:
        self.stream, self.written = stream, 0

    def write(self, data) -> int:
        self.written += len(data)
        if self.written > 512:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self.stream.write(data)

    def __getattr__(self, name):
        return getattr(self.stream, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.stream.close()


def test_a_full_disk_while_checkpointing_is_the_one_line_of_any_full_disk(monkeypatch, capsys, inputs):
    real_fdopen = os.fdopen

    def fdopen(fd, *args, **kwargs):
        stream = real_fdopen(fd, *args, **kwargs)
        return _FullDisk(stream) if ".checkpoint.pt." in os.readlink(f"/proc/self/fd/{fd}") else stream

    monkeypatch.setattr(os, "fdopen", fdopen)
    out = inputs / "run"
    args = ["--images", str(inputs / "images.npz"), "--cae", str(inputs / "fast.pt"), "--iterations", "20"]
    settings = [
        "simulator.kind=live",
        "simulator.spacing_mm=100",
        "loop.checkpoint_every=10",
        "data.test_size=20",
    ]
    code, error = lettuce_agent(
        monkeypatch, capsys, "run", "-o", str(out), "-q", *args, *(f"--set={s}" for s in settings)
    )
    assert code == 2 and len(error.strip().splitlines()) == 1, error
    assert error.strip() == (
        f"error: cannot write {out / 'checkpoint.pt'}: No space left on device; "
        "free some space or write elsewhere"
    )
    assert not (out / "checkpoint.pt").exists() and not list(out.glob("*.tmp"))
