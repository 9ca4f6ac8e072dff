"""Record a grbl-sim build of Grbl 1.1h's answers to the differential corpus, as transcripts.

    python scripts/grbl_transcripts.py --sim PATH/grbl_sim.exe [--jobs 2] [--only CASE_ID ...]

The corpus (``tests/data/grbl_differential/corpus.json``) lists cases; each starts the firmware
afresh from an EEPROM holding the emulator's ``$$`` (written once by sending those settings),
unlocks it with ``$X`` and sends the case's steps. What the firmware answers to each step is
written to ``tests/data/grbl_differential/transcripts.json`` (only the cases run are replaced),
which ``tests/test_grbl_differential.py`` replays against the emulator. For the corpus's
``arcs``, grbl-sim's step trace (the position as each block ends, in steps) goes to
``arc_blocks.json``. The project's tests read these committed files and never need the
firmware.

grbl-sim reads its input with buffered stdio behind a ``select``: bytes that arrive together
wait for the next byte, so each byte is written alone once the previous one has been read.
Each firmware is pinned to a CPU of its own (its threads race on a loaded machine); a run
that shows a race (a reset without its banner, a line left unanswered) is run again. Steps
are read as ``tests/test_grbl_differential.py`` documents them.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import pty
import re
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import termios
import time
import tty
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

DATA = Path(__file__).resolve().parent.parent / "tests" / "data" / "grbl_differential"
CORPUS, TRANSCRIPTS, BLOCKS = DATA / "corpus.json", DATA / "transcripts.json", DATA / "arc_blocks.json"
BLOCK_TRACE_S = "1000"  # grbl-sim's step trace every so many seconds: only as each block ends
WAIT, IDLE, RESET, TRIES = "<wait>", "<idle>", "\x18", 3
STEP_TIMEOUT_S, QUIET_S, WAIT_TIMEOUT_S, ARRIVAL_S = 5.0, 0.12, 180.0, 0.003
BUSY_STATES = ("Run", "Jog", "Home", "Hold:1")
HOLDS = ("!", "M0\n", "$SLP\n")  # steps after which lines may wait for a resume or a reset
CRITICAL_ALARMS, CRITICAL_MESSAGE = ("ALARM:1", "ALARM:2"), "[MSG:Reset to continue]"
SIM_CLOCK_LINE = re.compile(r"\d+ \d+\.\d+")  # grbl-sim's own line on each '%' it reads: its clock


class RaceError(RuntimeError):
    """grbl-sim lost or garbled a byte: the run is not a transcript of the firmware."""


class Firmware:
    """One grbl-sim process on a pseudo-terminal, in its own directory (its EEPROM file)."""

    def __init__(self, sim: Path, workdir: Path, cpu: int = 0, blocks: Path | None = None) -> None:
        """``blocks``: where grbl-sim writes the position (steps) at the end of each block."""
        self.master, self.slave = pty.openpty()
        tty.setraw(self.slave)
        trace = ["-r", BLOCK_TRACE_S, "-s", str(blocks)] if blocks else ["-s", os.devnull]
        command = [str(sim), "-n", *trace, "-b", os.devnull]
        if shutil.which("taskset"):
            command = ["taskset", "-c", str(cpu), *command]
        self.process = subprocess.Popen(command, stdin=self.slave, stdout=self.slave, cwd=workdir)
        self.pending = ""

    def write(self, data: str) -> None:
        for char in data:
            os.write(self.master, char.encode("latin-1"))
            seen_by = time.monotonic() + ARRIVAL_S  # a pty passes bytes on a little later
            while not self._unread() and time.monotonic() < seen_by:
                time.sleep(0.0001)
            deadline = time.monotonic() + STEP_TIMEOUT_S
            while self._unread() and time.monotonic() < deadline:
                time.sleep(0.0002)

    def _unread(self) -> int:
        raw = fcntl.ioctl(self.slave, termios.FIONREAD, struct.pack("i", 0))
        return int(struct.unpack("i", raw)[0])

    def lines(self, until, timeout_s: float = STEP_TIMEOUT_S) -> list[str]:
        """Lines read until ``until(lines)`` holds and the line has been quiet, or the timeout."""
        got: list[str] = []
        deadline, done_at = time.monotonic() + timeout_s, None
        while time.monotonic() < deadline:
            if done_at is None and until(got):
                done_at = time.monotonic()
            if done_at is not None and time.monotonic() - done_at > QUIET_S:
                break
            ready, _, _ = select.select([self.master], [], [], 0.01)
            if not ready:
                continue
            self.pending += os.read(self.master, 4096).decode("latin-1")
            *complete, self.pending = self.pending.split("\n")
            got.extend(
                line.rstrip("\r") for line in complete if not SIM_CLOCK_LINE.fullmatch(line.rstrip("\r"))
            )
            if complete:
                done_at = None
        return got

    def close(self, save: bool = False) -> None:
        """Stop grbl-sim; ``save``: shut it down cleanly, which writes its EEPROM file."""
        if not save:
            self.process.kill()
        try:
            os.write(self.master, b"\x06")  # Ctrl-F: grbl-sim saves its EEPROM and exits
            self.process.wait(5)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        os.close(self.master)
        os.close(self.slave)


def ends_answer(lines: list[str]) -> bool:
    """An answer is complete; a limit alarm's once its message is out: Grbl drops a reset that
    comes before (it clears the reset flag as it enters the critical state)."""
    if any(line in CRITICAL_ALARMS for line in lines):
        return CRITICAL_MESSAGE in lines
    return bool(lines) and (lines[-1] == "ok" or lines[-1].startswith(("error:", "ALARM:")))


def broken(steps: list[str], answers: list[list[str]]) -> bool:
    """Whether a run shows one of grbl-sim's races: a reset without its banner, or a line left
    unanswered while nothing holds the firmware (an alarm's critical state, a hold, a pause)."""
    holding = False
    for step, answer in zip(steps, answers, strict=True):
        if step == RESET and not any(line.startswith("Grbl ") for line in answer):
            return True
        holding = holding or step in HOLDS or any(line.startswith("ALARM:") for line in answer)
        if step.endswith("\n") and not holding and not ends_answer(answer):
            return True
    return False


def run_step(firmware: Firmware, step: str, critical: bool = False, holding: bool = False) -> list[str]:
    """Send one step and read what answers it (a wait step answers nothing). ``critical``: an
    alarm has stopped the firmware, which now answers a reset only; ``holding``: a line may
    wait for a resume (else it is given time: an arc's ok comes once its segments are planned)."""
    if step in (WAIT, IDLE) and critical:
        return firmware.lines(lambda got: True, timeout_s=1.0)
    if step == WAIT:  # a dwell answers once the planned motion is done; its answer is not kept
        firmware.write("G4P0\n")
        got = firmware.lines(ends_answer, timeout_s=WAIT_TIMEOUT_S)
        return got[:-1] if ends_answer(got) else got
    if step == IDLE:  # poll until nothing moves; the reports are not kept, other lines are
        kept: list[str] = []
        deadline = time.monotonic() + WAIT_TIMEOUT_S
        while time.monotonic() < deadline:
            firmware.write("?")
            got = firmware.lines(lambda got: any(line.startswith("<") for line in got), timeout_s=QUIET_S * 4)
            reports = [line for line in got if line.startswith("<")]
            kept += [line for line in got if not line.startswith("<")]
            # no report: the machine answers only a reset now (the critical state of an alarm)
            if not reports or not reports[-1].startswith(tuple("<" + busy for busy in BUSY_STATES)):
                return kept
            time.sleep(0.05)
        raise TimeoutError("the firmware is still moving after a wait step")
    firmware.write(step)
    if step.endswith(("\n", "\r")):
        return firmware.lines(ends_answer, timeout_s=STEP_TIMEOUT_S if holding else WAIT_TIMEOUT_S)
    if step == RESET:
        return firmware.lines(lambda got: any(line.startswith("Grbl ") for line in got))
    if step == "?":
        return firmware.lines(lambda got: any(line.startswith("<") for line in got))
    return firmware.lines(lambda got: True)


def configured_eeprom(sim: Path, settings: list[str], where: Path) -> Path:
    """An EEPROM file holding ``settings`` (``$N=value`` lines, homing before soft limits);
    written again where grbl-sim raced."""
    for _ in range(TRIES):
        firmware = Firmware(sim, where)
        try:
            firmware.lines(lambda got: any(line.startswith("Grbl ") for line in got))
            answers = [
                run_step(firmware, line + "\n") for line in sorted(settings, key=lambda s: s != "$22=1")
            ]
        finally:
            firmware.close(save=True)
        if all(answer[-1:] == ["ok"] for answer in answers):
            return where / "EEPROM.DAT"
    raise RuntimeError(f"the firmware did not take the settings {settings}: {answers}")


def run_case(sim: Path, eeprom: Path, steps: list[str], cpu: int) -> list[list[str]]:
    """The case's answers; run again (up to 3 times) where grbl-sim raced."""
    for _ in range(TRIES - 1):
        try:
            answers = run_once(sim, eeprom, steps, cpu)
        except RaceError:
            continue
        if not broken(steps, answers):
            return answers
    return run_once(sim, eeprom, steps, cpu)


def run_once(
    sim: Path, eeprom: Path, steps: list[str], cpu: int, blocks: Path | None = None
) -> list[list[str]]:
    """One run of a case; ``blocks``: where grbl-sim writes each block's end (steps)."""
    with tempfile.TemporaryDirectory() as workdir:
        shutil.copy(eeprom, Path(workdir) / "EEPROM.DAT")
        firmware = Firmware(sim, Path(workdir), cpu, blocks)
        try:
            firmware.lines(lambda got: any(line.startswith("[MSG:'$H'") for line in got))
            unlocked = run_step(firmware, "$X\n")
            if unlocked[-1:] != ["ok"]:
                raise RaceError(f"the firmware did not unlock: {unlocked}")
            answers: list[list[str]] = []
            critical = holding = False
            for step in steps:
                holding = holding or step in HOLDS
                answers.append(run_step(firmware, step, critical, holding or critical))
                critical = step != RESET and (
                    critical or any(line.startswith("ALARM:") for line in answers[-1])
                )
            return answers
        finally:
            firmware.close(save=blocks is not None)  # a clean exit writes the whole trace


def planned_blocks(sim: Path, eeprom: Path, steps: list[str], cpu: int) -> list[list[int]]:
    """Where each block the firmware ran for an arc case ended, in steps of each axis (grbl-sim's
    step trace prints the position as each block ends; its block trace misses blocks)."""
    for _ in range(TRIES):
        with tempfile.TemporaryDirectory() as where:
            trace = Path(where) / "steps.txt"
            try:
                answers = run_once(sim, eeprom, steps, cpu, trace)
            except RaceError:
                continue
            blocks: list[list[str]] = []  # each block's positions, the last one where it ended
            for line in trace.read_text().splitlines() if trace.exists() else []:
                if line.startswith("#"):
                    blocks.append([])
                elif line.strip() and blocks:
                    blocks[-1].append(line.split(None, 1)[1])
            if blocks and not broken(steps, answers):
                return [[int(value) for value in block[-1].split(",")[:3]] for block in blocks if block]
    raise RaceError(f"no complete block trace for {steps}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim", type=Path, required=True, help="a grbl-sim executable of Grbl 1.1h")
    parser.add_argument("--jobs", type=int, default=1, help="firmwares run at once, each on its own CPU")
    parser.add_argument("--only", nargs="*", default=None, help="case ids to record (default: all)")
    args = parser.parse_args(argv)
    if not (args.sim.is_file() and os.access(args.sim, os.X_OK)):
        print(f"--sim {args.sim}: not an executable file; give the path of a grbl-sim build", file=sys.stderr)
        return 2
    corpus = json.loads(CORPUS.read_text())
    cases = [case for case in corpus["cases"] if args.only is None or case["id"] in args.only]
    unknown = set(args.only or ()) - {case["id"] for case in cases} - {case["id"] for case in corpus["arcs"]}
    if unknown:
        print(f"--only: no such case {sorted(unknown)}; the ids are in {CORPUS}", file=sys.stderr)
        return 2
    transcripts = json.loads(TRANSCRIPTS.read_text()) if TRANSCRIPTS.exists() else {}
    arcs = [case for case in corpus["arcs"] if args.only is None or case["id"] in args.only]
    with tempfile.TemporaryDirectory() as setup:
        eeprom = configured_eeprom(args.sim.resolve(), corpus["settings"], Path(setup))
        cpus = [index % (os.cpu_count() or 1) for index in range(args.jobs)]
        with ThreadPoolExecutor(args.jobs) as pool:  # each worker's grbl-sim on a CPU of its own
            runs = {
                pool.submit(run_case, args.sim.resolve(), eeprom, case["steps"], cpus[at % args.jobs]): case[
                    "id"
                ]
                for at, case in enumerate(cases)
            }
            for number, run in enumerate(as_completed(runs), 1):
                transcripts[runs[run]] = run.result()
                save(transcripts, [case["id"] for case in corpus["cases"]])
                print(f"{number}/{len(cases)} {runs[run]}", file=sys.stderr)
        blocks = json.loads(BLOCKS.read_text()) if BLOCKS.exists() else {}
        for case in arcs:
            try:
                blocks[case["id"]] = planned_blocks(args.sim.resolve(), eeprom, case["steps"], 0)
            except RaceError as error:
                print(f"{case['id']}: {error}; run it again with --only", file=sys.stderr)
                continue
            write_json(BLOCKS, blocks)
            print(f"blocks of {case['id']}: {len(blocks[case['id']])}", file=sys.stderr)
    return 0


def save(transcripts: dict[str, list[list[str]]], order: list[str]) -> None:
    """Write the transcripts in the corpus's order; each case's at once (a stopped run keeps
    the cases done), never half a file."""
    index = {case_id: at for at, case_id in enumerate(order)}
    ordered = dict(sorted(transcripts.items(), key=lambda item: index.get(item[0], len(index))))
    write_json(TRANSCRIPTS, ordered)


def write_json(path: Path, data: dict) -> None:
    temporary = path.with_suffix(".tmp")
    temporary.write_text(json.dumps(data, indent=1) + "\n")
    temporary.replace(path)


if __name__ == "__main__":
    sys.exit(main())
