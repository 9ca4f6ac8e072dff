"""The Grbl emulator driven by grbl-streamer, a published Grbl sender, used as its users use it."""

import threading
import time

import pytest
from grbl_client import ServerThread
from grbl_streamer import GrblStreamer

from lettuce_mj.grbl.server import ServerConfig

PROGRAM = """G21 G90
G1 X150 Y100 F6000 (a feed move)
G4 P0.3
G0 X400 Y250
G91
G1 X-100 Y50 F4000
G90
G0 X220.5 Y310.25
"""


class Events:
    """grbl-streamer's callbacks, recorded; tests wait on them."""

    def __init__(self) -> None:
        self.log: list[tuple] = []
        self._changed = threading.Condition()

    def callback(self, event: str, *args: object) -> None:
        with self._changed:
            self.log.append((event, *args))
            self._changed.notify_all()

    def wait_for(self, predicate, timeout_s: float = 30.0) -> tuple:
        """The first event logged since the last :meth:`clear` that ``predicate`` accepts."""
        with self._changed:
            found = self._changed.wait_for(
                lambda: next((e for e in self.log if predicate(e)), None), timeout_s
            )
        if found is None:
            raise TimeoutError(f"no such grbl-streamer event in {timeout_s} s; last: {self.log[-5:]}")
        return found

    def clear(self) -> None:
        with self._changed:
            self.log.clear()


def is_state(mode: str, position: tuple | None = None):
    return lambda e: e[0] == "on_stateupdate" and e[1] == mode and (position is None or e[2] == position)


def is_read(prefix: str):
    return lambda e: e[0] == "on_read" and e[1].startswith(prefix)


@pytest.fixture(scope="module")
def emulator():
    thread = ServerThread(ServerConfig(realtime_factor=20.0))
    yield thread.server
    thread.stop()


@pytest.fixture
def streamer(emulator):
    """Connected (grbl-streamer resets the machine), polling, unlocked, and done with its queries."""
    events = Events()
    grbl = GrblStreamer(events.callback)
    grbl.cnect(emulator.pty.path)
    events.wait_for(lambda e: e[0] == "on_boot")
    grbl.poll_interval = 0.05
    grbl.poll_start()
    events.wait_for(is_read("[PRB:"))  # its $# query after boot
    events.clear()
    grbl.killalarm()
    events.wait_for(is_state("Idle"))
    events.wait_for(is_read("[GC:"))  # it asks $G on becoming idle; let the answer pass
    time.sleep(0.2)
    events.clear()
    yield grbl, events
    grbl.disconnect()


def test_a_program_streams_to_completion(streamer):
    grbl, events = streamer
    grbl.write(PROGRAM)
    grbl.job_run()
    events.wait_for(lambda e: e[0] == "on_job_completed")
    events.wait_for(is_state("Idle", (220.5, 310.25, 0.0)))
    sent = [e[2] for e in events.log if e[0] == "on_line_sent" and e[2]]
    assert len(sent) >= len(PROGRAM.splitlines()) and sent[-1] == "G00X220.5Y310.25"  # as it cleans them
    assert not [e for e in events.log if e[0] in ("on_error", "on_alarm")]
    assert any(e[0] == "on_stateupdate" and e[1] == "Run" for e in events.log)


def test_feed_hold_and_resume(streamer):
    grbl, events = streamer
    grbl.write("G90 G1 X600 Y0 F3000\n")
    grbl.job_run()
    events.wait_for(is_state("Run"))
    grbl.hold()
    held = events.wait_for(is_state("Hold:0"))
    assert 0 < held[2][0] < 600
    time.sleep(0.3)
    assert grbl.cmode == "Hold:0" and grbl.cmpos == held[2]
    grbl.resume()
    events.wait_for(is_state("Idle", (600.0, 0.0, 0.0)))


def test_an_out_of_limits_move_alarms_until_reset_and_unlock(streamer):
    grbl, events = streamer
    grbl.write("G90 G0 X300 Y0\n")
    grbl.job_run()
    events.wait_for(is_state("Idle", (300.0, 0.0, 0.0)))
    grbl.job_new()
    grbl.write("G0 X100\nG0 X900\n")  # Grbl checks the second line as it plans it
    grbl.job_run()
    alarm = events.wait_for(lambda e: e[0] == "on_alarm")
    assert alarm[1] == "ALARM:2"
    time.sleep(0.3)
    stopped = grbl.cmpos  # the first move stopped under control: position kept
    assert grbl.cmode == "Alarm" and 100.0 <= stopped[0] <= 300.0
    events.clear()
    grbl.softreset()
    events.wait_for(lambda e: e[0] == "on_boot")
    time.sleep(0.3)
    assert grbl.cmode == "Alarm"  # still locked after the reset
    grbl.killalarm()
    assert events.wait_for(is_state("Idle"))[2] == stopped
