"""Running one function over many items on worker processes or on Ray, results as they finish.

Scans (chunks of a grid) and sweeps (runs) both use these. Workers are spawned, never
forked (a forked child would inherit the parent's GL contexts, MuJoCo state and torch
threads), and never outlive the process that started them.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from multiprocessing import get_context
from typing import Any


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


def process_map(
    function: Callable[..., Any], items: Iterable[Any], workers: int, *shared: Any
) -> Iterator[tuple[Any, Any]]:
    """``(item, function(*shared, item))`` for every item, in the order they finish, on
    ``workers`` spawned processes; at most two items per worker are queued at a time."""
    pool = ProcessPoolExecutor(
        workers, mp_context=get_context("spawn"), initializer=exit_with_parent, initargs=(os.getpid(),)
    )
    pending: dict[Future, Any] = {}
    queue = iter(items)
    try:
        while True:
            for item in _take(queue, 2 * workers - len(pending)):
                pending[pool.submit(function, *shared, item)] = item
            if not pending:
                return
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                yield pending.pop(future), future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def ray_map(
    function: Callable[..., Any], items: Iterable[Any], address: str | None, *shared: Any
) -> Iterator[tuple[Any, Any]]:
    """As :func:`process_map`, as Ray tasks of one CPU each on the cluster at ``address``
    (or on a Ray started here when None); ``shared`` goes to the object store once."""
    import ray

    with ray_session(address):
        task = ray.remote(num_cpus=1)(function)
        in_flight = 2 * max(1, int(ray.cluster_resources().get("CPU", 1)))
        shared_refs = [ray.put(value) for value in shared]
        queue = iter(items)
        pending: dict[Any, Any] = {}
        while True:
            for item in _take(queue, in_flight - len(pending)):
                pending[task.remote(*shared_refs, item)] = item
            if not pending:
                return
            (finished,), _ = ray.wait(list(pending), num_returns=1)
            yield pending.pop(finished), ray.get(finished)


@contextmanager
def ray_session(address: str | None) -> Iterator[None]:
    """Ray connected to ``address`` (or started on this machine), shut down after if started here."""
    import ray

    if ray.is_initialized():
        yield
        return
    try:
        if address:
            _check_reachable(address)
            ray.init(address=address, log_to_driver=False)
        else:
            with _loopback_node():
                ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    except ray.exceptions.AuthenticationError as error:
        raise RuntimeError(
            f"the Ray cluster at {address!r} refused this client's authentication: {error}"
        ) from error
    except (ConnectionError, OSError, RuntimeError, ValueError) as error:
        raise RuntimeError(
            f"cannot reach a Ray cluster at {address!r} ({error}); start one with "
            "`ray start --head` and pass its address (e.g. 127.0.0.1:6379), or omit the "
            "address to start Ray on this machine"
        ) from error
    try:
        yield
    finally:
        ray.shutdown()


@contextmanager
def _loopback_node() -> Iterator[None]:
    """Ray started meanwhile listens on 127.0.0.1 alone.

    Ray's servers (GCS, raylet, workers, agents) listen on loopback only when the node's
    address is 127.0.0.1, and ``ray.init`` takes that address only where Ray clusters are
    off (``ray_constants.ENABLE_RAY_CLUSTER``, false on Windows and macOS); on Linux it would
    take the address of the default route and listen on every interface.
    """
    from ray._private import ray_constants

    enabled = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = enabled


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast on a host:port nobody listens on (ray.init would retry for minutes)."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if host and port.isdigit():
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass


def _take(iterator: Iterator[Any], count: int) -> list[Any]:
    return [item for _, item in zip(range(max(0, count)), iterator, strict=False)]
