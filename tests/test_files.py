"""Atomic writes: one helper for both packages, following the umask like any other file."""

import os
import stat

import pytest

from agent.checkpoint import save_json, save_npz
from lettuce_mj.files import atomic_write


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_atomically_written_files_follow_the_umask(tmp_path, umask_022):
    import numpy as np

    atomic_write(tmp_path / "a.bin", lambda f: f.write(b"x"))
    save_json(tmp_path / "b.json", {"a": 1})
    save_npz(tmp_path / "c.npz", {"a": np.zeros(3)})
    for name in ("a.bin", "b.json", "c.npz"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644, name
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_failed_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "kept.txt"
    atomic_write(path, lambda f: f.write(b"old"))

    def failing(file):
        file.write(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(path, failing)
    assert path.read_bytes() == b"old" and not list(tmp_path.glob(".*.tmp"))


UNGUARDED_SCRIPT = """
import tempfile

from agent.runs.config import RunConfig, with_overrides
from agent.runs.run import start_run

config = with_overrides(
    RunConfig(), {{"simulator.layout": {layout!r}, "simulator.scan_spacing_mm": 100.0, "iterations": 5}}
)
start_run(config, tempfile.mkdtemp(dir={runs!r}), progress=False)
"""


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="a scan on one core spawns no workers")
def test_a_script_without_a_main_guard_ends_with_a_clear_message_on_a_cold_cache(tmp_path):
    """The scan's spawned workers re-run such a script (here into a run folder of their own)
    and would wait forever for the scan store's lock, which their own parent holds."""
    import subprocess
    import sys

    from lettuce_mj.beds.layout import save_layout
    from lettuce_mj.beds.layout_generators import grid_layout

    layout = save_layout(grid_layout(3, columns=2, rows=1, spacing_mm=200.0), tmp_path / "bed.json")
    script = tmp_path / "unguarded.py"
    script.write_text(UNGUARDED_SCRIPT.format(layout=str(layout), runs=str(tmp_path)))
    env = os.environ | {"LETTUCE_MJ_CACHE": str(tmp_path / "cache")}
    result = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    assert result.returncode != 0
    assert 'if __name__ == "__main__":' in result.stderr, result.stderr[-3000:]


def test_a_lock_file_is_removed_when_its_holder_leaves_normally_or_by_an_error(tmp_path):
    from lettuce_mj.files import exclusive_lock, lock_path

    target = tmp_path / "store.zarr"
    with exclusive_lock(target, "scan store"):
        assert lock_path(target).is_file()
    assert not lock_path(target).exists()
    with pytest.raises(RuntimeError, match="failed"), exclusive_lock(target, "scan store"):
        raise RuntimeError("failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_removing_lock_files_never_lets_two_holders_in_at_once(tmp_path):
    """Waiters that opened the lock file before its holder removed it must not take the lock on
    the removed file while a newcomer takes it on a new one."""
    import threading
    import time

    from lettuce_mj.files import exclusive_lock

    target, inside, overlaps = tmp_path / "run", [0], []
    guard = threading.Lock()

    def writer() -> None:
        for _ in range(100):
            with exclusive_lock(target, "run directory", wait=True):
                with guard:
                    inside[0] += 1
                    if inside[0] > 1:
                        overlaps.append(inside[0])
                time.sleep(0.001)  # long enough for another writer to open the lock file
                with guard:
                    inside[0] -= 1

    threads = [threading.Thread(target=writer) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(60)
    assert not overlaps and not any(thread.is_alive() for thread in threads)
    assert not list(tmp_path.iterdir())
