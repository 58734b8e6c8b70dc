"""Temporary files of killed writers (scanvib.io.stale): which are removed, which are kept.

A temporary name is ``.NAME.<pid>.<8 characters>.tmp`` (the module's docstring);
one whose process is gone is removed by the next write of NAME in that folder.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scanvib.io import stale


@pytest.fixture(autouse=True)
def _fresh() -> None:
    stale.forget()
    yield
    stale.forget()


def dead_pid() -> int:
    """The pid of a process that has finished (and was reaped)."""
    child = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                           capture_output=True, text=True, check=True)  # fmt: skip
    return int(child.stdout)


def names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_finished_process_is_gone_and_a_running_one_alive() -> None:
    assert stale.alive(os.getpid()) is True
    assert stale.alive(dead_pid()) is False
    assert stale.alive(0) is True and stale.alive(-3) is True  # never a writer's pid


def test_asking_whether_a_process_is_alive_sends_it_no_signal() -> None:
    # The child takes a hang-up as a process normally does (even if its parent ignores it).
    script = "import signal, time; signal.signal(signal.SIGHUP, signal.SIG_DFL); time.sleep(60)"
    child = subprocess.Popen([sys.executable, "-c", script])
    time.sleep(0.5)  # its handler is set
    try:
        assert stale.alive(child.pid) is True
        with pytest.raises(subprocess.TimeoutExpired):
            child.wait(timeout=0.3)  # still running: not hung up, not terminated
    finally:
        child.kill()
        child.wait()
    assert stale.alive(child.pid) is False  # reaped: gone


def test_a_process_of_another_user_counts_as_alive(monkeypatch: pytest.MonkeyPatch) -> None:
    def refused(pid: int, sig: int) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "kill", refused)
    assert stale.alive(12345) is True


def test_only_the_dead_writers_temporaries_of_that_name_are_removed(tmp_path: Path) -> None:
    gone = dead_pid()
    doomed = [f".run.csv.{gone}.abcd1234.tmp", f".run.csv.{gone}.z_9y8x7w.tmp"]
    kept = [
        f".run.csv.{os.getpid()}.abcd1234.tmp",  # this process's own writer
        f".run.csv.{os.getppid()}.abcd1234.tmp",  # a live writer
        f".other.csv.{gone}.abcd1234.tmp",  # another output's
        f".run.csv.{gone}.ABCD1234.tmp",  # not a scanvib name (upper case)
        f".run.csv.{gone}.abcd123.tmp",  # 7 characters
        f"run.csv.{gone}.abcd1234.tmp",  # no leading dot
        f".run.csv.{gone}.abcd1234.tmp.bak",
        ".run.csv.0.abcd1234.tmp",  # pid 0: never treated as stale
        "run.csv",
    ]
    for name in doomed + kept:
        (tmp_path / name).write_text("half")
    stale.remove_stale(tmp_path / "run.csv")
    assert names(tmp_path) == sorted(kept)


def test_a_temporary_name_that_is_not_a_regular_file_is_left_alone(tmp_path: Path) -> None:
    gone = dead_pid()
    folder = tmp_path / f".run.csv.{gone}.aaaaaaaa.tmp"
    folder.mkdir()
    target = tmp_path / "user.txt"
    target.write_text("mine")
    link = tmp_path / f".run.csv.{gone}.bbbbbbbb.tmp"
    link.symlink_to(target)
    stale.remove_stale(tmp_path / "run.csv")
    assert folder.is_dir() and link.is_symlink() and target.read_text() == "mine"


def test_a_relative_name_looks_in_the_current_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    name = f".run.csv.{dead_pid()}.abcd1234.tmp"
    (tmp_path / name).write_text("half")
    stale.remove_stale(Path("run.csv"))
    assert names(tmp_path) == []


def test_a_missing_folder_has_nothing_to_remove(tmp_path: Path) -> None:
    stale.remove_stale(tmp_path / "nowhere" / "run.csv")  # no error
    assert names(tmp_path) == []


def test_a_folder_is_listed_once_per_command(tmp_path: Path) -> None:
    gone = dead_pid()
    first = tmp_path / f".a.csv.{gone}.aaaaaaaa.tmp"
    first.write_text("half")
    stale.remove_stale(tmp_path / "b.csv")  # lists the folder; nothing of b.csv
    assert first.exists()
    later = tmp_path / f".b.csv.{gone}.bbbbbbbb.tmp"  # appears after the listing
    later.write_text("half")
    stale.remove_stale(tmp_path / "a.csv")
    stale.remove_stale(tmp_path / "b.csv")
    assert names(tmp_path) == [later.name]  # a.csv's from the listing, b.csv's not seen
    first.write_text("half again")
    stale.remove_stale(tmp_path / "a.csv")  # a.csv's entry was used up
    assert first.exists()
    stale.forget()  # the next command lists again
    stale.remove_stale(tmp_path / "a.csv")
    stale.remove_stale(tmp_path / "b.csv")
    assert names(tmp_path) == []


def test_the_temporary_prefix_and_extra_length() -> None:
    assert stale.temp_prefix(Path("out") / "run.csv") == f".run.csv.{os.getpid()}."
    example = f"{stale.temp_prefix('run.csv')}abcd1234.tmp"
    assert stale.TEMP_NAME.fullmatch(example)["pid"] == str(os.getpid())
    # Two dots, a pid of up to 7 digits, a dot, 8 characters and ".tmp" around the name.
    assert len(".." + "1234567" + "." + "abcd1234" + ".tmp") == stale.TEMP_EXTRA
