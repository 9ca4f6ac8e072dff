"""Worker processes that do not outlive the process that started them."""

from __future__ import annotations

import os
import threading
import time


def exit_with_parent(parent_pid: int, interval_s: float = 0.5) -> None:
    """Process-pool initializer: end this worker as soon as ``parent_pid`` is gone.

    A pool's workers keep running when their parent is killed with SIGKILL (nothing tells
    them), rendering or training for a pool that no longer exists. A daemon thread checks
    the worker's parent and exits the process when it changed. Files are written
    atomically, so an exit at any moment leaves no half-written one.
    """

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(interval_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
