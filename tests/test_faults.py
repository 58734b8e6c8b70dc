"""Filesystem faults against every command that writes (issue 23, classes 4, 7, 8 and 12).

Each case runs ``scanvib`` in-process (:class:`test_hostile.Cli`) with its
outputs on a faulty target and asserts, through :func:`test_hostile.refused`:
the documented exit status (2 bad input, 74 a write the system refused), one
``scanvib: error:`` line naming the path, no traceback, and the working folder
unchanged. The faulty folder itself is compared entry by entry (a FIFO is
never opened), so nothing was created there, nothing left behind, and the
special file is the same inode of the same type.

The targets: a tmpfs with no free block (a full disk: refused before any work),
a 200 kB tmpfs the outputs do not fit in (the disk fills while they are
written), a read-only folder, a FIFO, a character device (the null device's
numbers), a symbolic link to a user's file, and a sweep lock that is a link
or a FIFO. Mounting needs root: the tmpfs cases are skipped only for a
non-root user outside CI (``CI=true`` makes a failed mount a failure).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import signal
import stat
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from test_hostile import TESTPLAN, Cli, cli, describe_changes, refused, succeeded, write_log

__all__ = ["cli"]  # the fixture, imported for pytest

#: Short runs for each command (the work before a write must stay cheap).
S = ("--duration", "0.5", "--set", "simulation.window_start=0.1")
S15 = ("--duration", "1.5", "--set", "simulation.window_start=0.5")
TUNE = (*S15, "--scenario", "flat", "--seeds", "1", "--starts", "1", "--maxiter", "0",
        "--confirm", "0")  # fmt: skip
SWEEP = ("--grid", "controller.beta=10,20", "--duration", "0.3", "--dt", "5e-4",
         "--set", "simulation.window_start=0.1")  # fmt: skip

#: Every command that writes: name → (argv with ``{o}`` for the output, "file" or "folder").
WRITERS: dict[str, tuple[tuple[str, ...], str]] = {
    "simulate": (("simulate", *S, "--out", "{o}"), "file"),
    "simulate-log": (("simulate", "--preset", "mems", *S, "--log", "{o}"), "file"),
    "paper": (("paper", "--duration", "1.5", "--out", "{o}"), "folder"),
    "analyze": (("analyze", "--out", "{o}"), "folder"),
    "analyze-json": (("analyze", "--json", "{o}"), "file"),
    "design": (("design", "--out", "{o}"), "file"),
    "export-c": (("export-c", "--preset", "mems", "--out", "{o}"), "folder"),
    "compare": (
        ("compare", "--scenario", "flat", "--method", "passive", *S, "--out", "{o}"),
        "folder",
    ),
    "tune": (("tune", *TUNE, "--out", "{o}"), "file"),
    "tune-report": (("tune", *TUNE, "--out", "t.toml", "--report", "{o}"), "file"),
    "sweep": (("sweep", *SWEEP, "--out", "{o}"), "file"),
    "testplan": (("testplan", *TESTPLAN, "--duration", "14", "--out", "{o}"), "file"),
    "identify": (("identify", "log.csv", "--out", "{o}"), "file"),
    "identify-report": (("identify", "log.csv", "--out", "p.toml", "--report", "{o}"), "folder"),
    "replay": (("replay", "log.csv", "--out", "{o}"), "file"),
    "robustness": (
        ("robustness", "--runs", "2", "--workers", "1", *S15, "--out", "{o}"),
        "folder",
    ),
    "experiment": (("experiment", *S15, "--seeds", "2", "--out", "{o}"), "folder"),
}
FILE_WRITERS = [name for name, (_, kind) in WRITERS.items() if kind == "file"]
#: Commands whose outputs do not fit in a small disk (name → its size): the disk fills while
#: they write, after the work (the issue's 200 kB; less where the outputs of a short run fit).
BIG_WRITERS = {"simulate": "200k", "paper": "200k", "analyze": "200k", "export-c": "200k",
               "compare": "32k", "experiment": "200k", "robustness": "32k"}  # fmt: skip
#: The system's reason for a full disk.
FULL = os.strerror(errno.ENOSPC)


def argv_for(name: str, out: Path | str) -> tuple[str, ...]:
    return tuple(a.replace("{o}", str(out)) for a in WRITERS[name][0])


def entries(folder: Path) -> dict[str, tuple[Any, ...]]:
    """Every entry under ``folder`` by type, without opening anything but regular files."""
    out: dict[str, tuple[Any, ...]] = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            st = os.lstat(path)
            rel = str(path.relative_to(folder))
            if stat.S_ISREG(st.st_mode):
                out[rel] = ("file", st.st_ino, hashlib.sha256(path.read_bytes()).hexdigest())
            elif stat.S_ISLNK(st.st_mode):
                out[rel] = ("link", os.readlink(path))
            else:
                out[rel] = (stat.S_IFMT(st.st_mode), st.st_ino, st.st_rdev)
    return out


@contextlib.contextmanager
def tmpfs(path: Path, options: str) -> Iterator[Path]:
    """A tmpfs mounted at ``path`` for the block (unmounted after)."""
    path.mkdir()
    if os.geteuid() != 0 and os.environ.get("CI") != "true":
        pytest.skip("mounting a tmpfs needs root (CI runs these as root)")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, f"cannot mount a tmpfs at {path}: {done.stderr}"
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


@pytest.fixture
def full_disk(tmp_path: Path) -> Iterator[Path]:
    """A 64 kB tmpfs with no free block left (a filler file takes all of it)."""
    with tmpfs(tmp_path / "full", "size=64k,mode=0777") as disk:
        fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            with contextlib.suppress(OSError):
                while True:
                    os.write(fd, b"\0" * 4096)
        finally:
            os.close(fd)
        probe = os.open(disk / "probe", os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            with pytest.raises(OSError, match="No space"):
                os.write(probe, b"x")
        finally:
            os.close(probe)
        (disk / "probe").unlink()
        yield disk


@pytest.fixture
def small_disk(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Path]:
    """An empty tmpfs of the size the test names (``request.param``)."""
    with tmpfs(tmp_path / "small", f"size={request.param},mode=0777") as disk:
        yield disk


@pytest.fixture
def read_only(tmp_path: Path) -> Iterator[Path]:
    """A folder nobody, root included, can write in (a read-only tmpfs for root)."""
    folder = tmp_path / "ro"
    if os.geteuid() == 0:
        with tmpfs(folder, "ro,size=16k") as disk:
            yield disk
        return
    folder.mkdir()
    folder.chmod(0o555)
    try:
        yield folder
    finally:
        folder.chmod(0o755)


@pytest.fixture
def special(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder beside the working folder with a FIFO, a device node, a link and its target."""
    folder = tmp_path_factory.mktemp("special")
    os.mkfifo(folder / "fifo")
    (folder / "user.csv").write_text("a user's table\n")
    (folder / "link").symlink_to(folder / "user.csv")
    if os.geteuid() == 0:
        os.mknod(folder / "device", stat.S_IFCHR | 0o600, os.makedev(1, 3))
    return folder


def refused_in(cli: Cli, folder: Path, argv: tuple[str, ...], status: int,
               fields: tuple[str, ...]) -> str:  # fmt: skip
    """:func:`refused` (the working folder unchanged), and ``folder`` unchanged too."""
    before = entries(folder)
    res = refused(cli, *argv, status=status, fields=fields)
    after = entries(folder)
    assert after == before, f"{folder} changed: {describe_changes(before, after)}\n{res}"
    return res.message


@pytest.fixture
def inputs(cli: Cli) -> Cli:
    write_log(cli.root / "log.csv")
    return cli


@pytest.mark.parametrize("name", list(WRITERS))
def test_a_full_disk_is_refused_before_any_work(inputs: Cli, full_disk: Path, name: str) -> None:
    out = full_disk / "out" / ("x.csv" if WRITERS[name][1] == "file" else "x")
    message = refused_in(inputs, full_disk, argv_for(name, out), 74, (str(full_disk), FULL))
    assert message.startswith("scanvib: error: cannot write into the output folder"), message


@pytest.mark.parametrize(("name", "small_disk"), list(BIG_WRITERS.items()), indirect=["small_disk"])
def test_a_disk_that_fills_while_writing_leaves_nothing(
    inputs: Cli, small_disk: Path, name: str
) -> None:
    out = small_disk / "o" / ("run.csv" if WRITERS[name][1] == "file" else "set")
    message = refused_in(inputs, small_disk, argv_for(name, out), 74, (str(out), FULL))
    assert message.startswith(f"scanvib: error: cannot write '{out}"), message
    assert os.listdir(small_disk) == []  # no file, no folder, no temporary file


@pytest.mark.parametrize("name", list(WRITERS))
def test_a_read_only_folder_is_refused_before_any_work(
    inputs: Cli, read_only: Path, name: str
) -> None:
    out = read_only / ("x.csv" if WRITERS[name][1] == "file" else "x")
    refused_in(inputs, read_only, argv_for(name, out), 2, (str(read_only), "not writable"))


SPECIAL_KINDS = {"fifo": "is a FIFO (named pipe)", "device": "is a character device",
                 "link": "is a symbolic link"}  # fmt: skip


@pytest.mark.parametrize("kind", list(SPECIAL_KINDS))
@pytest.mark.parametrize("name", FILE_WRITERS)
def test_a_special_file_as_output_is_refused_untouched(
    inputs: Cli, special: Path, name: str, kind: str
) -> None:
    if not (special / kind).exists() and not (special / kind).is_symlink():
        pytest.skip("making a device node needs root")
    target = special / kind
    said = f"{SPECIAL_KINDS[kind]}; allowed: a regular file or a new name"
    refused_in(inputs, special, argv_for(name, target), 2, (str(target), said))
    assert (special / "user.csv").read_text() == "a user's table\n"


@pytest.mark.parametrize("kind", ["fifo", "link"])
def test_a_special_folder_output_is_refused(inputs: Cli, special: Path, kind: str) -> None:
    target = special / kind
    refused_in(inputs, special, argv_for("paper", target), 2, (str(target), "allowed: a folder"))


@pytest.mark.parametrize("kind", ["link", "fifo", "device"])
def test_a_sweep_lock_that_is_not_a_regular_file_is_refused(
    inputs: Cli, special: Path, kind: str
) -> None:
    if not (special / kind).exists() and not (special / kind).is_symlink():
        pytest.skip("making a device node needs root")
    out = inputs.root / "s.csv"
    lock = inputs.root / "s.csv.lock"
    make: dict[str, Callable[[], None]] = {
        "link": lambda: lock.symlink_to(special / "user.csv"),
        "fifo": lambda: os.mkfifo(lock),
        "device": lambda: os.mknod(lock, stat.S_IFCHR | 0o600, os.makedev(1, 3)),
    }
    make[kind]()
    if kind == "fifo":  # the working folder's snapshot would open it: check the lock alone
        before = os.lstat(lock)
        res = inputs.run(*argv_for("sweep", out))
        assert res.code == 2 and len(res.errors) == 1 and "Traceback" not in res.err, res
        assert "is a FIFO (named pipe); allowed: a regular file or a new name" in res.message
        assert sorted(os.listdir(inputs.root)) == ["log.csv", "s.csv.lock"]
        assert os.lstat(lock).st_ino == before.st_ino and stat.S_ISFIFO(os.lstat(lock).st_mode)
        return
    said = f"{SPECIAL_KINDS[kind]}; allowed: a regular file or a new name"
    refused_in(inputs, special, argv_for("sweep", out), 2, ("s.csv.lock", said))
    assert (special / "user.csv").read_text() == "a user's table\n"


KILLED_WRITER = """
import os, signal
from scanvib.io.files import atomic_open
writing = atomic_open("d.toml")
handle = writing.__enter__()
handle.write("half a design")
handle.flush()
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_killed_writers_temporary_file_is_removed_by_the_next_write(inputs: Cli) -> None:
    """SIGKILL midway leaves ``.d.toml.<pid>.<random>.tmp``; the next write of d.toml removes it."""
    killed = subprocess.run([sys.executable, "-c", KILLED_WRITER], cwd=inputs.root)
    assert killed.returncode == -signal.SIGKILL
    (stale,) = (p for p in inputs.root.iterdir() if p.name.startswith(".d.toml."))
    assert stale.read_text() == "half a design"
    running = inputs.root / f".d.toml.{os.getppid()}.st1llup0.tmp"  # a live writer's: kept
    running.write_bytes(b"being written")
    succeeded(inputs, "design", "--out", "d.toml")
    assert not stale.exists() and running.read_bytes() == b"being written"
    assert sorted(p.name for p in inputs.root.iterdir()) == sorted(
        ["d.toml", "log.csv", running.name]
    )


def test_a_failed_rewrite_keeps_the_older_complete_set(inputs: Cli, tmp_path: Path) -> None:
    """A folder's set is staged and renamed at the end: a full disk midway leaves the old set."""
    with tmpfs(tmp_path / "disk", "size=2m,mode=0777") as disk:
        out = disk / "p"
        succeeded(inputs, *argv_for("paper", out))
        used = sum(p.stat().st_size for p in out.iterdir())
        fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT, 0o644)
        try:  # leave room for about half of a new set
            while (free := os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize) > used // 2:
                os.write(fd, b"\0" * min(65536, free - used // 2))
        finally:
            os.close(fd)
        old = entries(out)
        refused_in(inputs, disk, argv_for("paper", out), 74, (str(out), FULL))
        assert entries(out) == old  # every file of the old set, none of the new one
