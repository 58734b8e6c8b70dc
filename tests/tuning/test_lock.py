"""The sweep's lock file (scanvib.tuning.lock): never written through a link or a special file."""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import pytest

from scanvib.errors import OutputError
from scanvib.tuning.lock import LOCK_MARK, lock_path, sweep_lock


def test_a_lock_that_is_a_link_is_refused_and_its_target_untouched(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    target = tmp_path / "victim.txt"
    for text in ("", f"{LOCK_MARK}\npid 1\n"):  # empty or lock-like: both were written through
        target.write_text(text)
        lock_path(out).symlink_to(target)
        with pytest.raises(OutputError) as caught, sweep_lock(out):
            pass
        assert str(caught.value) == (
            f"the sweep's lock file {str(lock_path(out))!r} is a symbolic link; allowed: a "
            "regular file or a new name"
        )
        assert target.read_text() == text
        assert lock_path(out).is_symlink()
        lock_path(out).unlink()


def test_a_dangling_link_as_lock_creates_nothing(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    lock_path(out).symlink_to(tmp_path / "elsewhere.txt")
    with pytest.raises(OutputError, match="is a symbolic link"), sweep_lock(out):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv.lock"]


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_a_lock_that_is_a_special_file_is_refused_untouched(tmp_path: Path, kind: str) -> None:
    out = tmp_path / "s.csv"
    lock = lock_path(out)
    if kind == "fifo":
        os.mkfifo(lock)
        said = "is a FIFO (named pipe)"
    else:
        if os.geteuid() != 0:
            pytest.skip("making a device node needs root")
        os.mknod(lock, stat.S_IFCHR | 0o600, os.makedev(1, 3))
        said = "is a character device"
    before = os.lstat(lock)
    message = f"{said}; allowed: a regular file or a new name"
    with pytest.raises(OutputError, match=re.escape(message)), sweep_lock(out):
        pass
    after = os.lstat(lock)
    assert (after.st_ino, after.st_mode, after.st_rdev) == (
        before.st_ino, before.st_mode, before.st_rdev,
    )  # fmt: skip


def test_a_regular_lock_is_held_and_removed(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    with sweep_lock(out) as lock:
        assert lock.read_text() == f"{LOCK_MARK}\npid {os.getpid()}\n"
    assert not lock.exists()
