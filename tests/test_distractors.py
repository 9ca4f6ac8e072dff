"""Distractor worlds (noisy TV, wind, flicker), rendered for real: a distractor changes the
images whose view sees it and no other pixel, the same way for the same seed; a scan keeps K
variants of those views and its replay draws them as the live gantry renders them; a run in
such a world resumes after SIGKILL with the uninterrupted metrics; bad input is refused
naming its field, with nothing written."""

from __future__ import annotations

import json
import sys
from dataclasses import replace

import numpy as np
import pytest
from killed_runs import assert_a_killed_run_resumes_identically, run_arrays

from agent.runs.config import RunConfig, config_from_dict, load_config, to_toml, with_overrides
from agent.runs.run import start_run
from agent.runs.run_inputs import contaminated, replay_dataset, run_simulator
from agent.runs.world_config import WorldConfig
from lettuce_mj.beds.bed import build_scene
from lettuce_mj.beds.layout import Distractor, LayoutError, layout_from_dict, load_layout, save_layout
from lettuce_mj.beds.layout_generators import grid_layout
from lettuce_mj.datasets.dataset import DatasetError, open_dataset, variants_name, verify_dataset
from lettuce_mj.datasets.grid import Grid
from lettuce_mj.datasets.replay import ReplaySimulator
from lettuce_mj.datasets.scan import ScanConfig, SceneSource, scan
from lettuce_mj.resources import asset_path
from lettuce_mj.sim.distractor_draws import distractors_in_view
from lettuce_mj.sim.gantry import Gantry, GantryConfig
from lettuce_mj.sim.workspace import WORKSPACE_MM

KINDS = ("noisy-tv", "wind", "flicker")
BED = grid_layout(5, columns=3, rows=3, spacing_mm=200.0)  # plants at 175, 375 and 575 mm
REGION = (550.0, 300.0, 700.0, 450.0)  # holds one plant, at (575, 375), whose leaves reach out of it
CENTRE = (625.0, 375.0)
LIVE = GantryConfig(channels=("gray", "depth", "segmentation"), gray_size=(48, 48))
LINE = np.arange(0.0, 751.0, 15.0)
POSITIONS = np.concatenate(  # a 6 x 6 grid, and lines through the region every 15 mm up to its view's edge
    [Grid(150.0, 0.0, 750.0).positions_mm(), np.stack([LINE, np.full_like(LINE, 375.0)], 1)]
    + [np.stack([np.full_like(LINE, 625.0), LINE], 1)]
)


def world(kind: str) -> dict:
    return replace(BED, distractors=(Distractor(kind, REGION),)).to_dict()


@pytest.fixture(scope="module")
def bare_scene():
    return build_scene(BED)


@pytest.fixture(scope="module", params=KINDS)
def kind_scene(request):
    return request.param, build_scene(layout_from_dict(world(request.param)))


def test_a_distractor_changes_the_views_that_see_it_and_no_other_pixel(bare_scene, kind_scene):
    kind, scene = kind_scene
    seen = distractors_in_view(scene, POSITIONS)
    assert 0 < seen.sum() <= len(POSITIONS) - 20, kind  # views that see it, and many that do not
    with Gantry(bare_scene, LIVE) as bare, Gantry(scene, LIVE, distractor_seed=3) as noisy:
        for position in POSITIONS[~seen]:
            expected = bare.render_at(*position).images
            for _ in range(2):  # two draws: neither shows through
                images = noisy.render_at(*position).images
                for channel in LIVE.channels:
                    np.testing.assert_array_equal(
                        images[channel], expected[channel], err_msg=f"{kind} {position}"
                    )
        grays = [noisy.render_at(*CENTRE).gray[0] for _ in range(3)]
    assert all(not np.array_equal(a, b) for a, b in zip(grays, grays[1:], strict=False)), kind


def test_the_same_seed_draws_the_same_images_and_the_stream_restores(kind_scene):
    kind, scene = kind_scene
    config = GantryConfig(gray_size=(32, 32))
    with Gantry(scene, config, distractor_seed=7) as one, Gantry(scene, config, distractor_seed=7) as two:
        first = one.move_to(*CENTRE).gray, one.render_at(*CENTRE).gray
        np.testing.assert_array_equal(two.move_to(*CENTRE).gray, first[0])
        np.testing.assert_array_equal(two.render_at(*CENTRE).gray, first[1])
        state = one.state_dict()
        ahead = [one.render_at(*CENTRE).gray for _ in range(3)]
        one.load_state_dict(state)
        for expected in ahead:
            np.testing.assert_array_equal(one.render_at(*CENTRE).gray, expected)
    with Gantry(scene, config, distractor_seed=8) as other:
        assert not np.array_equal(other.render_at(*CENTRE).gray, ahead[0]), kind
    assert scene.fingerprint() == build_scene(layout_from_dict(world(kind))).fingerprint()  # model restored


@pytest.mark.parametrize("kind", KINDS)
def test_a_scan_keeps_k_variants_where_the_view_sees_it_and_the_replay_draws_them(kind, tmp_path):
    source = SceneSource(world(kind))
    config = ScanConfig(
        grid=Grid(150.0, 0.0, 750.0), channels=("gray", "depth"), gray_size=(24, 24), variants=3
    )
    dataset = scan(tmp_path / "world.zarr", source, config, progress=False)
    sees = dataset.sees_distractor()
    assert (
        dataset.metadata["distractors"]["variants"] == 3
        and dataset.metadata["distractors"]["views"] == sees.sum()
    )
    np.testing.assert_array_equal(sees, distractors_in_view(source.build(), dataset.positions_mm))
    rows, variants = dataset.load_variants(("gray", "depth"))
    assert variants["gray"].shape == (sees.sum(), 2, 24, 24)
    live_config = GantryConfig(channels=("gray", "depth"), gray_size=(24, 24))
    with Gantry(source.build(), live_config, distractor_seed=config.variant_seed) as live:
        for row in range(0, len(rows), max(1, len(rows) // 4)):  # a few of them, every variant
            index = rows[row]
            for k in range(3):
                live.place(dataset.positions_mm[index])
                live.distractors.seek(k)
                rendered = live.observe()
                for channel in ("gray", "depth"):
                    stored = (
                        dataset.read(channel, slice(index, index + 1))[0]
                        if k == 0
                        else variants[channel][row, k - 1]
                    )
                    np.testing.assert_array_equal(rendered[channel], stored, err_msg=f"{kind} {index} {k}")

    targets = [(375.0, 375.0), (750.0, 750.0), (375.0, 300.0), (0.0, 0.0)]  # back home at the end

    def replayed(moves: list, state: dict | None = None) -> tuple[list, dict]:
        with ReplaySimulator(tmp_path / "world.zarr", spacing_mm=50.0, seed=4) as replay:
            if state is not None:
                replay.load_state_dict(state)
            return [replay.move_to(*target) for target in moves], replay.state_dict()

    moves, end = replayed(targets)
    gray, count, drawn = dataset.read("gray", slice(None)), len(dataset), set()
    with ReplaySimulator(tmp_path / "world.zarr") as plain:
        for samples in moves:
            for image, index, point in zip(
                samples.gray, samples.grid_index, plain.nearest_index(samples.positions_mm), strict=True
            ):
                if index < count:  # the point's own image: variant 0
                    assert index == point
                    np.testing.assert_array_equal(image, gray[point])
                else:
                    row, k = divmod(int(index) - count, 2)
                    assert rows[row] == point and sees[point]
                    np.testing.assert_array_equal(image, variants["gray"][row, k])
                drawn.add(bool(index >= count))
    assert drawn == {False, True}  # own images and variants both came up
    whole, _ = replayed(targets + targets)
    continued, _ = replayed(targets, end)
    for a, b in zip(whole[len(targets) :], continued, strict=True):
        np.testing.assert_array_equal(a.grid_index, b.grid_index)
    assert any(not np.array_equal(a.grid_index, b.grid_index) for a, b in zip(moves, continued, strict=True))
