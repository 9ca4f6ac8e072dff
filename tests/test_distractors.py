"""Distractor worlds (noisy TV, wind, flicker), rendered for real: a distractor changes the
images whose view sees it and no other pixel, the same way for the same seed; a scan keeps K
variants of those views and its replay draws them as the live gantry renders them; a run in
such a world resumes after SIGKILL with the uninterrupted metrics; bad input is refused
naming its field, with nothing written."""

from __future__ import annotations

import json
import re
import sys
import tomllib
from dataclasses import replace

import numpy as np
import pytest
from killed_runs import assert_a_killed_run_resumes_identically, run_arrays

from agent.runs.config import RunConfig, config_from_dict, to_toml, with_overrides
from agent.runs.run import start_run
from agent.runs.run_inputs import contaminated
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


def test_a_store_of_a_bed_without_distractors_is_the_format_it_was(tmp_path):
    dataset = scan(
        tmp_path / "bare.zarr",
        SceneSource(BED.to_dict()),
        ScanConfig(grid=Grid(400.0, 0.0, 400.0), gray_size=(16, 16)),
        progress=False,
    )
    assert "distractors" not in dataset.metadata and dataset.variant_count == 1
    assert sorted(p.name for p in dataset.path.iterdir()) == [
        "done",
        "gray",
        "positions_mm",
        "row",
        "x",
        "y",
        "zarr.json",
    ]
    assert not dataset.sees_distractor().any()


def test_verify_reads_the_variants_and_a_lost_variant_chunk_is_found(tmp_path):
    config = ScanConfig(grid=Grid(250.0, 250.0, 750.0), gray_size=(16, 16), variants=2, chunk_len=4)
    path = tmp_path / "world.zarr"
    scan(path, SceneSource(world("noisy-tv")), config, progress=False)
    assert str(verify_dataset(path)) == "9 positions in 3 chunks, channels gray: OK"
    (path / variants_name("gray") / "c" / "1" / "0" / "0" / "0").unlink()
    with pytest.raises(DatasetError, match=r"chunk 1 of 'gray_variants'"):
        open_dataset(path)
    dataset = scan(path, SceneSource(world("noisy-tv")), config, resume=True, progress=False)
    assert dataset.complete and str(verify_dataset(path)).endswith("OK")


def test_layouts_hold_distractors_and_refuse_bad_ones_naming_the_field(tmp_path):
    layout = layout_from_dict(
        world("flicker")
        | {"distractors": [{"kind": "flicker", "region_mm": list(REGION), "intensity": [-0.5, 0.5]}]}
    )
    path = save_layout(layout, tmp_path / "bed.json")
    assert load_layout(path) == layout and layout.distractors[0].intensity == (-0.5, 0.5)
    assert json.loads(path.read_text())["version"] == 1
    default = load_layout(asset_path("default_bed.json"))  # a file from before distractors
    assert default.distractors == () and "distractors" not in default.to_dict()
    document = BED.to_dict()
    for distractor, named in [
        ({"kind": "tv", "region_mm": list(REGION)}, r"distractors\[0\]\.kind: unknown kind 'tv'"),
        (
            {"kind": "wind", "region_mm": [500, 300, 500, 450]},
            r"distractors\[0\]\.region_mm: .* empty region",
        ),
        (
            {"kind": "wind", "region_mm": [500, 300, 1200, 450]},
            r"distractors\[0\]\.region_mm: .* leaves the bed",
        ),
        ({"kind": "wind", "region_mm": list(REGION), "tiles": 4}, r"distractors\[0\]: unknown key 'tiles'"),
        (
            {"kind": "flicker", "region_mm": list(REGION), "intensity": [1, -1]},
            r"distractors\[0\]\.intensity",
        ),
        ({"kind": "noisy-tv", "region_mm": list(REGION), "tiles": 0}, r"distractors\[0\]\.tiles"),
    ]:
        with pytest.raises(LayoutError, match=named):
            layout_from_dict(document | {"distractors": [distractor]})
    lights = [{"kind": "flicker", "region_mm": list(REGION)}] * 7
    with pytest.raises(LayoutError, match="more than 6 flicker lights"):
        layout_from_dict(document | {"distractors": lights})


def test_the_world_section_sizes_its_square_by_dose_and_refuses_bad_values():
    world_config = WorldConfig(distractor="wind", dose=0.25, center_x_mm=300.0, center_y_mm=400.0)
    ((x0, y0, x1, y1),) = world_config.regions_mm(WORKSPACE_MM)
    assert (x1 - x0) * (y1 - y0) == pytest.approx(0.25 * 750.0**2) and ((x0 + x1) / 2, (y0 + y1) / 2) == (
        300.0,
        400.0,
    )
    config = with_overrides(
        RunConfig(), {"world.distractor": "flicker", "world.dose": 1, "world.variants": 4}
    )
    assert config_from_dict(tomllib.loads(to_toml(config))) == config
    for key, value, message in [
        ("world.dose", 0.0, r"world\.dose = 0\.0 is out of range; it must be in \(0, 1\]"),
        ("world.dose", 1.5, r"world\.dose = 1\.5 is out of range"),
        ("world.dose", float("nan"), r"world\.dose = nan"),
        (
            "world.distractor",
            "tv",
            r"world\.distractor = 'tv'; choose one of none, noisy-tv, noise-screen, wind, flicker",
        ),
        ("world.variants", 0, r"world\.variants = 0 is out of range"),
    ]:
        with pytest.raises(ValueError, match=message):
            with_overrides(RunConfig(), {key: value})


def test_contaminated_says_which_views_see_the_runs_distractor():
    config = with_overrides(
        RunConfig(), {"world.distractor": "noisy-tv", "world.dose": 0.04, "world.center_x_mm": 150.0}
    )
    positions = np.array(
        [[150.0, 375.0], [150.0 + 75 + 166 + 5, 375.0], [150.0 + 75 + 166 + 20, 375.0], [700.0, 700.0]]
    )
    np.testing.assert_array_equal(contaminated(config, positions), [True, True, False, False])
    assert not contaminated(RunConfig(), positions).any()


def lettuce_agent(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    from agent.cli.main import main

    monkeypatch.setattr(sys, "argv", ["lettuce-agent", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    return exit_info.value.code, capsys.readouterr().err


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (["world.distractor=wind", "world.dose=0"], r"world\.dose = 0\.0 is out of range"),
        (["world.distractor=wind", "world.dose=1.2"], r"world\.dose = 1\.2 is out of range"),
        (["world.distractor=lava"], r"world\.distractor = 'lava'; choose one of"),
        (["world.goals_inside=2"], r"world\.goals_inside = 2 with world\.distractor = 'none'"),
        (
            ["world.distractor=flicker", "world.center_x_mm=900"],
            r"world\.center_x_mm, world\.center_y_mm = \(900, 375\) .* outside the bed",
        ),
        (
            ["world.distractor=wind", "simulator.kind=replay", "simulator.dataset={d}/any.zarr"],
            r"world\.distractor = 'wind' is added to the bed",
        ),
        (["simulator.layout={d}/bad.json"], r"bad\.json: distractors\[0\]\.kind: unknown kind 'lava'"),
    ],
)
def test_the_agent_refuses_a_bad_world_naming_the_field_and_writes_nothing(
    monkeypatch, capsys, tmp_path, settings, message
):
    (tmp_path / "bad.json").write_text(
        json.dumps(BED.to_dict() | {"distractors": [{"kind": "lava", "region_mm": list(REGION)}]})
    )
    out = tmp_path / "run"
    sets = [
        arg for setting in ["simulator.kind=live", *settings] for arg in ("--set", setting.format(d=tmp_path))
    ]
    code, error = lettuce_agent(monkeypatch, capsys, "run", "-o", str(out), "-q", *sets)
    assert code == 2 and error.startswith("error: ") and len(error.strip().splitlines()) == 1
    assert re.search(message, error), error
    assert not out.exists()


@pytest.mark.parametrize(
    "world_settings",
    [
        {"simulator.kind": "live", "world.distractor": "noisy-tv"},
        {
            "simulator.kind": "replay",
            "simulator.scan_spacing_mm": 100.0,
            "world.distractor": "wind",
            "world.variants": 3,
        },
    ],
    ids=["live-noisy-tv", "replay-wind"],
)
def test_a_run_in_a_world_killed_with_sigkill_resumes_with_the_uninterrupted_metrics(
    assets, tmp_path, monkeypatch, world_settings
):
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))  # the killed run's too: it inherits it
    values = {
        "simulator.spacing_mm": 100.0,
        "data.images": str(assets / "images.npz"),
        "cae.checkpoint": str(assets / "cae" / "cae.pt"),
        "loop.checkpoint_every": 40,
        "iterations": 80,
        "world.dose": 0.5,
        "seed": 3,
    }
    config = with_overrides(RunConfig(), values | world_settings)
    start_run(config, tmp_path / "reference", progress=False)
    (tmp_path / "config.toml").write_text(to_toml(config))
    reference = run_arrays(tmp_path / "reference" / "metrics.npz")
    assert_a_killed_run_resumes_identically(
        tmp_path / "killed", reference, "--config", str(tmp_path / "config.toml")
    )
