"""Writing files so that a reader (or a crash) never sees a half-written one."""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import multiprocessing
import os
import socket
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np


class LockedError(ValueError):
    """Another process holds the lock of a store or run directory."""


class LockedByParentError(ValueError):
    """A worker process re-running its parent's script needs the lock the parent holds while
    it waits for the worker: waiting (or retrying) would never end."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], Any]) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path``, flush it to disk, then
    rename it over ``path``.

    ``path`` holds either its old content or the complete new one; on an error the
    temporary file is removed and ``path`` is untouched (an OSError names ``path``). The file
    gets the permissions of any new file under the current umask (mkstemp alone would make it
    0600, which the other nodes of a cluster sharing the folder could not read).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(handle, 0o666 & ~_umask())
        with os.fdopen(handle, "wb") as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException as error:
        Path(temporary).unlink(missing_ok=True)
        if isinstance(error, OSError) and error.errno is not None and error.filename is None:
            error.filename = str(path)  # a full disk names the file it could not write
        raise
    return path


def lock_path(target: str | Path) -> Path:
    """The lock file of ``target``: beside it, so the target itself can be created or replaced."""
    target = Path(target).resolve()  # one lock per folder, whatever name reaches it
    return target.parent / f".{target.name}.lock"


@contextlib.contextmanager
def exclusive_lock(target: str | Path, what: str, wait: bool = False) -> Iterator[None]:
    """Hold the advisory lock of ``target`` (a scan store, a run directory) while writing it.

    A second writer is refused at once with :class:`LockedError` naming the holder's pid and
    host, or, with ``wait`` (caches that another process may be filling), waits for the
    holder to finish. The lock is an ``flock`` on :func:`lock_path`: the kernel drops it when
    its holder exits, even by SIGKILL, so a crash never leaves a stale lock behind, and the
    holder removes the file when it leaves (by an error too). It is per open file, so a
    process must not take the same lock twice. A worker spawned by multiprocessing that
    re-runs its parent's script without a main guard, and so asks for a lock its parent holds
    while the parent waits for it, gets :class:`LockedByParentError`.
    """
    path = lock_path(target)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        with open(path, "a+") as stream:
            _take(stream, path, target, what, wait)
            if not _is_the_file_at(stream, path):
                continue  # its holder removed it while we waited: lock the one there now
            stream.seek(0)
            stream.truncate()
            stream.write(_holder(os.getpid()))
            stream.flush()
            try:
                yield
            finally:
                path.unlink(missing_ok=True)  # before unlocking: a waiter then sees it is gone
                fcntl.flock(stream, fcntl.LOCK_UN)
            return


def _take(stream: IO[str], path: Path, target: str | Path, what: str, wait: bool) -> None:
    """flock ``stream``, the lock file ``path`` of ``target`` (see :func:`exclusive_lock`)."""
    try:
        fcntl.flock(stream, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        stream.seek(0)
        holder = stream.read().strip() or "an unknown process"
        if _rerun_by_a_worker_of(holder):
            raise LockedByParentError(
                f"{what} {target} is held by this process's parent ({holder}), which waits for "
                "this process: a worker it spawned re-ran the script that started it. Put the "
                'script\'s code under `if __name__ == "__main__":`'
            ) from None
        if not wait:
            raise LockedError(
                f"{what} {target} is in use by {holder}; wait for it to finish or stop it "
                f"(the lock is {path})"
            ) from None
        fcntl.flock(stream, fcntl.LOCK_EX)


def _is_the_file_at(stream: IO[str], path: Path) -> bool:
    """Whether the open ``stream`` is still the file at ``path`` (not removed or replaced)."""
    try:
        found = path.stat()
    except FileNotFoundError:
        return False
    opened = os.fstat(stream.fileno())
    return (found.st_dev, found.st_ino) == (opened.st_dev, opened.st_ino)


def _rerun_by_a_worker_of(holder: str) -> bool:
    """Whether this process is a multiprocessing worker still starting, i.e. running its
    parent's main script again (the flag multiprocessing's own check of that reads, see
    ``multiprocessing.spawn._check_not_importing_main``), and the lock's ``holder`` is that parent."""
    starting = getattr(multiprocessing.current_process(), "_inheriting", False)
    return starting and holder == _holder(os.getppid())


def _holder(pid: int) -> str:
    """What a lock file says of the process ``pid`` of this host while it holds the lock."""
    return f"process {pid} on {socket.gethostname()}"


def arrays_sha256(*arrays: np.ndarray) -> str:
    """A digest of arrays' dtypes, shapes and bytes: the content key of caches and records."""
    digest = hashlib.sha256()
    for array in arrays:
        array = np.ascontiguousarray(array)
        digest.update(f"{array.dtype.str}{array.shape}".encode())
        digest.update(array.data)
    return digest.hexdigest()


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """:func:`atomic_write` of ``data``."""
    return atomic_write(path, lambda stream: stream.write(data))


def cache_root() -> Path:
    """The project's cache folder: ``$LETTUCE_MJ_CACHE``, else ``~/.cache/lettuce-mj``."""
    return Path(os.environ.get("LETTUCE_MJ_CACHE") or Path.home() / ".cache" / "lettuce-mj")
