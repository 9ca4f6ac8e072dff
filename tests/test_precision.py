"""The CAE's precision per machine: the faster of bf16 and float32, measured once, cached, overridable."""

from __future__ import annotations

import json

import pytest
import torch

from agent.networks import precision
from agent.networks.cae import CAE, autocast, to_tensor, training_speed


@pytest.fixture
def cold_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path))
    monkeypatch.delenv(precision.ENV_VAR, raising=False)
    monkeypatch.setattr(precision, "_measurements", {})
    return tmp_path / "agent" / "precision.json"


def timings(bf16: float, float32: float, calls: list | None = None):
    def measure(which: str, preset: str, device: str) -> float:
        if calls is not None:
            calls.append((which, preset, device))
        return {"bf16": bf16, "float32": float32}[which]

    return measure


@pytest.mark.parametrize(("bf16", "float32", "chosen"), [(150.0, 400.0, "float32"), (900.0, 300.0, "bf16")])
def test_the_choice_is_the_faster_of_the_two_measured(cold_cache, bf16, float32, chosen):
    assert precision.cae_precision("cpu", "paper", timings(bf16, float32)) == chosen
    assert precision.chosen_precisions()["cpu paper"] == chosen


def test_the_measurement_is_cached_per_machine_and_reused(cold_cache, monkeypatch):
    calls: list = []
    assert precision.cae_precision("cpu", "fast", timings(150.0, 400.0, calls)) == "float32"
    assert sorted(calls) == [("bf16", "fast", "cpu"), ("float32", "fast", "cpu")]
    (entry,) = json.loads(cold_cache.read_text()).values()
    assert entry == {"precision": "float32", "images_per_s": {"bf16": 150.0, "float32": 400.0}}
    key = next(iter(json.loads(cold_cache.read_text())))
    assert precision.device_model() in key and torch.__version__ in key

    monkeypatch.setattr(precision, "_measurements", {})  # a new process: only the file remains
    assert precision.cae_precision("cpu", "fast", timings(900.0, 1.0, calls)) == "float32"
    assert len(calls) == 2
    precision.cae_precision("cpu", "paper", timings(900.0, 1.0, calls))  # another preset: measured
    assert len(calls) == 4


@pytest.mark.parametrize("override", ["bf16", "float32"])
def test_the_environment_variable_overrides_the_measurement(cold_cache, monkeypatch, override):
    monkeypatch.setenv(precision.ENV_VAR, override)

    def never(*_: str) -> float:
        raise AssertionError("measured despite the override")

    assert precision.cae_precision("cpu", "fast", never) == override
    assert not cold_cache.exists()
    with autocast("cpu", "fast"):  # what the CAE computes in
        code = CAE("fast").encoder(to_tensor(torch.zeros(2, 64, 64, dtype=torch.uint8).numpy()))
    assert code.dtype == {"bf16": torch.bfloat16, "float32": torch.float32}[override]


def test_a_misspelt_override_is_refused(cold_cache, monkeypatch):
    monkeypatch.setenv(precision.ENV_VAR, "fp16")
    with pytest.raises(ValueError, match="LETTUCE_AGENT_CAE_PRECISION='fp16'; choose auto, bf16 or float32"):
        precision.cae_precision("cpu", "fast", training_speed)


def test_a_real_measurement_gives_both_speeds(cold_cache):
    chosen = precision.cae_precision("cpu", "fast", training_speed)
    (entry,) = json.loads(cold_cache.read_text()).values()
    speeds = entry["images_per_s"]
    assert set(speeds) == {"bf16", "float32"} and min(speeds.values()) > 0
    assert chosen == precision.faster(speeds)
