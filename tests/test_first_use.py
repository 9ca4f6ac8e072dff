"""A first run says, before it starts, what it will scan and train, how long that takes here
and how to skip it: one line each on stderr, under --quiet too."""

from __future__ import annotations

import json
import re
import sys

import pytest

from agent.cli.main import main
from agent.runs.first_use import duration


def test_a_cold_run_announces_its_scan_and_cae_training_under_quiet(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("LETTUCE_MJ_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("LETTUCE_AGENT_CAE_PRECISION", "float32")  # no measurement: seconds saved
    tiny = ["simulator.scan_spacing_mm=200", "cae.epochs=2", "data.test_size=4", "goals.count=4"]
    args = ["run", "-o", str(tmp_path / "run"), "--quiet", "--json", "--iterations", "10"]
    monkeypatch.setattr(sys, "argv", ["lettuce-agent", *args, *(f"--set={item}" for item in tiny)])
    with pytest.raises(SystemExit) as exit_info:
        main()
    assert exit_info.value.code in (0, None)
    out, err = capsys.readouterr()
    notices = [line for line in err.splitlines() if line.startswith("first use: ")]
    assert len(notices) == 2, err
    scan, cae = notices
    assert re.search(r"scanning the bed .*\(16 images every 200 mm.*, about \d+ (s|min)", scan), scan
    assert "simulator.dataset" in scan
    assert re.search(r"training the gray CAE \(fast, 2 epochs on 16 images.*, about \d+ (s|min)", cae), cae
    assert "--cae" in cae and "cae.checkpoint" in cae
    summary = json.loads(out)
    assert summary["provenance"]["cae_precision"] == {"cpu fast": "float32"}


@pytest.mark.parametrize(
    ("seconds", "text"), [(0.2, "1 s"), (40, "40 s"), (720, "12 min"), (45000, "12.5 h")]
)
def test_durations_read_in_the_unit_that_fits(seconds, text):
    assert duration(seconds) == text
