"""What G-code senders expect of Grbl beyond streaming (issue 26): real-time commands acted on
at once at any real-time factor, report options, the critical state."""

import socket
import time

import pytest
from grbl_client import Client, ServerThread

from lettuce_mj.grbl.server import ServerConfig


@pytest.fixture(scope="module")
def flat_out():
    """An emulator asked for 1000 simulated seconds a second: it steps as fast as it can."""
    thread = ServerThread(ServerConfig(realtime_factor=1000.0, tcp=("127.0.0.1", 0)))
    client = Client(thread.server.pty.path)
    tcp = socket.create_connection(thread.server.tcp.address, timeout=5)
    yield client, tcp, thread.server
    tcp.close()
    client.close()
    thread.stop()


@pytest.mark.parametrize("attempt", range(3))
def test_a_reset_during_a_fast_move_stops_it_where_it_was_sent(flat_out, attempt):
    client, tcp, server = flat_out
    client.reset()
    client.send("$X")
    client.send(f"G1 X{200 + 250 * (attempt % 2)} F8000")  # back and forth
    time.sleep(0.01)
    x = server.machine.axes.position_mm
    before = x()[0]
    tcp.sendall(b"\x18")  # over TCP, which a loaded machine delivers faster than a terminal
    after = x()[0]  # the byte was sent between these two readings of the joint
    assert "ALARM:3" in client.reset()  # (whose own Ctrl-X finds the machine at rest)
    time.sleep(0.2)
    state, position = client.state_and_position()
    low, high = sorted([before, after])
    assert state == "Alarm" and low - 1.0 < position[0] < high + 1.0, (position, before, after)


def report_field(client: Client, name: str) -> str:
    """A field of the status report (WCO comes in the next report after an offset changes,
    else once in 10 reports when idle, once in 30 while busy)."""
    for _ in range(31):
        fields = dict(field.split(":", 1) for field in client.status().strip("<>").split("|")[1:])
        if name in fields:
            return fields[name]
    raise AssertionError(f"no {name} in the status reports")


@pytest.fixture
def restore_offsets(grbl):
    yield grbl
    grbl.reset()
    grbl.send("$X")
    for line in ["G10 L2 P1 X0 Y0 Z0", "G10 L2 P2 X0 Y0 Z0", "$10=1", "$13=0"]:
        assert grbl.send(line) == ["ok"]


def test_work_offsets_move_the_targets_and_show_in_wco_and_parameters(restore_offsets):
    grbl = restore_offsets
    assert grbl.send("G10 L2 P1 X100 Y50") == ["ok"]  # G54, the active system
    grbl.send("G0 X10 Y10")
    assert grbl.wait_idle() == (110.0, 60.0, 0.0)
    assert report_field(grbl, "WCO") == "100.000,50.000,0.000"
    assert grbl.send("G92 X0 Y0") == ["ok"]  # here is work (0, 0)
    assert report_field(grbl, "WCO") == "110.000,60.000,0.000"
    assert grbl.send("G10 L20 P2 X5") == ["ok"]  # G55: here is x = 5
    parameters = grbl.send("$#")
    assert "[G54:100.000,50.000,0.000]" in parameters and "[G55:95.000,0.000,0.000]" in parameters
    assert "[G92:10.000,10.000,0.000]" in parameters
    grbl.send("G55 G0 X0")
    assert grbl.wait_idle() == (105.0, 60.0, 0.0)  # 95 + 10 of G92
    assert grbl.send("$G")[0].startswith("[GC:G0 G55 ")
    grbl.send("G53 G0 X20 Y30")  # machine coordinates, this block only
    assert grbl.wait_idle() == (20.0, 30.0, 0.0)
    assert grbl.send("G92.1") == ["ok"]
    assert report_field(grbl, "WCO") == "95.000,0.000,0.000"
    assert grbl.send("G10 L2 P7 X1") == ["error:29"]  # Grbl has six systems


def test_status_reports_work_positions_with_dollar_10_0_and_inches_with_dollar_13_1(restore_offsets):
    grbl = restore_offsets
    grbl.send("G10 L2 P1 X4 Y2")
    grbl.send("G0 X254 Y50.8")
    assert grbl.wait_idle() == (258.0, 52.8, 0.0)
    assert grbl.send("$10=0") == ["ok"]
    assert report_field(grbl, "WPos") == "254.000,50.800,0.000"
    assert grbl.send("$13=1") == ["ok"]
    assert report_field(grbl, "WPos") == "10.0000,2.0000,0.0000"
    assert report_field(grbl, "WCO") == "0.1575,0.0787,0.0000"
    assert grbl.send("$10=1") == ["ok"]
    assert report_field(grbl, "MPos") == "10.1575,2.0787,0.0000"
    assert "[G54:0.1575,0.0787,0.0000]" in grbl.send("$#")


def test_the_soft_limit_critical_state_answers_nothing_until_reset(grbl):
    grbl.send("G0 X50")
    grbl.wait_idle()
    grbl.port.write(b"G0 X760\n")
    assert [grbl.readline(), grbl.readline()] == ["ALARM:2", "[MSG:Reset to continue]"]
    grbl.port.write(b"?!~?G0 X10\n?")  # status, hold and resume too: Grbl blocks all but reset
    time.sleep(0.2)
    assert grbl.port.in_waiting == 0
    assert "[MSG:'$H'|'$X' to unlock]" in grbl.reset()
    assert grbl.state_and_position() == ("Alarm", (50.0, 0.0, 0.0))


def test_check_mode_runs_a_program_without_motion_and_reports_its_errors(grbl):
    assert grbl.send("$C") == ["[MSG:Enabled]", "ok"]
    assert grbl.state_and_position()[0] == "Check"
    assert grbl.send("G1 X100 F500") == ["ok"]
    assert grbl.send("G1 X10 Q1") == ["error:20"]
    assert grbl.send("G4 P5") == ["ok"]  # no waiting either
    time.sleep(0.1)
    assert grbl.state_and_position() == ("Check", (0.0, 0.0, 0.0))
    answer = grbl.send("$C")
    assert answer[:2] == ["[MSG:Disabled]", "ok"]
    grbl.reset()
    assert grbl.state_and_position() == ("Idle", (0.0, 0.0, 0.0))
    assert grbl.send("$G")[0].startswith("[GC:G0 ")  # the reset that ends check mode reset the parser


def test_restoring_defaults_and_clearing_parameters(grbl):
    assert grbl.send("$110=5000") == ["ok"]
    grbl.send("G10 L2 P1 X3")
    grbl.send("G28.1")
    assert grbl.send("$RST=$") == ["[MSG:Restoring defaults]", "ok"]
    assert [grbl.readline(), grbl.readline()] == ["", "Grbl 1.1h ['$' for help]"]  # Grbl resets after
    settings = dict(line.split("=") for line in grbl.send("$$")[:-1])
    assert settings["$110"] == "8000.000" and settings["$131"] == "750.000"
    assert "[G54:3.000,0.000,0.000]" in grbl.send("$#")
    assert grbl.send("$RST=#") == ["[MSG:Restoring defaults]", "ok"]
    assert [grbl.readline(), grbl.readline()] == ["", "Grbl 1.1h ['$' for help]"]
    assert "[G54:0.000,0.000,0.000]" in grbl.send("$#")
    assert grbl.send("$RST=X") == ["error:3"]


def test_sleep_ignores_everything_until_a_reset(grbl):
    assert grbl.send("$SLP") == ["ok"]
    assert grbl.readline() == "[MSG:Sleeping]"
    assert grbl.state_and_position()[0] == "Sleep"
    grbl.port.write(b"G0 X10\n")
    time.sleep(0.2)
    assert grbl.port.in_waiting == 0
    grbl.reset()
    assert grbl.state_and_position() == ("Alarm", (0.0, 0.0, 0.0))  # sleeping steppers: home again


def test_startup_blocks_run_after_each_reset(grbl):
    try:
        assert grbl.send("$N0=G91 G20") == ["ok"]
        assert grbl.send("$N1=G4 Q1") == ["error:20"]  # checked as it is stored
        assert grbl.send("$N") == ["$N0=G91G20", "$N1=", "ok"]
        lines = grbl.reset()
        grbl.send("$X")
        lines += grbl.reset()
        assert ">G91G20:ok" in lines
        assert grbl.send("$G")[0].startswith("[GC:G0 G54 G17 G20 G91 ")
    finally:
        grbl.send("$N0=")


def test_jogs_leave_the_modal_state_alone_and_jog_cancel_stops_them(grbl):
    assert grbl.send("$J=G91 G20 X1 F100") == ["ok"]  # 25.4 mm at 2540 mm/min
    assert grbl.state_and_position()[0] == "Jog"
    assert grbl.send("G0 X5") == ["error:9"]  # no G-code while jogging
    assert grbl.wait_idle() == (25.4, 0.0, 0.0)
    assert grbl.send("$G")[0].startswith("[GC:G0 G54 G17 G21 G90 ")
    assert grbl.send("$J=X800 F1000") == ["error:15"]  # out of travel: refused, no alarm
    assert grbl.send("$J=G0 X10 F100") == ["error:16"]
    assert grbl.send("$J=X10") == ["error:22"]
    assert grbl.send("$J=X700 F6000") == ["ok"]
    while grbl.state_and_position()[1][0] < 100:
        time.sleep(0.005)
    grbl.port.write(b"\x85")
    stopped = grbl.wait_idle()
    assert 100 < stopped[0] < 690
    grbl.send("G91 G0 X-10")  # the parser continues from where the jog stopped
    assert grbl.wait_idle() == (round(stopped[0] - 10, 3), 0.0, 0.0)
