"""The emulator answers the differential corpus as Grbl 1.1h itself answered it.

``data/grbl_differential/corpus.json`` holds the cases, ``transcripts.json`` what a grbl-sim
build of the unchanged firmware answered to each step (recorded by
``scripts/grbl_transcripts.py``). Each case starts the emulator in-process, over the gantry's
MuJoCo model, with the corpus's settings (the emulator's own ``$$``), unlocked with ``$X``, at
0,0,0. Steps: a line (ending in a line end) is answered once it is planned, or once done where
Grbl answers then (a dwell); ``<wait>`` sends ``G4P0``, answered once nothing moves, and does
not keep that answer (so the firmware's and the emulator's state both see the dwell);
``<idle>`` runs simulated time until nothing moves, where a dwell would not answer (a hold, a
jog: the firmware was polled with ``?``, reports not kept); anything else is sent as real-time
bytes.

A case's answers are compared as one list of lines, after these normalisations:

- grbl-sim's input pins read as triggered: its ``Pn:`` field is dropped;
- the build date in ``[VER:1.1h.<date>:...]`` is the build's, not Grbl's behaviour;
- while the machine moves (``Run``, ``Jog``, ``Hold:1``, ``Home``), the position and feed in a
  report depend on when ``?`` arrived: they are not compared, nor any position once a
  real-time command or a line has reached the machine while it moved (where it stopped);
- after an ``<idle>`` step the number of reports polled differs, and so does which of the
  next reports carry ``WCO`` and ``Ov``: those fields are not compared after one.

A case whose answers still differ for a reason the emulator keeps is listed in
``KNOWN_DIFFERENCES`` with that reason (and in the README's emulator section).

Arcs: ``arc_blocks.json`` holds, for the corpus's ``arcs`` cases, the end of every block the
firmware planned (grbl-sim's block trace, in steps); the emulator's segments of the same arcs
end on the same steps, to one step (the firmware computes in single precision).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from lettuce_mj.grbl.machine import Machine
from lettuce_mj.grbl.motion import Axes, Segment
from lettuce_mj.grbl.protocol import Protocol
from lettuce_mj.sim._gl import import_mujoco

mujoco = import_mujoco()

DATA = Path(__file__).parent / "data" / "grbl_differential"
CORPUS = json.loads((DATA / "corpus.json").read_text())
TRANSCRIPTS = json.loads((DATA / "transcripts.json").read_text())
ARC_BLOCKS = json.loads((DATA / "arc_blocks.json").read_text())
WAIT, IDLE, RESET = "<wait>", "<idle>", "\x18"
MAX_SIM_S = 60.0  # a step that runs longer than this in simulated time is a hang
MOVING = ("Run", "Jog", "Hold:1", "Home")
INTERRUPTS = ("!", "\x85", RESET)

_DEFAULTS = (
    "the emulator restores its own defaults (the X-Carve's, those of the corpus), Grbl its compile-time ones"
)
_PROBE = (
    "grbl-sim's probe input reads as triggered, so the firmware alarms at once (ALARM:4); "
    "the emulator's probe never touches (the bed is not probed): G38.2 ends in ALARM:5, G38.3 quietly"
)
_END_STOP = (
    "with soft limits off Grbl counts steps past the travel; the simulated carriage stops at its joint's end"
)
KNOWN_DIFFERENCES: dict[str, str] = {
    "settings/rst-dollar": _DEFAULTS,
    "settings/rst-star": _DEFAULTS,
    "check/probe-g38-2-live": _PROBE,
    "check/probe-g38-3-live": _PROBE,
    "beyond/g38-2-no-f-after-g1f": _PROBE,
    "alarms/soft-limits-off": _END_STOP,
    "alarms/soft-limits-off-z": _END_STOP,
    "realtime/safety-door": "the camera gantry has no safety door: 0x84 is ignored (Grbl opens Door)",
}


def ends_answer(lines: list[str]) -> bool:
    return bool(lines) and (lines[-1] == "ok" or lines[-1].startswith(("error:", "ALARM:")))


class Replay:
    """One emulator, in-process: the corpus's steps in, the answers to each step out."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.machine = Machine(Axes(model, mujoco.MjData(model)))
        self.protocol = Protocol(self.machine)
        self.max_steps = int(MAX_SIM_S / model.opt.timestep)
        self._answer("$X\n")

    def _answer(self, data: str) -> list[str]:
        self.protocol.receive(data.encode("latin-1"))
        self.protocol.run_lines()
        return self._taken()

    def _taken(self) -> list[str]:
        lines = self.machine.out[:]
        self.machine.out.clear()
        return lines

    def _run_until(self, done) -> list[str]:
        got: list[str] = []
        for _ in range(self.max_steps):
            got += self._taken()
            if done(got) or not self.machine.needs_time:
                break
            self.machine.step()
            self.protocol.run_lines()
        return got + self._taken()

    def step(self, step: str) -> list[str]:
        if step == WAIT and not self.machine.critical:  # as the firmware was sent: G4P0
            got = self._answer("G4P0\n")
            got += [] if ends_answer(got) else self._run_until(ends_answer)
            return got[:-1] if ends_answer(got) else got
        if step in (WAIT, IDLE):
            return self._run_until(lambda got: False)
        got = self._answer(step)
        if step.endswith(("\n", "\r")) and not ends_answer(got):
            got += self._run_until(ends_answer)
        return got


def normalised(case: dict, answers: list[list[str]]) -> list[str]:
    """A case's answers as one list, with what timing decides left out (see the module's doc)."""
    lines: list[str] = []
    moving = interrupted = idled = False
    for step, answer in zip(case["steps"], answers, strict=True):
        if step in (WAIT, IDLE):
            moving, idled = False, idled or step == IDLE
        elif moving and (step in INTERRUPTS or step.endswith("\n")):
            interrupted = True
        if step.endswith("\n") and not step.startswith("$") or step.upper().startswith("$J="):
            moving = True
        lines += [
            _report(line, interrupted, idled) if line.startswith("<") else _version(line) for line in answer
        ]
    return lines


def _version(line: str) -> str:
    return re.sub(r"^\[VER:1\.1h\.[^:]*:", "[VER:1.1h.*:", line)


def _report(line: str, interrupted: bool, idled: bool) -> str:
    fields = line.strip("<>").split("|")
    state, kept = fields[0], [fields[0]]
    for field in fields[1:]:
        name, _, value = field.partition(":")
        if name == "Pn" or (idled and name in ("WCO", "Ov", "A")):
            continue
        if name in ("MPos", "WPos") and (interrupted or state in MOVING):
            value = "*"
        if name in ("FS", "F") and state in MOVING:
            value = "*," + value.split(",")[-1] if "," in value else "*"
        kept.append(f"{name}:{value}")
    return "<" + "|".join(kept) + ">"


def replayed(model: mujoco.MjModel, case: dict) -> list[list[str]]:
    replay = Replay(model)
    return [replay.step(step) for step in case["steps"]]


CASES = [case for case in CORPUS["cases"] if case["id"] in TRANSCRIPTS]


def test_the_corpus_is_recorded_and_sized_as_promised():
    groups = {case["group"] for case in CORPUS["cases"]}
    assert len(groups) == 12
    assert len(CORPUS["cases"]) >= 400
    assert [case["id"] for case in CASES] == [case["id"] for case in CORPUS["cases"]], "record every case"
    assert set(KNOWN_DIFFERENCES) <= set(TRANSCRIPTS)


def test_the_corpus_starts_from_the_emulators_settings(one_marker_scene):
    replay = Replay(one_marker_scene.model)
    assert replay.step("$$\n") == [*CORPUS["settings"], "ok"]


@pytest.mark.parametrize("case", CASES, ids=[case["id"] for case in CASES])
def test_the_emulator_answers_as_the_firmware(one_marker_scene, case):
    expected = normalised(case, TRANSCRIPTS[case["id"]])
    got = normalised(case, replayed(one_marker_scene.model, case))
    if case["id"] in KNOWN_DIFFERENCES:
        assert got != expected, f"{case['id']} now matches: take it off KNOWN_DIFFERENCES"
        return
    assert got == expected


def planned_path_mm(model: mujoco.MjModel, steps: list[str]) -> tuple[np.ndarray, Machine]:
    """The start and the ends of the moves the emulator plans for an arc case (its last step,
    a wait, left out), in mm."""
    replay = Replay(model)
    for step in steps[:-1]:
        replay.step(step)
    motion = replay.machine.motion
    segments = [item for item in (motion.current, *motion.queue) if isinstance(item, Segment)]
    return np.array([segments[0].start, *(segment.end for segment in segments)]), replay.machine


def distance_to_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Each point's distance to the polyline ``path``."""
    starts, ends = path[:-1], path[1:]
    along = ends - starts
    lengths = np.maximum((along**2).sum(axis=1), 1e-12)
    share = np.clip(((points[:, None, :] - starts) * along).sum(axis=2) / lengths, 0.0, 1.0)
    nearest = starts + share[..., None] * along
    return np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1)


@pytest.mark.parametrize("case", CORPUS["arcs"], ids=[case["id"] for case in CORPUS["arcs"]])
def test_arcs_follow_the_firmwares_path_and_end_on_its_step(one_marker_scene, case):
    """grbl-sim's step trace samples the position (in steps) as the stepper takes each block
    in: points on the firmware's path, which lie on the emulator's segments within the arc
    tolerance and a step; the last is where the arc ends, the same step in both."""
    path, machine = planned_path_mm(one_marker_scene.model, case["steps"])
    per_mm = machine.settings.steps_per_mm
    samples = np.array(ARC_BLOCKS[case["id"]]) / per_mm
    arc = samples[1:]  # the first block is the move to the arc's start
    assert len(arc) >= len(path) // 2, "the trace samples most blocks"
    assert np.array_equal(np.round(arc[-1] * per_mm), np.round(path[-1] * per_mm))
    step = float(np.linalg.norm(1.0 / per_mm))
    assert distance_to_path(arc, path).max() <= machine.settings.values[12] + step
