"""Noise screens: distractor goals unlearnable by construction.

A noise screen is a noisy TV over bare soil (its square's plants taken out), with
``world.mirrored`` a second one mirrored through the workspace's centre. A goal is a
distractor goal only when its whole camera view lies inside a screen, so every pixel of it
is redrawn before every render; ``world.goals_inside = k`` puts exactly k goals there in
every seed and the others where the view misses both squares. Checked by outcome: the world
is rendered for real, twice per goal pose.
"""

from __future__ import annotations

import numpy as np
import pytest

from agent.learner.goals import GOAL_DISTRACTED, GOAL_LEARNABLE
from agent.runs.config import RunConfig, with_overrides
from agent.runs.run_inputs import _scene, contaminated, view_half_mm, wholly_inside, world_layout
from lettuce_mj.beds.bed import DEFAULT_BED
from lettuce_mj.beds.layout import load_layout
from lettuce_mj.resources import asset_path
from lettuce_mj.sim.gantry import Gantry
from lettuce_mj.sim.workspace import WORKSPACE_MM

SCREENS = {
    "simulator.kind": "live",
    "world.distractor": "noise-screen",
    "world.dose": 0.36,  # squares of 450 mm, beside a view of about 350 mm
    "world.center_x_mm": 100.0,
    "world.center_y_mm": 100.0,
    "world.mirrored": True,
    "data.test_from": "all",
}
K = 3


def _targets_in(config: RunConfig, spacing_mm: float = 30.0) -> dict:
    """``make_targets`` on a grid of random images (a random CAE encodes them), with the
    run's world saying which views meet its squares and which lie wholly inside one."""
    from agent.learner.motor import MotorSpace
    from agent.learner.online_cae import random_cae
    from agent.runs.data import ImageSet
    from agent.runs.run import make_targets

    axis = np.arange(0.0, 750.0 + 1e-9, spacing_mm)
    positions = np.stack(np.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)
    gray = np.random.default_rng(0).integers(0, 256, (len(positions), 64, 64), dtype=np.uint8)
    _, saved = make_targets(
        config,
        ImageSet(positions, gray),
        random_cae("fast", 0),
        np.random.default_rng(config.seed),
        MotorSpace(*WORKSPACE_MM),
        distracted=contaminated(config, positions),
        inside=wholly_inside(config, positions),
    )
    return saved


def _changed_share(gantry: Gantry, position_mm: np.ndarray) -> float:
    """The share of pixels that differ between two renders of the same pose."""
    first = gantry.render_at(*position_mm).gray[-1].astype(np.int16)
    second = gantry.render_at(*position_mm).gray[-1].astype(np.int16)
    return float(np.mean(first != second))


def test_every_distractor_goal_sees_only_noise_in_every_seed_and_k_is_as_set():
    scene = _scene("", with_overrides(RunConfig(), SCREENS).world)
    for seed in (1, 2, 3):
        config = with_overrides(RunConfig(seed=seed), SCREENS | {"world.goals_inside": K})
        saved = _targets_in(config)
        classes = saved["goal_class"]
        assert np.sum(classes == GOAL_DISTRACTED) == K and np.sum(classes == GOAL_LEARNABLE) == 9 - K
        with Gantry(scene, distractor_seed=seed) as gantry:
            changed = [_changed_share(gantry, position) for position in saved["goal_position_mm"]]
        for kind, share in zip(classes, changed, strict=True):
            if kind == GOAL_DISTRACTED:  # the whole view redrawn: a pixel keeps its value by chance only
                assert share >= 0.95, (seed, share)
            else:  # the view misses both squares: nothing in it changes
                assert share == 0.0, (seed, share)


def test_goals_inside_lie_wholly_inside_a_screen_and_the_others_miss_both():
    half = view_half_mm("")
    squares = with_overrides(RunConfig(), SCREENS).world.regions_mm(WORKSPACE_MM)
    drawn = set()
    for seed in range(5):
        config = with_overrides(RunConfig(seed=seed), SCREENS | {"world.goals_inside": K})
        saved = _targets_in(config)
        positions, distractor = saved["goal_position_mm"], saved["goal_class"] == GOAL_DISTRACTED
        for x, y in positions[distractor]:
            assert any(
                x0 <= x - half and x + half <= x1 and y0 <= y - half and y + half <= y1
                for x0, y0, x1, y1 in squares
            )
        assert not contaminated(config, positions[~distractor]).any()
        drawn.add(tuple(saved["goal_index"]))
    assert len(drawn) == 5  # each seed its own goals
    everything = with_overrides(RunConfig(), SCREENS | {"world.goals_inside": 9})
    assert np.all(_targets_in(everything)["goal_class"] == GOAL_DISTRACTED)


def test_a_screen_takes_out_the_plants_under_it_and_keeps_the_others():
    bed = load_layout(asset_path(DEFAULT_BED))
    world = with_overrides(RunConfig(), SCREENS).world
    layout = world_layout("", world)
    squares = world.regions_mm(WORKSPACE_MM)
    assert [d.region_mm for d in layout.distractors] == squares
    assert {d.kind for d in layout.distractors} == {"noisy-tv"}
    for plant in bed.plants:
        r = plant.radius_mm
        under = any(
            x0 - r < plant.x_mm < x1 + r and y0 - r < plant.y_mm < y1 + r for x0, y0, x1, y1 in squares
        )
        assert (plant in layout.plants) != under
    assert 0 < len(layout.plants) < len(bed.plants)
    plain = world_layout("", with_overrides(RunConfig(), SCREENS | {"world.distractor": "noisy-tv"}).world)
    assert plain.plants == bed.plants  # a noisy TV leaves its plants standing through its tiles
    noisy_tv = with_overrides(RunConfig(), SCREENS | {"world.distractor": "noisy-tv"})
    assert not wholly_inside(noisy_tv, np.array([[100.0, 100.0]])).any()  # so no view of it is all noise


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (
            {"world.distractor": "noisy-tv"},
            r"world\.goals_inside = 3 .* world\.distractor = 'noisy-tv' none is \(the plants standing",
        ),
        ({"world.distractor": "wind"}, r"world\.distractor = 'wind' none is \(wind moves the plants"),
        ({"world.distractor": "flicker"}, r"world\.distractor = 'flicker' none is \(a flickering light"),
        (
            {"simulator.kind": "replay"},
            r"world\.goals_inside = 3 with simulator\.kind = 'replay': .* set simulator\.kind = 'live'",
        ),
        ({"world.goals_inside": 10}, r"world\.goals_inside = 10 exceeds goals\.count = 9"),
        ({"world.goals_inside": -2}, r"world\.goals_inside = -2 is out of range"),
        (
            {"goals.strategy": "kmeans"},
            r"world\.goals_inside = 3 draws goals at random; goals\.strategy = 'kmeans'",
        ),
        (
            {"world.distractor": "none"},
            r"world\.goals_inside = 3 with world\.distractor = 'none'",
        ),
    ],
)
def test_a_bad_goals_inside_is_refused_naming_the_field(settings, message):
    with pytest.raises(ValueError, match=message):
        with_overrides(RunConfig(), SCREENS | {"world.goals_inside": K} | settings)


def test_squares_that_hold_no_view_overlap_or_leave_the_bed_are_refused():
    small = with_overrides(RunConfig(), SCREENS | {"world.dose": 0.2}).world
    with pytest.raises(
        ValueError,
        match=r"world\.dose = 0\.2 gives the noise screen a square of side 335 mm; "
        r"the camera sees 3\d\d mm .* no view lies wholly inside it",
    ):
        world_layout("", small)
    overlapping = with_overrides(
        RunConfig(), SCREENS | {"world.center_x_mm": 300.0, "world.center_y_mm": 300.0}
    ).world
    with pytest.raises(ValueError, match=r"world\.mirrored .* the square and its mirror image .* overlap"):
        world_layout("", overlapping)
    off_bed = with_overrides(RunConfig(), SCREENS | {"world.center_x_mm": -20.0}).world
    with pytest.raises(ValueError, match=r"world\.mirrored put the distractor's square .* outside the bed"):
        world_layout("", off_bed)


def test_too_few_views_inside_for_k_goals_is_refused_naming_the_field():
    config = with_overrides(RunConfig(), SCREENS | {"world.goals_inside": 9})
    with pytest.raises(
        ValueError,
        match=r"world\.goals_inside = 9: the reachable image set has \d images whose view lies "
        r"wholly inside the distractor .* 9 are needed",
    ):
        _targets_in(config, spacing_mm=75.0)
    everywhere = SCREENS | {"world.dose": 1.0, "world.center_x_mm": 375.0, "world.center_y_mm": 375.0}
    with pytest.raises(
        ValueError, match=r"world\.goals_inside = 0: .* 0 images whose view misses the distractor"
    ):
        _targets_in(
            with_overrides(RunConfig(), everywhere | {"world.mirrored": False, "world.goals_inside": 0})
        )


def test_the_worlds2_sweep_fixes_k_in_every_run_and_its_labels_are_checked_on_the_oracle():
    from agent.results.label_check import outcome_mode
    from agent.runs.sweep import DEFAULT_SWEEP, load_sweep, plan

    planned = plan(load_sweep(DEFAULT_SWEEP.parent / "curiosity-worlds2.toml"), DEFAULT_SWEEP.parent)
    worlds = {r.config.world for r in planned}
    assert len(planned) == 60 and len({r.config.seed for r in planned}) == 10
    assert {(w.distractor, w.mirrored, w.goals_inside) for w in worlds} == {("noise-screen", True, 3)}
    assert {r.config.simulator.kind for r in planned} == {"live"}
    assert outcome_mode([r.config.interest.mode for r in planned]) == "oracle"
    assert 0 not in {r.config.seed for r in planned}  # the world's image set is drawn from stream 0
