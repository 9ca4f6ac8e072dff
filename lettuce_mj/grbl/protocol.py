"""Grbl's serial protocol: real-time commands picked out of the byte stream, the rest held in
a 128-byte receive buffer and run one line at a time.

``?`` (status), ``!`` (feed hold), ``~`` (cycle start / resume) and Ctrl-X (soft reset) act
the moment they arrive, wherever they are in the stream. Other bytes wait in the receive
buffer; bytes beyond its 127 usable places are lost, as on Grbl's serial port, which is what
the character-counting protocol (keep at most 128 bytes unanswered) and the send-response
protocol (one line, then wait for ``ok``) guard against. A line leaves the buffer when the
machine can take it (its planner has room and no dwell or homing is in progress), so a sender
counting characters sees ``ok`` only once a line is planned. ``\\n`` and ``\\r`` both end a
line; an empty line answers ``ok``; a line longer than 79 characters after cleaning answers
``error:11``. Bytes from 0x80 up (Grbl's override and jog-cancel commands) are ignored.
"""

from __future__ import annotations

from lettuce_mj.grbl.gcode import clean_line
from lettuce_mj.grbl.machine import Machine

RX_BUFFER_SIZE = 128
LINE_BUFFER_SIZE = 80
STATUS, FEED_HOLD, RESUME, RESET = ord("?"), ord("!"), ord("~"), 0x18


class Protocol:
    """Bytes from the serial line into a :class:`Machine`; its answers collect in ``machine.out``."""

    def __init__(self, machine: Machine) -> None:
        self.machine = machine
        self.rx = bytearray()
        self.lost_bytes = 0

    def rx_free(self) -> int:
        return RX_BUFFER_SIZE - len(self.rx)

    def receive(self, data: bytes) -> None:
        machine = self.machine
        for byte in data:
            if byte == STATUS:
                machine.out.append(machine.status(self.rx_free()))
            elif byte == FEED_HOLD:
                machine.feed_hold()
            elif byte == RESUME:
                machine.resume()
            elif byte == RESET:
                self.rx.clear()
                machine.soft_reset()
            elif byte >= 0x80:
                continue
            elif len(self.rx) < RX_BUFFER_SIZE - 1:
                self.rx.append(byte)
            else:
                self.lost_bytes += 1

    def run_lines(self) -> None:
        """Run the complete lines in the buffer while the machine can take them."""
        while self.machine.ready():
            ends = [at for at in (self.rx.find(b"\n"), self.rx.find(b"\r")) if at >= 0]
            if not ends:
                return
            end = min(ends)
            line = clean_line(self.rx[:end].decode("ascii"))
            del self.rx[: end + 1]
            if len(line) >= LINE_BUFFER_SIZE:
                self.machine.out.append("error:11")
            else:
                self.machine.execute(line)
