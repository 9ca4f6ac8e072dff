"""Grbl's serial protocol: real-time commands picked out of the byte stream, the rest held in
a 128-byte receive buffer and run one line at a time.

``?`` (status), ``!`` (feed hold), ``~`` (cycle start / resume) and Ctrl-X (soft reset) act
the moment they arrive, wherever they are in the stream (in the critical state after a soft
limit, only Ctrl-X does). Other bytes wait in the receive
buffer; bytes beyond its 127 usable places are lost, as on Grbl's serial port, which is what
the character-counting protocol (keep at most 128 bytes unanswered) and the send-response
protocol (one line, then wait for ``ok``) guard against. Bytes leave the buffer for the line
reader (:mod:`lettuce_mj.grbl.lines`) while the machine can take a line (its planner has room
and no dwell or homing is in progress), so a sender counting characters sees ``ok`` only once
a line is planned. An empty line answers ``ok``. 0x85 cancels a jog, 0x90-0x9D and 0xA0 are
Grbl's overrides (:mod:`lettuce_mj.grbl.overrides`); other bytes from 0x80 up are ignored.
"""

from __future__ import annotations

from lettuce_mj.grbl.codes import GrblError
from lettuce_mj.grbl.lines import LINE_ENDS, LineReader
from lettuce_mj.grbl.machine import Machine

RX_BUFFER_SIZE = 128
STATUS, FEED_HOLD, RESUME, RESET, JOG_CANCEL = ord("?"), ord("!"), ord("~"), 0x18, 0x85


class Protocol:
    """Bytes from the serial line into a :class:`Machine`; its answers collect in ``machine.out``."""

    def __init__(self, machine: Machine) -> None:
        self.machine = machine
        self.rx = bytearray()
        self.reader = LineReader()
        self.lost_bytes = 0

    def rx_free(self) -> int:
        return RX_BUFFER_SIZE - len(self.rx)

    def receive(self, data: bytes) -> None:
        machine = self.machine
        for byte in data:
            if machine.critical and byte in (STATUS, FEED_HOLD, RESUME):
                continue  # after a soft-limit alarm Grbl blocks everything but a reset
            if byte == STATUS:
                machine.out.append(machine.status(self.rx_free()))
            elif byte == FEED_HOLD:
                machine.feed_hold()
            elif byte == RESUME:
                machine.resume()
            elif byte == RESET:
                self.rx.clear()
                self.reader.reset()
                machine.soft_reset()
            elif byte == JOG_CANCEL:
                machine.jog_cancel()
            elif byte >= 0x80:
                machine.override(byte)
            else:
                if len(self.rx) >= RX_BUFFER_SIZE - 1:
                    self.run_lines()  # Grbl empties its buffer as fast as bytes arrive
                if len(self.rx) < RX_BUFFER_SIZE - 1:
                    self.rx.append(byte)
                else:
                    self.lost_bytes += 1

    def run_lines(self) -> None:
        """Read the buffer into lines and run them while the machine can take them."""
        taken = 0
        while taken < len(self.rx) and self.machine.ready():
            byte = self.rx[taken]
            taken += 1
            try:
                line = self.reader.feed(byte)
            except GrblError as error:
                self.machine.out.append(f"error:{error.code}")
                continue
            if line is not None:
                self.machine.execute(line)
        del self.rx[:taken]

    def drop_partial_line(self) -> None:
        """Forget the unfinished line of a sender that went away, so that it does not join
        the next sender's first line."""
        last_end = max(self.rx.rfind(end) for end in LINE_ENDS)
        if last_end < 0:
            self.reader.reset()
        del self.rx[last_end + 1 :]
