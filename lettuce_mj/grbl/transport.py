"""Where the emulator's serial line is: a pseudo-terminal (a path any serial library opens,
like ``/dev/ttyACM0`` of a real Grbl) and, optionally, TCP clients (like a serial-to-network
bridge). Every link reads bytes into the same machine and gets every answer; what a link's
reader has gone away from is lost, as on a wire."""

from __future__ import annotations

import os
import select
import socket
import tty
from pathlib import Path

MAX_BACKLOG = 1 << 16  # bytes kept for a link nobody reads; older output is dropped, as on a wire
MAX_TCP_CLIENTS = 32  # connections beyond these are closed as soon as they are accepted


class Link:
    """One byte stream: non-blocking reads, and writes that queue what the reader has not taken.

    :attr:`closed` turns true when the other end goes away (end of file or an error)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.backlog = bytearray()
        self.closed = False

    def fileno(self) -> int:
        return self.fd

    def read(self) -> bytes:
        try:
            data = os.read(self.fd, 4096)
        except BlockingIOError:
            return b""
        except OSError:
            data = b""
        if not data:
            self.closed, self.backlog = True, bytearray()
        return data

    def write(self, data: bytes) -> None:
        if self.closed:
            return
        self.backlog += data
        if len(self.backlog) > MAX_BACKLOG:
            del self.backlog[: len(self.backlog) - MAX_BACKLOG]
        self.flush()

    def flush(self) -> None:
        while self.backlog and not self.closed:
            try:
                written = os.write(self.fd, self.backlog)
            except BlockingIOError:
                return
            except OSError:
                self.closed = True
                return
            del self.backlog[:written]

    def close(self) -> None:
        self.closed = True
        os.close(self.fd)


class PtyLink(Link):
    """The emulator's end of a pseudo-terminal; :attr:`path` is the end a sender opens.

    The terminal stays up between senders: :attr:`closed` is true while no sender has it
    open, and :meth:`reopened` tells when one opens it again. With ``link``, a symbolic link
    at that path points to the terminal (a fixed name for scripts); it must not exist yet,
    and it is removed on :meth:`close` only while it still points to this terminal.
    """

    def __init__(self, link: Path | None = None) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo or newline translation: bytes pass as on a wire
        self.path = os.ttyname(slave)
        os.close(slave)  # so that the terminal hangs up when its last sender closes it
        os.set_blocking(master, False)
        super().__init__(master)
        self.closed = True
        self._hangup = select.poll()
        self._hangup.register(master, select.POLLIN)
        self.link = link
        if link is not None:
            try:
                link.symlink_to(self.path)
            except FileExistsError:
                os.close(master)
                raise FileExistsError(
                    f"--port {link} already exists (another emulator's port?); remove it or choose "
                    "another path"
                ) from None

    def reopened(self) -> bool:
        """Whether a sender has opened the terminal since it was last closed."""
        if self.closed and not any(events & select.POLLHUP for _, events in self._hangup.poll(0)):
            self.closed = False
            return True
        return False

    def close(self) -> None:
        if self.link is not None and self._owns_link():
            self.link.unlink()
        os.close(self.fd)

    def _owns_link(self) -> bool:
        try:
            return self.link is not None and os.readlink(self.link) == self.path
        except OSError:
            return False


class TcpListener:
    """Accepts TCP clients; each becomes a :class:`Link`."""

    def __init__(self, host: str, port: int) -> None:
        self.socket = socket.create_server((host, port))
        self.socket.setblocking(False)
        self.address = self.socket.getsockname()[:2]

    def fileno(self) -> int:
        return self.socket.fileno()

    def accept(self) -> Link | None:
        """The next waiting client, or None when none is waiting."""
        try:
            connection, _ = self.socket.accept()
        except (BlockingIOError, ConnectionAbortedError):
            return None
        connection.setblocking(False)
        connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return Link(connection.detach())

    def close(self) -> None:
        self.socket.close()
