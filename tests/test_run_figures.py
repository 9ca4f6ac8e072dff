"""A run's figures show what the run did: numbered goals, random goal choices marked, panels
whose labels do not overlap (drawn from a small constructed run)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from agent.results.figures import explored_figure, learning_progress_figure, mse_figure

GOALS_MM = np.array([[100.0, 100.0], [400.0, 300.0], [650.0, 600.0]])


def _run() -> tuple[dict, dict]:
    rng = np.random.default_rng(0)
    iterations = 60
    metrics = {
        "it_goal": rng.integers(0, 3, iterations),
        "it_goal_random": np.arange(iterations) % 4 == 0,
        "it_lp": rng.random((iterations, 3)),
        "sample_position_mm": rng.uniform(0, 750, (iterations * 3, 2)),
        "sample_iteration": np.repeat(np.arange(iterations), 3),
        "eval_iteration": np.arange(0, iterations + 1, 10),
        "eval_forward_mse": np.linspace(3.0, 1.0, 7),
        "eval_inverse_mse": np.linspace(0.2, 0.05, 7),
    }
    setup = {
        "goal_position_mm": GOALS_MM,
        "workspace_mm": np.array([0.0, 750.0]),
        "test_code": rng.normal(size=(20, 32)),
        "test_position_mm": rng.uniform(0, 750, (20, 2)),
    }
    return metrics, setup


def test_the_explored_figure_numbers_each_goal_as_the_goal_prediction_figure_does():
    figure = explored_figure(*_run())
    for axis in figure.axes:
        labels = {text.get_text(): text.xy for text in axis.texts}
        assert set(labels) == {"0", "1", "2"}
        assert all(np.allclose(labels[str(n)], GOALS_MM[n]) for n in range(3))
    plt.close(figure)


def test_the_learning_progress_figure_marks_the_random_goal_choices():
    metrics, _ = _run()
    figure = learning_progress_figure(metrics)
    lines = {line.get_label(): line for line in figure.axes[0].lines}
    drawn = lines["drawn at random"].get_xdata()
    assert np.array_equal(drawn, np.flatnonzero(metrics["it_goal_random"]))
    assert len(lines["chosen by LP"].get_xdata()) == len(metrics["it_goal"]) - len(drawn)
    plt.close(figure)


def test_the_r2_panel_s_label_stays_clear_of_the_middle_panel():
    figure = mse_figure(*_run())
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    label = figure.axes[2].yaxis.label.get_window_extent(renderer)
    middle = figure.axes[1].get_tightbbox(renderer)
    assert label.x0 >= middle.x1, (label, middle)
    plt.close(figure)
