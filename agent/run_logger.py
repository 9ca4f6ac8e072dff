"""What a curiosity run looks like in rerun: its entities, their blueprint, and the logger that
live recordings (:mod:`agent.recording`) and recordings of a run directory share.

Beside the world of :mod:`lettuce_mj.viewing.recording` (bed, plants, moving gantry, camera) a run
records, on the ``iteration`` timeline:

- ``agent/goals``: the goal images as one mosaic (goal ``i`` at row ``i // 3``, column ``i % 3``);
- ``agent/decoded/observation`` and ``agent/decoded/prediction``: the CAE decoding of the code
  of the image seen after the move, and of the forward model's prediction for the command;
- ``motor/...``: the motor plane in mm, drawn as seen from above (x right, y up): explored
  positions, the goals, the convex hull of the explored positions, the inverse model's
  prediction of each goal's position at every evaluation (and, for ``som-online`` goals, of
  each map node: ``motor/moving_goals``);
- ``series/...``: the selected goal, PE, LP per goal, forward and inverse test MSE, memory fill;
  with ``modality.use`` other than gray, the selected modality (its index in
  ``modality_names``) and LP per (goal, modality), labelled ``g<goal>/<modality>``; the camera
  views then show the depth image too.

Images and the hull are logged every ``image_every`` iterations; the series and positions are
sent in columns every ``image_every`` iterations too, so logging stays a small share of a run.
A finished run gives the same entities, except ``agent/decoded/prediction``: its forward model
at each iteration is not kept in the run directory. Its camera images are re-rendered at the
logged positions (the simulator is deterministic).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from scipy.spatial import ConvexHull, QhullError

from agent.learner.motor import MotorSpace
from agent.learner.simulator import Simulator, WorldView
from lettuce_mj.viewing.rerun_entities import (
    WORLD,
    camera_view,
    object_color,
)

GOALS = "agent/goals"
OBSERVATION = "agent/decoded/observation"
PREDICTION = "agent/decoded/prediction"
EXPLORED = "motor/explored"
GOAL_POINTS = "motor/goals"
HULL = "motor/hull"
INVERSE_PREDICTIONS = "motor/inverse_predictions"
MOVING_GOALS = "motor/moving_goals"  # som-online: where the inverse model puts each node
WORKSPACE_OUTLINE = "motor/workspace"
WORLD_EXPLORED = "world/explored"
SERIES = {
    "goal": "series/selected_goal",
    "modality": "series/selected_modality",
    "pe": "series/pe",
    "lp": "series/lp",
    "forward": "series/mse/forward",
    "inverse": "series/mse/inverse",
    "forward_r2": "series/r2/forward",
    "inverse_r2": "series/r2/inverse",
    "memory": "series/memory_fill",
    "cae_test_loss": "series/cae_loss/test",  # cae.online runs only
    "cae_recent_loss": "series/cae_loss/recent",
}


def _goal_colors(count: int) -> np.ndarray:
    return np.array([object_color(i) for i in range(count)], np.uint8)


def setup_modalities(setup: dict[str, np.ndarray]) -> tuple[str, ...]:
    """The modalities a run's setup.npz names (gray for a run made before modalities)."""
    return tuple(str(name) for name in setup["modality_names"]) if "modality_names" in setup else ("gray",)


def _mosaic(images: np.ndarray, columns: int = 3) -> np.ndarray:
    """(N, H, W) images tiled row by row, 2-pixel black gaps."""
    count, height, width = images.shape
    rows = -(-count // columns)
    mosaic = np.zeros((rows * (height + 2) - 2, columns * (width + 2) - 2), images.dtype)
    for i, image in enumerate(images):
        r, c = divmod(i, columns)
        mosaic[r * (height + 2) : r * (height + 2) + height, c * (width + 2) : c * (width + 2) + width] = (
            image
        )
    return mosaic


def _world_view(recording: rr.RecordingStream, sim: Simulator) -> WorldView | None:
    """How ``recording`` shows ``sim``'s world (None: a simulator without one)."""
    scene = sim.world_scene()
    if scene is None:
        return None
    from lettuce_mj.viewing.recording import SceneLogger  # the scene's meshes and MuJoCo, on demand

    return SceneLogger(recording, scene)


class RunLogger:
    """What live and after-the-fact recordings share: the statics, and the series and positions
    of an iteration range sent in columns (with the hull kept up to date)."""

    def __init__(
        self,
        recording: rr.RecordingStream,
        sim: Simulator,
        setup: dict[str, np.ndarray],
        online_cae: bool = False,
    ) -> None:
        """``online_cae``: the run trains its CAE (``cae.online``), so it has CAE losses to log."""
        self.recording = recording
        self.online_cae = online_cae
        self.scene = _world_view(recording, sim)
        self.goal_count = len(setup["goal_position_mm"])
        self.modalities = setup_modalities(setup)
        self.motor = MotorSpace.of_setup(setup)
        self._hull = np.zeros((0, 2))
        self._log_static(setup)

    def _plane(self, positions_mm: np.ndarray) -> np.ndarray:
        """Positions (mm) as 2D view coordinates with y up (2D views grow y downwards)."""
        positions_mm = np.asarray(positions_mm, np.float64)
        flipped_y = self.motor.low_mm + self.motor.high_mm - positions_mm[..., 1]
        return np.stack([positions_mm[..., 0], flipped_y], -1)

    def _log_static(self, setup: dict[str, np.ndarray]) -> None:
        rec, count = self.recording, self.goal_count
        colors, labels = _goal_colors(count), [f"g{i}" for i in range(count)]
        if self.scene is not None:
            self.scene.log_static()
            goals_m = np.column_stack([setup["goal_position_mm"] / 1000.0, np.full(count, 0.002)])
            rec.log(
                "world/goals", rr.Points3D(goals_m, radii=0.008, colors=colors, labels=labels), static=True
            )
        rec.log(GOALS, rr.Image(_mosaic(setup["goal_gray"]), color_model="L"), static=True)
        corners = self._plane(self.motor.to_mm(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]])))
        rec.log(WORKSPACE_OUTLINE, rr.LineStrips2D([corners], colors=(128, 128, 128)), static=True)
        rec.log(
            GOAL_POINTS,
            rr.Points2D(
                self._plane(setup["goal_position_mm"]),
                radii=9.0,
                colors=colors,
                labels=labels,
                show_labels=True,
            ),
            static=True,
        )
        rec.log(EXPLORED, rr.Points2D.from_fields(radii=2.0, colors=(250, 200, 40)), static=True)
        rec.log(HULL, rr.LineStrips2D.from_fields(colors=(90, 160, 255), radii=1.5), static=True)
        rec.log(INVERSE_PREDICTIONS, rr.Points2D.from_fields(radii=6.0), static=True)
        if len(self.modalities) > 1:  # LP per (goal, modality): entry goal * M + modality
            lp_labels = [f"{label}/{name}" for label in labels for name in self.modalities]
            lp_colors = np.repeat(colors, len(self.modalities), axis=0)
        else:
            lp_labels, lp_colors = labels, colors
        rec.log(SERIES["lp"], rr.SeriesLines(names=lp_labels, colors=lp_colors), static=True)
        if self.modalities != ("gray",):
            names = ", ".join(f"{k} {name}" for k, name in enumerate(self.modalities))
            rec.log(
                SERIES["modality"],
                rr.SeriesPoints(names=[f"selected modality ({names})"], marker_sizes=[2.0]),
                static=True,
            )
        rec.log(SERIES["goal"], rr.SeriesPoints(names=["selected goal"], marker_sizes=[2.0]), static=True)
        series_names = [
            ("pe", "PE"),
            ("forward", "forward MSE"),
            ("inverse", "inverse MSE"),
            ("forward_r2", "forward R² (0: predicting the test mean)"),
            ("inverse_r2", "inverse R² (0: predicting the test mean)"),
            ("memory", "memory fill (samples)"),
        ]
        if self.online_cae:  # a frozen CAE has no losses: its entities would stay empty
            series_names += [
                ("cae_test_loss", "online CAE reconstruction MSE, test images"),
                ("cae_recent_loss", "online CAE reconstruction MSE, recent camera images"),
            ]
        for key, name in series_names:
            rec.log(SERIES[key], rr.SeriesLines(names=[name]), static=True)

    def send(self, arrays: dict[str, np.ndarray], start: int, stop: int, poses: bool) -> None:
        """Iterations ``[start, stop)`` and the evaluations made after them, from ``Log.arrays()``
        columns; also the gantry's poses at every sample when ``poses``."""
        rec = self.recording
        iterations = np.arange(start, stop)
        index = [rr.TimeColumn("iteration", sequence=iterations)]
        rec.send_columns(
            SERIES["goal"], indexes=index, columns=rr.Scalars.columns(scalars=arrays["it_goal"][start:stop])
        )
        rec.send_columns(
            SERIES["pe"], indexes=index, columns=rr.Scalars.columns(scalars=arrays["it_pe"][start:stop])
        )
        if "it_modality" in arrays:
            modality = arrays["it_modality"][start:stop]
            rec.send_columns(SERIES["modality"], indexes=index, columns=rr.Scalars.columns(scalars=modality))
        lp = arrays["it_lp"][start:stop]
        rec.send_columns(
            SERIES["lp"],
            indexes=index,
            columns=rr.Scalars.columns(scalars=lp.ravel()).partition([lp.shape[1]] * len(lp)),
        )

        sample_iteration = arrays["sample_iteration"]
        chosen = (sample_iteration >= start) & (sample_iteration < stop)
        positions, owners = arrays["sample_position_mm"][chosen], sample_iteration[chosen]
        lengths = np.bincount(owners - start, minlength=stop - start)
        rec.send_columns(
            EXPLORED,
            indexes=index,
            columns=rr.Points2D.columns(positions=self._plane(positions)).partition(lengths),
        )
        if self.scene is not None:
            points = np.column_stack([positions / 1000.0, np.full(len(positions), 0.001)])
            rec.send_columns(
                WORLD_EXPLORED,
                indexes=index,
                columns=rr.Points3D.columns(positions=points).partition(lengths),
            )
            if poses:
                self.scene.send_poses(positions, [rr.TimeColumn("iteration", sequence=owners)])
        self._send_hull(positions, stop - 1)

        evaluated = arrays["eval_iteration"]
        lower = -1 if start == 0 else start  # the evaluation before the first iteration, once
        chosen = (evaluated > lower) & (evaluated <= stop)
        if not chosen.any():
            return
        index = [rr.TimeColumn("iteration", sequence=evaluated[chosen])]
        for key, column in (
            ("forward", "eval_forward_mse"),
            ("inverse", "eval_inverse_mse"),
            ("forward_r2", "eval_forward_r2"),
            ("inverse_r2", "eval_inverse_r2"),
            ("memory", "eval_memory_fill"),
            ("cae_test_loss", "eval_cae_test_loss"),
            ("cae_recent_loss", "eval_cae_recent_loss"),
        ):
            if column in arrays:
                rec.send_columns(
                    SERIES[key], indexes=index, columns=rr.Scalars.columns(scalars=arrays[column][chosen])
                )
        for entity, column in (
            (INVERSE_PREDICTIONS, "eval_goal_prediction"),
            (MOVING_GOALS, "eval_som_prediction"),  # som-online runs only
        ):
            if column in arrays:
                self._send_points_per_goal(entity, self.motor.to_mm(arrays[column][chosen]), index)

    def _send_points_per_goal(self, entity: str, positions_mm: np.ndarray, index: list) -> None:
        """(E, G, 2) positions, one point per goal at each evaluation, in the goals' colours."""
        count = positions_mm.shape[1]
        self.recording.send_columns(
            entity,
            indexes=index,
            columns=rr.Points2D.columns(
                positions=self._plane(positions_mm.reshape(-1, 2)),
                colors=np.tile(_goal_colors(count), (len(positions_mm), 1)),
            ).partition([count] * len(positions_mm)),
        )

    def _send_hull(self, new_positions: np.ndarray, iteration: int) -> None:
        """The hull of all explored positions: the old hull's vertices plus the new points."""
        points = np.concatenate([self._hull, new_positions])
        try:
            self._hull = points[ConvexHull(points).vertices]
        except (QhullError, ValueError):  # fewer than 3 points, or all on a line
            self._hull = points
            return
        self.recording.set_time("iteration", sequence=iteration)
        self.recording.log(HULL, rr.LineStrips2D([self._plane(np.concatenate([self._hull, self._hull[:1]]))]))


def run_blueprint(modalities: Sequence[str] = ("gray",), online_cae: bool = False) -> rrb.Blueprint:
    """3D world and camera views (gray, and depth when it is a modality); goals, decoded images
    and motor plane; the time series (and the selected modality beyond gray alone, and the
    online CAE's losses for ``cae.online``)."""
    accumulate = rrb.VisibleTimeRanges(
        timeline="iteration",
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    motor = rrb.Spatial2DView(origin="motor", name="motor plane (mm, y up)", overrides={EXPLORED: accumulate})
    agent = rrb.Horizontal(
        rrb.Spatial2DView(origin=GOALS, name="goals"),
        rrb.Spatial2DView(origin=OBSERVATION, name="decoded observation"),
        rrb.Spatial2DView(origin=PREDICTION, name="decoded forward prediction"),
    )
    series = rrb.Vertical(
        rrb.TimeSeriesView(origin=SERIES["lp"], name="LP per goal"),
        rrb.TimeSeriesView(origin=SERIES["pe"], name="PE"),
        rrb.TimeSeriesView(origin=SERIES["goal"], name="selected goal"),
        *(
            [rrb.TimeSeriesView(origin=SERIES["modality"], name="selected modality")]
            if tuple(modalities) != ("gray",)
            else []
        ),
        rrb.TimeSeriesView(origin=SERIES["forward"], name="forward test MSE (latent)"),
        rrb.TimeSeriesView(origin=SERIES["inverse"], name="inverse test MSE (normalised motor)"),
        rrb.TimeSeriesView(origin="series/r2", name="test R² (forward, inverse)"),
        rrb.TimeSeriesView(origin=SERIES["memory"], name="memory fill"),
        *(
            [rrb.TimeSeriesView(origin="series/cae_loss", name="online CAE reconstruction MSE")]
            if online_cae
            else []
        ),
    )
    world = rrb.Spatial3DView(origin=WORLD, name="3D", overrides={WORLD_EXPLORED: accumulate})
    cameras = [camera_view("gray"), *([camera_view("depth")] if "depth" in modalities else [])]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(world, rrb.Horizontal(*cameras, motor), row_shares=[3, 2]),
            rrb.Vertical(agent, series, row_shares=[1, 3]),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="iteration", play_state="following"),
    )
