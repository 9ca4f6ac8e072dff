"""Where the emulator's serial line is: a pseudo-terminal (a path any serial library opens,
like ``/dev/ttyACM0`` of a real Grbl) and, optionally, TCP clients (like a serial-to-network
bridge). Every link reads bytes into the same machine and gets every answer."""

from __future__ import annotations

import os
import socket
import tty
from pathlib import Path

MAX_BACKLOG = 1 << 16  # bytes kept for a link nobody reads; older output is dropped, as on a wire


class Link:
    """One byte stream: non-blocking reads, and writes that queue what the reader has not taken."""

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
            self.closed = True
        return data

    def write(self, data: bytes) -> None:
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

    The emulator keeps the other end open too, so the port stays up between clients. With
    ``link``, a symbolic link at that path points to the terminal (a fixed name for scripts).
    """

    def __init__(self, link: Path | None = None) -> None:
        master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo or newline translation: bytes pass as on a wire
        os.set_blocking(master, False)
        super().__init__(master)
        self.path = os.ttyname(self._slave)
        self.link = link
        if link is not None:
            if link.exists() and not link.is_symlink():
                raise FileExistsError(f"--port {link} exists and is not a symbolic link; choose another path")
            link.unlink(missing_ok=True)
            link.symlink_to(self.path)

    def read(self) -> bytes:
        data = super().read()
        self.closed = False  # a client closing its end does not close the terminal
        return data

    def close(self) -> None:
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()
        super().close()
        os.close(self._slave)


class TcpListener:
    """Accepts TCP clients; each becomes a :class:`Link`."""

    def __init__(self, host: str, port: int) -> None:
        self.socket = socket.create_server((host, port))
        self.socket.setblocking(False)
        self.address = self.socket.getsockname()[:2]

    def fileno(self) -> int:
        return self.socket.fileno()

    def accept(self) -> Link | None:
        try:
            connection, _ = self.socket.accept()
        except BlockingIOError:
            return None
        connection.setblocking(False)
        connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return Link(connection.detach())

    def close(self) -> None:
        self.socket.close()
