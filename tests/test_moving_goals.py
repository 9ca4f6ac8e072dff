"""Goals that organise themselves during a run (goals.strategy = "som-online"), end to end."""

from __future__ import annotations

import numpy as np
from killed_runs import assert_a_killed_run_resumes_identically, lettuce_agent, run_arrays, view_recording
from rrd_reading import read_recording

from agent.results.figures import run_figures


def som_run_options(assets) -> list[str]:
    settings = {
        "data.images": assets / "images.npz",
        "cae.checkpoint": assets / "cae" / "cae.pt",
        "simulator.kind": "replay",
        "simulator.dataset": assets / "images.npz",
        "simulator.spacing_mm": 10.0,
        "goals.strategy": "som-online",
        "goals.som_rate": 0.05,
        "loop.checkpoint_every": 20,
        "iterations": 80,
    }
    return [option for key, value in settings.items() for option in ("--set", f"{key}={value}")]


def test_som_online_goals_move_from_the_cli_and_a_killed_run_resumes_identically(assets, tmp_path):
    whole = tmp_path / "whole"
    process = lettuce_agent("run", "-o", str(whole), "--quiet", *som_run_options(assets))
    assert process.wait() == 0, process.stderr.read().decode()
    reference, setup = run_arrays(whole / "metrics.npz"), run_arrays(whole / "setup.npz")
    codes = reference["eval_som_code"]
    assert codes.shape == (len(reference["eval_iteration"]), 9, 32)
    np.testing.assert_allclose(codes[0], setup["goal_code"])  # the map starts at the dataset goals
    assert np.abs(codes[-1] - codes[0]).max() > 0.1  # and moves
    assert reference["eval_som_prediction"].shape == (len(codes), 9, 2)
    drawn = {path.name: path for path in run_figures(whole)}
    assert drawn["moving_goals.png"].stat().st_size > 10_000
    recording = tmp_path / "view.rrd"
    view_recording(whole, recording)
    moving = read_recording(recording)["motor/moving_goals"]
    assert moving.rows["Points2D"] == len(codes)  # one set of node positions per evaluation

    assert_a_killed_run_resumes_identically(tmp_path / "killed", reference, *som_run_options(assets))
