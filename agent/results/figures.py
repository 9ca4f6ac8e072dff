"""The paper's figures, drawn with matplotlib (Agg) from a run directory's files."""

from __future__ import annotations

import io
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from scipy.spatial import ConvexHull, QhullError  # noqa: E402

from agent.checkpoint import atomic_write, load_npz  # noqa: E402
from agent.learner.metrics import mean_predictor_mse, r_squared  # noqa: E402
from agent.learner.motor import MotorSpace  # noqa: E402
from agent.networks.cae import CAE, load_cae  # noqa: E402
from agent.runs import run_files
from agent.runs.config import load_config  # noqa: E402

PAPER_SNAPSHOTS = (50, 1000, 2000, 3000, 4000, 5000)
RECONSTRUCTED_GOALS = 9  # the paper's goal count: one figure row stays readable


def workspace_axes(axis: Axes, motor: MotorSpace, title: str) -> None:
    """Square axes over the workspace, in mm."""
    axis.set(
        xlim=(motor.low_mm, motor.high_mm),
        ylim=(motor.low_mm, motor.high_mm),
        aspect="equal",
        xlabel="x (mm)",
        ylabel="y (mm)",
        title=title,
    )


def new_figure(rows: int, columns: int, size: tuple[float, float], **options: object) -> tuple:
    """A figure and its axes, off any display."""
    return plt.subplots(rows, columns, figsize=size, **options)


def save_figure(figure: plt.Figure, path: Path) -> None:
    """Write a PNG atomically and free the figure."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(figure)
    atomic_write(Path(path), lambda file: file.write(buffer.getvalue()))


def snapshots(iterations: int) -> list[int]:
    """The paper's 50, 1000, ..., 5000 when the run is that long, else six evenly spaced points."""
    if iterations >= PAPER_SNAPSHOTS[-1]:
        return list(PAPER_SNAPSHOTS)
    return sorted({max(1, round(iterations * f)) for f in (0.01, 0.2, 0.4, 0.6, 0.8, 1.0)})


def explored_positions(metrics: dict, setup: dict, path: Path) -> None:
    """Sample positions after each snapshot iteration, with the goals (numbered as in the
    goal-prediction figure) and the convex hull."""
    save_figure(explored_figure(metrics, setup), path)


def explored_figure(metrics: dict, setup: dict) -> plt.Figure:
    """:func:`explored_positions`' figure."""
    points, when = metrics["sample_position_mm"], metrics["sample_iteration"]
    marks = snapshots(len(metrics["it_goal"]))
    figure, axes = new_figure(1, len(marks), (3.0 * len(marks), 3.2), squeeze=False)
    for axis, mark in zip(axes[0], marks, strict=True):
        seen = points[when < mark]
        axis.scatter(seen[:, 0], seen[:, 1], s=2, c="tab:blue", alpha=0.4, label="explored")
        if len(seen) >= 3:
            try:
                hull = ConvexHull(seen)
                loop = np.append(hull.vertices, hull.vertices[0])
                axis.plot(seen[loop, 0], seen[loop, 1], "k-", lw=0.8, label="convex hull")
            except QhullError:  # all points on a line
                pass
        goals = setup["goal_position_mm"]
        axis.scatter(goals[:, 0], goals[:, 1], marker="*", s=60, c="tab:red", label="goals")
        for number, (x, y) in enumerate(goals):
            axis.annotate(
                str(number), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=6, color="tab:red"
            )
        motor = MotorSpace.of_setup(setup)
        axis.set(
            xlim=(motor.low_mm, motor.high_mm),
            ylim=(motor.low_mm, motor.high_mm),
            aspect="equal",
            title=f"{mark} iterations",
            xlabel="x (mm)",
        )
    axes[0, 0].set_ylabel("y (mm)")
    axes[0, 0].legend(loc="upper right", fontsize=6)
    return figure


def goal_predictions(metrics: dict, setup: dict, path: Path) -> None:
    """The inverse model's prediction of each goal's position over time vs the ground truth."""
    predicted = MotorSpace.of_setup(setup).to_mm(metrics["eval_goal_prediction"])
    iterations = metrics["eval_iteration"]
    truth = setup["goal_position_mm"]
    count = len(truth)
    columns = int(np.ceil(np.sqrt(count)))
    rows = int(np.ceil(count / columns))
    figure, axes = new_figure(
        rows, columns, (3.2 * columns, 2.4 * rows), squeeze=False, sharex=True, sharey=True
    )
    for goal, axis in enumerate(axes.flat):
        if goal >= count:
            axis.axis("off")
            continue
        for coordinate, colour in ((0, "tab:blue"), (1, "tab:red")):
            axis.axhline(truth[goal, coordinate], color=colour, lw=1)
            axis.plot(
                iterations,
                predicted[:, goal, coordinate],
                "--",
                color=colour,
                lw=1,
                label=f"{'xy'[coordinate]} predicted",
            )
        axis.set_title(f"goal {goal}", fontsize=8)
    axes[0, 0].legend(fontsize=6)
    figure.supxlabel("iteration")
    figure.supylabel("position (mm); solid: ground truth")
    save_figure(figure, path)


def learning_progress(metrics: dict, path: Path) -> None:
    """The selected goal over time, chosen by LP or drawn at random, then each goal's LP."""
    save_figure(learning_progress_figure(metrics), path)


def learning_progress_figure(metrics: dict) -> plt.Figure:
    """:func:`learning_progress`' figure."""
    lp, goal = metrics["it_lp"], metrics["it_goal"]
    drawn = metrics.get("it_goal_random", np.zeros(len(goal), bool)).astype(bool)
    count = lp.shape[1]
    figure, axes = new_figure(count + 1, 1, (8.0, 1.0 * (count + 1)), sharex=True)
    steps = np.arange(len(goal))
    axes[0].plot(steps[~drawn], goal[~drawn], ".", ms=1.5, color="k", label="chosen by LP")
    axes[0].plot(steps[drawn], goal[drawn], "x", ms=2.0, color="tab:orange", label="drawn at random")
    axes[0].set_ylabel("goal", fontsize=7)
    axes[0].legend(fontsize=6, loc="upper right", ncols=2)
    for index in range(count):
        axes[index + 1].plot(lp[:, index], lw=0.7)
        axes[index + 1].set_ylabel(f"LP {index}", fontsize=7)
    axes[-1].set_xlabel("iteration")
    return figure


def mse_curves(metrics: dict, setup: dict, path: Path) -> None:
    """Forward (latent) and inverse (normalised motor) test-set MSE over iterations, each
    with the MSE of predicting the test-set mean; then R² of both (0 = that mean predictor).
    With an online CAE the test codes, and so the forward baseline, change during the run."""
    save_figure(mse_figure(metrics, setup), path)


def mse_figure(metrics: dict, setup: dict) -> plt.Figure:
    """:func:`mse_curves`' figure, laid out so that no panel's labels overlap another panel."""
    iterations = metrics["eval_iteration"]
    baselines = {
        "forward": metrics.get(
            "eval_forward_mean_predictor_mse",
            np.full(len(iterations), mean_predictor_mse(setup["test_code"])),
        ),
        "inverse": np.full(
            len(iterations),
            mean_predictor_mse(MotorSpace.of_setup(setup).to_motor(setup["test_position_mm"])),
        ),
    }
    figure, axes = new_figure(1, 3, (13.5, 3.2), layout="constrained")
    for axis, model, title in (
        (axes[0], "forward", "forward model (latent)"),
        (axes[1], "inverse", "inverse model (motor, 0-1 over the travel)"),
    ):
        mse = metrics[f"eval_{model}_mse"]
        axis.plot(iterations, mse, label="model")
        axis.plot(iterations, baselines[model], color="k", ls="--", lw=1, label="predict the test mean")
        axis.set(title=title, xlabel="iteration", ylabel="test MSE", yscale="log")
        axis.legend(fontsize=7)
        axes[2].plot(iterations, r_squared(mse, baselines[model]), label=model)
    axes[2].axhline(0.0, color="k", ls="--", lw=1)
    low = min(-0.1, float(np.min(axes[2].get_ylim())))
    axes[2].set(title="R² on the test set", xlabel="iteration", ylabel="R² = 1 - MSE / baseline")
    axes[2].set_ylim(max(low, -1.0), 1.0)
    axes[2].legend(fontsize=7)
    return figure


def online_cae_losses(metrics: dict, path: Path) -> None:
    """``cae.online``: the CAE's reconstruction loss over the run, on the test images and on
    the buffer of recent camera images it trains on."""
    figure, axis = new_figure(1, 1, (5.0, 3.2))
    iterations = metrics["eval_iteration"]
    axis.plot(iterations, metrics["eval_cae_test_loss"], label="test images")
    axis.plot(iterations, metrics["eval_cae_recent_loss"], label="recent camera images (its buffer)")
    axis.set(title="online CAE", xlabel="iteration", ylabel="reconstruction MSE per pixel", yscale="log")
    axis.legend(fontsize=7)
    save_figure(figure, path)


def moving_goals(metrics: dict, setup: dict, decoded: np.ndarray | None, path: Path) -> None:
    """``som-online`` goals: where the inverse model puts each node at every evaluation (a
    path from its first to its last place), and the nodes' images decoded at the end."""
    motor = MotorSpace.of_setup(setup)
    places = motor.to_mm(metrics["eval_som_prediction"])  # (E, G, 2)
    count = places.shape[1]
    figure = plt.figure(figsize=(11.0, 4.6))
    plane = figure.add_subplot(1, 2, 1)
    colours = plt.cm.tab10(np.arange(count) % 10)
    for node in range(count):
        plane.plot(places[:, node, 0], places[:, node, 1], "-", lw=0.7, color=colours[node], alpha=0.6)
        plane.plot(*places[-1, node], "o", color=colours[node], ms=6)
        plane.annotate(str(node), places[-1, node], fontsize=7, xytext=(3, 3), textcoords="offset points")
    workspace_axes(plane, motor, "goal nodes via the inverse model (dot: last evaluation)")
    images = figure.add_subplot(1, 2, 2)
    images.axis("off")
    if decoded is None:
        images.text(0.5, 0.5, "the run's CAE checkpoint is not on this machine", ha="center", va="center")
    else:
        side = round(np.sqrt(count))
        rows = [np.concatenate(list(decoded[r * side : (r + 1) * side]), axis=1) for r in range(side)]
        images.imshow(np.concatenate(rows), cmap="gray", vmin=0, vmax=255)
        images.set_title(f"the {count} nodes decoded at the end (map grid order)")
    save_figure(figure, path)


def _run_cae(run_dir: Path) -> CAE | None:
    """The CAE a run ended with: an online CAE from its checkpoint, a frozen one from its
    provenance (summary.json) or, for ``cae.start = "random"``, from its seed, when those files
    are still here."""
    summary = run_dir / run_files.SUMMARY
    if not summary.is_file():
        return None
    config = load_config(run_dir / run_files.CONFIG)
    if config.cae.online:
        from agent.runs.run import online_cae_of  # the run module only for online runs

        return online_cae_of(run_dir)
    if config.cae.start == "random":  # built from the seed, as the run built it
        from agent.learner.online_cae import random_cae
        from agent.runs.run_inputs import cae_preset

        return random_cae(cae_preset(config), config.seed)
    checkpoint = json.loads(summary.read_text()).get("provenance", {}).get("cae_checkpoint")
    path = Path(checkpoint["path"]) if checkpoint else None
    return load_cae(path) if path is not None and path.is_file() else None


def run_figures(run_dir: Path, out: Path | None = None, prefix: str = "") -> list[Path]:
    """Draw every figure of a run into ``out`` (default ``run_dir/figures``), each file name
    after ``prefix``; returns their paths. Nothing is written into ``run_dir`` unless ``out``
    is in it. The CAE's reconstruction of the first goal images is drawn once the run has
    finished, where its CAE is still on this machine (a frozen CAE's checkpoint, say)."""
    run_dir = Path(run_dir)
    remedy = f"is {run_dir} a run directory? Resume or rerun the run to rewrite it"
    metrics, setup = (
        load_npz(run_dir / run_files.METRICS, remedy),
        load_npz(run_dir / run_files.SETUP, remedy),
    )
    out = run_dir / run_files.FIGURES if out is None else Path(out)
    paths = [
        out / f"{prefix}{name}"
        for name in ("explored.png", "goal_predictions.png", "learning_progress.png", "mse.png")
    ]
    explored_positions(metrics, setup, paths[0])
    goal_predictions(metrics, setup, paths[1])
    learning_progress(metrics, paths[2])
    mse_curves(metrics, setup, paths[3])
    if "eval_cae_test_loss" in metrics:
        paths.append(out / f"{prefix}online_cae.png")
        online_cae_losses(metrics, paths[-1])
    cae = _run_cae(run_dir)
    first = load_config(run_dir / run_files.CONFIG).modality.names[0]
    goal_images = setup.get(f"goal_{first}")  # of the first modality, whose CAE it is
    if cae is not None and goal_images is not None:
        paths.append(out / f"{prefix}cae_reconstruction.png")
        cae_reconstruction_figure(cae, goal_images[:RECONSTRUCTED_GOALS], paths[-1])
    if "eval_som_code" in metrics:
        decoded = cae.decode(metrics["eval_som_code"][-1]) if cae is not None else None
        paths.append(out / f"{prefix}moving_goals.png")
        moving_goals(metrics, setup, decoded, paths[-1])
    return paths


def cae_reconstruction_figure(model: CAE, gray: np.ndarray, path: Path) -> None:
    """Originals (uint8, N x 64 x 64) on the top row, their reconstructions on the bottom row."""
    decoded = model.reconstruct(gray)
    figure, axes = new_figure(2, len(gray), (1.4 * len(gray), 3.0), squeeze=False)
    for column in range(len(gray)):
        for row, image in enumerate((gray[column] / 255.0, decoded[column])):
            axes[row, column].imshow(image, cmap="gray", vmin=0, vmax=1)
            axes[row, column].axis("off")
    axes[0, 0].set_title("original", loc="left", fontsize=8)
    axes[1, 0].set_title("decoded", loc="left", fontsize=8)
    save_figure(figure, path)
