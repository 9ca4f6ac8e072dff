"""What `lettuce-agent run` and `resume` leave behind: the demo's short summary on stdout (the
whole summary.json with --json) and the demo's figures, a CAE reconstruction among them."""

from __future__ import annotations

import json
import sys

import pytest

from agent.cli.main import main

DEMO_FIGURES = {
    "explored.png",
    "goal_predictions.png",
    "learning_progress.png",
    "mse.png",
    "cae_reconstruction.png",
}


def lettuce_agent(monkeypatch, capsys, *args: str) -> str:
    """``lettuce-agent ARGS`` in this process; its stdout (it must succeed)."""
    monkeypatch.setattr(sys, "argv", ["lettuce-agent", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    out, err = capsys.readouterr()
    assert exit_info.value.code in (0, None), err
    return out


def replay_options(assets, *settings: str) -> list[str]:
    """A 20-iteration replay of the fixture's grid with its CAE, then ``settings`` (KEY=VALUE)."""
    values = (
        f"data.images={assets / 'images.npz'}",
        f"simulator.dataset={assets / 'images.npz'}",
        "simulator.spacing_mm=50",
        "loop.metrics_every=10",
        "iterations=20",
        *settings,
    )
    return ["-q", *(option for value in values for option in ("--set", value))]


def assert_short_summary(printed: str, run_dir) -> None:
    """The demo's lines: the two models and the goal error, then each figure's path."""
    summary = json.loads((run_dir / "summary.json").read_text())
    lines = printed.strip().splitlines()
    assert len(lines) <= 12, printed
    assert {line.rsplit("/", 1)[-1] for line in lines if line.endswith(".png")} >= DEMO_FIGURES
    forward = next(line for line in lines if line.startswith("forward model: test MSE"))
    assert f"R² {summary['forward_r2']['last']:.2f}" in forward
    assert any(line.startswith("inverse model: test MSE") for line in lines), printed
    assert lines[2] == f"mean goal error {summary['mean_goal_error_mm']:.0f} mm"
    assert all(line.endswith(".png") for line in lines[3:]), printed


def test_run_and_resume_print_the_demos_summary_and_draw_its_figures(monkeypatch, capsys, assets, tmp_path):
    run_dir = tmp_path / "run"
    options = replay_options(assets, f"cae.checkpoint={assets / 'cae' / 'cae.pt'}")
    printed = lettuce_agent(monkeypatch, capsys, "run", "-o", str(run_dir), *options)
    assert_short_summary(printed, run_dir)
    figures = run_dir / "figures"
    assert {path.name for path in figures.iterdir()} >= DEMO_FIGURES
    assert (figures / "cae_reconstruction.png").stat().st_size > 5000

    # killed before its first checkpoint: resume starts it again, and ends as run does
    for name in ("summary.json", "checkpoint.pt", "metrics.npz"):
        (run_dir / name).unlink(missing_ok=True)
    for path in figures.iterdir():
        path.unlink()
    printed = lettuce_agent(monkeypatch, capsys, "resume", str(run_dir), "-q")
    assert_short_summary(printed, run_dir)
    assert {path.name for path in figures.iterdir()} >= DEMO_FIGURES


def test_run_json_prints_the_whole_summary(monkeypatch, capsys, assets, tmp_path):
    run_dir = tmp_path / "run"
    options = replay_options(assets, f"cae.checkpoint={assets / 'cae' / 'cae.pt'}")
    printed = lettuce_agent(monkeypatch, capsys, "run", "-o", str(run_dir), "--json", *options)
    assert json.loads(printed) == json.loads((run_dir / "summary.json").read_text())
    assert (run_dir / "figures" / "cae_reconstruction.png").is_file()


def test_a_run_on_a_cached_cae_draws_its_reconstruction(monkeypatch, capsys, assets, tmp_path):
    """No cae.checkpoint: the CAE comes from the cache (trained there on first use)."""
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    run_dir = tmp_path / "run"
    options = replay_options(assets, "cae.epochs=1")
    lettuce_agent(monkeypatch, capsys, "run", "-o", str(run_dir), *options)
    origin = json.loads((run_dir / "summary.json").read_text())["provenance"]["cae_checkpoint"]
    assert origin["path"].startswith(str(tmp_path / "cache"))
    assert (run_dir / "figures" / "cae_reconstruction.png").stat().st_size > 5000


def test_a_run_on_a_random_frozen_cae_draws_its_reconstruction(monkeypatch, capsys, assets, tmp_path):
    run_dir = tmp_path / "run"
    lettuce_agent(monkeypatch, capsys, "run", "-o", str(run_dir), *replay_options(assets, "cae.start=random"))
    assert json.loads((run_dir / "summary.json").read_text())["provenance"]["cae_checkpoint"] is None
    assert (run_dir / "figures" / "cae_reconstruction.png").stat().st_size > 5000
