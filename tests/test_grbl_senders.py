"""What G-code senders expect of Grbl beyond streaming (issue 26): real-time commands acted on
at once at any real-time factor, report options, the critical state."""

import time

import pytest
from grbl_client import Client, ServerThread

from lettuce_mj.grbl.server import ServerConfig


@pytest.fixture(scope="module")
def flat_out():
    """An emulator asked for 1000 simulated seconds a second: it steps as fast as it can."""
    thread = ServerThread(ServerConfig(realtime_factor=1000.0))
    client = Client(thread.server.pty.path)
    yield client, thread.server
    client.close()
    thread.stop()


@pytest.mark.parametrize("attempt", range(3))
def test_a_reset_during_a_fast_move_stops_it_where_it_was_sent(flat_out, attempt):
    client, server = flat_out
    client.reset()
    client.send("$X")
    client.send(f"G1 X{200 + 250 * (attempt % 2)} F8000")  # back and forth
    time.sleep(0.01)
    sent_at = server.machine.axes.position_mm()[0]
    assert "ALARM:3" in client.reset()  # Ctrl-X, then the lines up to the banner
    time.sleep(0.2)
    state, position = client.state_and_position()
    assert state == "Alarm" and abs(position[0] - sent_at) < 1.0, (position, sent_at)
