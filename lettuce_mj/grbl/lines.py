"""Received bytes into lines, as Grbl v1.1 assembles them one character at a time.

Spaces and control characters (not DEL: Grbl keeps it) and ``/`` (block delete) are dropped,
comments in parentheses or after ``;`` are dropped as they arrive (so a comment of any length is fine),
letters are upper-cased. ``\\n`` or ``\\r`` ends a line. A line of more than 79 characters
after that is not kept: its end answers ``error:11`` (line overflow) and the next line is read
as usual.
"""

from __future__ import annotations

from lettuce_mj.grbl.codes import GrblError

LINE_BUFFER_SIZE = 80  # Grbl's line buffer, its terminating zero included
LINE_ENDS = frozenset(b"\r\n")


class LineReader:
    """Grbl's line buffer: :meth:`feed` one byte at a time; a complete line comes back."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the line read so far (a soft reset, or its sender went away)."""
        self._chars: list[str] = []
        self._comment: str | None = None  # ")" or a line end: what ends the comment being read
        self._overflow = False

    def feed(self, byte: int) -> str | None:
        """The cleaned line when ``byte`` ends one, else None; error:11 when that line overflowed."""
        if byte in LINE_ENDS:
            line, overflow = "".join(self._chars), self._overflow
            self.reset()
            if overflow:
                raise GrblError(11)
            return line
        char = chr(byte)
        if self._comment is not None:
            if char == self._comment:
                self._comment = None
        elif char == "(":
            self._comment = ")"
        elif char == ";":
            self._comment = "\n"  # never matched: a ; comment runs to the line's end
        elif byte <= 0x20 or char == "/":
            pass
        elif len(self._chars) >= LINE_BUFFER_SIZE - 1:
            self._overflow = True
        else:
            self._chars.append(char.upper() if "a" <= char <= "z" else char)
        return None
