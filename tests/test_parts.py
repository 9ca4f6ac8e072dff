"""The loop's options as parts: the table, each part's hooks, and a new part plugged in by
its table entry alone (real loop, real replay, real torch fits)."""

from __future__ import annotations

import ast
import inspect
import textwrap
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from agent.learner import part_table
from agent.learner.config import InterestConfig
from agent.learner.interest import InterestModel
from agent.learner.loop import PE_REFERENCES, new_state, run_iterations
from agent.learner.memory import EpisodicMemory
from agent.learner.modalities import Modalities
from agent.learner.moving_goals import OnlineGoals
from agent.learner.online_cae import OnlineCAE
from agent.learner.parts import LoopPart, LoopView, Step
from agent.runs.config import RunConfig, with_overrides

OPTION_WORDS = ("online", "moving", "modalities", "som", "while_filling", "lp_on_random", "authors")


def test_run_iterations_names_no_option():
    """The loop's body reads as the paper's steps: no option's name, field or branch in it."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(run_iterations)))
    names = {node.id for node in ast.walk(tree) if isinstance(node, ast.Name)}
    names |= {node.attr for node in ast.walk(tree) if isinstance(node, ast.Attribute)}
    strings = {
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and isinstance(node.value, str)
    }
    named = sorted(n for n in names | strings if any(word in n.lower() for word in OPTION_WORDS))
    assert named == []
    assert "pe ==" not in inspect.getsource(run_iterations)


def test_the_table_names_each_part_by_its_key_and_the_config_picks_them():
    assert list(part_table.PARTS) == ["online_cae", "moving_goals", "modalities", "growth"]
    assert all(part.key == key for key, part in part_table.PARTS.items())
    options = {
        "cae.online": True,
        "goals.strategy": "som-online",
    }
    assert part_table.enabled_parts(RunConfig()) == []
    assert part_table.enabled_parts(with_overrides(RunConfig(), options)) == [OnlineCAE, OnlineGoals]
    assert part_table.enabled_parts(with_overrides(RunConfig(), {"modality.use": "gray+depth"})) == [
        Modalities
    ]
    keeping = [part for part in part_table.PARTS.values() if part.keeps_images]
    assert keeping == [OnlineCAE]  # only the online CAE re-encodes kept images


def test_memory_is_ready_at_once_or_only_when_full_as_the_authors_had_it():
    rng = np.random.default_rng(0)
    paper, authors = EpisodicMemory(4, 0.1), EpisodicMemory(4, 0.1, wait_until_full=True)
    assert paper.ready and not authors.ready
    for memory in (paper, authors):
        memory.add(np.zeros((4, 2)), np.zeros((4, 32)), rng)
    assert paper.ready and authors.ready
    assert EpisodicMemory(0, 0.1, wait_until_full=True).ready  # no memory: nothing to wait for


def test_random_commands_update_lp_unless_the_authors_rule_skips_them():
    paper, authors = InterestModel(2), InterestModel(2, InterestConfig(lp_on_random_command=False))
    for model in (paper, authors):
        model.observe(0, 3.0, True, np.zeros(32), np.zeros(32))
        model.observe(1, 2.0, False, np.zeros(32), np.zeros(32))
    np.testing.assert_allclose(paper.lp, [np.tanh(3.0), np.tanh(2.0)])
    np.testing.assert_allclose(authors.lp, [0.0, np.tanh(2.0)])
    assert list(authors.attempts) == [0, 1]


def test_pe_references_the_last_image_seen_or_the_goal():
    goal, codes = np.full(32, 7.0), np.arange(96.0).reshape(3, 32)
    np.testing.assert_array_equal(PE_REFERENCES["observation"](goal, codes), codes[-1])
    np.testing.assert_array_equal(PE_REFERENCES["goal"](goal, codes), goal)


@dataclass
class _Samples:
    positions_mm: np.ndarray
    gray: np.ndarray
    times_s: np.ndarray | None = None
    images: dict | None = None
    grid_index: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.positions_mm)


def _samples(positions_mm: np.ndarray) -> _Samples:
    gray = np.full((len(positions_mm), 64, 64), 90, np.uint8)
    return _Samples(np.asarray(positions_mm, np.float64), gray, images={"gray": gray})


def _step(codes: np.ndarray, modality: int = 0, iteration: int = 3) -> Step:
    return Step(
        iteration, goal=1, modality=modality, samples=_samples(np.zeros((len(codes), 2))), codes=codes
    )


def test_moving_goals_aim_at_their_nodes_and_move_with_what_is_seen():
    rng = np.random.default_rng(0)
    goals = OnlineGoals(rng.normal(size=(9, 32)), rate=0.05, radius=1.0, iterations=100)
    start = goals.codes.copy()
    assert goals.aimed_goal_codes(np.zeros((9, 32))) is goals.codes
    goals.on_samples(_step(rng.normal(loc=3.0, size=(5, 32))))
    assert np.abs(goals.codes - start).sum() > 0


def test_modalities_record_the_chosen_modality_and_encode_every_modality():
    modalities = Modalities(("gray", "depth"), [object()])
    modalities.on_samples(_step(np.zeros((2, 64)), modality=1))
    modalities.on_samples(_step(np.zeros((2, 64)), modality=0))
    assert modalities.chosen == [1, 0]
    assert modalities.arrays()["it_modality"].tolist() == [1, 0]


class _Counting(LoopPart):
    """A new option: counts its hooks and aims every goal at zero codes."""

    key = "counting"
    calls: list[str]

    @classmethod
    def enabled(cls, config: object) -> bool:
        return True

    @classmethod
    def build(cls, config: object, inputs: object) -> _Counting:
        part = cls()
        part.calls = []
        return part

    def aimed_goal_codes(self, codes: np.ndarray) -> np.ndarray:
        return np.zeros_like(codes)

    def on_samples(self, step: Step) -> None:
        self.calls.append(f"samples {step.iteration}")

    def after_fit(self) -> None:
        self.calls.append("fit")

    def after_iteration(self, state: LoopView) -> None:
        self.calls.append(f"counted {state.iteration}")

    def arrays(self) -> dict[str, np.ndarray]:
        return {"it_counting": np.array([c.startswith("samples") for c in self.calls])}

    def state_dict(self) -> dict:
        return {"calls": list(self.calls)}


class _StillCamera:
    """A replay-like simulator: every sample the same 64 x 64 image."""

    workspace_mm = (0.0, 750.0)
    gray_shape = (64, 64)

    def move_to(self, x: float, y: float, clip: bool = False) -> _Samples:
        return _samples(np.linspace([0.0, 0.0], [x, y], 8))


def test_a_new_part_is_one_table_entry_and_the_loop_calls_its_hooks(monkeypatch):
    from agent.learner.motor import MotorSpace
    from agent.learner.targets import Targets
    from agent.networks.cae import CAE

    monkeypatch.setitem(part_table.PARTS, _Counting.key, _Counting)
    config = with_overrides(RunConfig(), {"iterations": 4, "memory.mem_size": 1, "loop.metrics_every": 2})
    torch.manual_seed(0)
    cae = CAE("fast").eval()
    state = new_state(config)
    state.parts = part_table.build_parts(config, inputs=None)
    goal_codes = np.random.default_rng(0).normal(size=(9, 32)).astype(np.float32)
    targets = Targets(
        goal_codes,
        np.full((9, 2), 0.5),
        goal_codes,
        np.random.default_rng(1).random((9, 2)),
        MotorSpace(0.0, 750.0),
    )
    run_iterations(state, config, _StillCamera(), cae, targets)
    calls = state.parts[0].calls
    expected = []
    for iteration, fits in enumerate(state.log.fits):
        expected += [f"samples {iteration}", *["fit"] * fits, f"counted {iteration + 1}"]
    assert calls == expected and sum(state.log.fits) > 0
    assert state.state_dict()["counting"] == {"calls": calls}
    assert len(state.arrays()["it_counting"]) == len(calls)
    assert state.goal_codes(targets).sum() == 0  # its goal codes are the ones aimed at


def test_the_state_names_parts_by_key():
    config = with_overrides(RunConfig(), {"modality.use": "gray+depth"})
    state = new_state(config)
    assert len(state.pairs) == 2 and state.part("modalities") is None  # parts come with the inputs


def test_a_divergence_names_every_learning_rate_in_play_the_online_cae_s_too():
    from agent.learner.loop import check_finite
    from agent.learner.online_cae import random_cae

    config = with_overrides(RunConfig(), {"cae.online": True, "cae.online_lr": 1e30})
    state = new_state(config)
    gray = np.zeros((2, 64, 64), np.uint8)
    state.parts = [OnlineCAE(random_cae("fast", 0), config.cae, gray, gray, 0)]
    check_finite(np.array([0.5, 0.5]), state, config)  # finite: nothing to say
    with pytest.raises(ValueError, match=r"lower models.lr \(now 0.0014\) or cae.online_lr \(now 1e\+30\)"):
        check_finite(np.array([np.nan, 0.5]), state, config)
