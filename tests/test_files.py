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
