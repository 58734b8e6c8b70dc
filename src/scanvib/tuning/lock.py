"""The files beside a sweep's output: its parts folder and its exclusive lock.

A sweep into ``OUT`` keeps its finished chunks in ``OUT.parts/`` and holds an
exclusive ``flock`` on ``OUT.lock`` for as long as it runs, so a second sweep
into the same ``OUT`` is refused cleanly instead of mixing results. The lock
dies with its process, so a sweep that was killed never blocks the next one;
the lock file is removed at the end, and a file of that name that scanvib did
not write is never touched. The lock file is opened without following a
symbolic link and must be a regular file: a link, a FIFO or a device in its
place is refused, never written through.
"""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterator
from pathlib import Path

from scanvib.errors import OutputError, WriteError
from scanvib.gateway.reading import file_kind

__all__ = ["LOCK_MARK", "lock_path", "parts_dir", "sweep_lock"]


def parts_dir(out: Path) -> Path:
    """The folder holding the finished chunks of ``out``."""
    return out.with_name(out.name + ".parts")


def lock_path(out: Path) -> Path:
    """The lock file of a sweep into ``out``."""
    return out.with_name(out.name + ".lock")


#: First line of a sweep's lock file (so that only such a file is ever removed).
LOCK_MARK = "scanvib sweep lock"


@contextlib.contextmanager
def sweep_lock(out: str | Path) -> Iterator[Path]:
    """Hold the exclusive lock of a sweep into ``out`` (see the module docstring).

    Raises
    ------
    OutputError
        If another process holds it, or a file of that name that scanvib did
        not write is in the way.
    """
    import fcntl

    out = Path(out)
    path = lock_path(out)
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    while True:
        try:
            fd = os.open(path, flags, 0o666)
        except OSError as exc:
            if exc.errno == errno.ELOOP or os.path.islink(path):
                raise OutputError(
                    f"the sweep's lock file {str(path)!r} is a symbolic link; allowed: a "
                    "regular file or a new name"
                ) from None
            reason = exc.strerror or type(exc).__name__
            raise OutputError(f"cannot create the sweep lock {str(path)!r}: {reason}") from None
        kind = file_kind(os.fstat(fd).st_mode)
        if kind is not None:  # a FIFO or a device in its place: never written through
            os.close(fd)
            raise OutputError(
                f"the sweep's lock file {str(path)!r} is {kind}; allowed: a regular file or "
                "a new name"
            )
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise OutputError(
                f"another sweep is writing {str(out)!r} (it holds {path.name}); wait for it to "
                "finish, or write to another file"
            ) from None
        try:  # the holder we waited for may have removed the file as it finished
            same = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    old = None
    try:
        old = os.pread(fd, 4096, 0).decode("utf-8", "replace")
        if old and not old.startswith(LOCK_MARK):
            raise OutputError(
                f"{str(path)!r} is in the way of the sweep's lock file and was not written by "
                "scanvib; refusing to overwrite it"
            )
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{LOCK_MARK}\npid {os.getpid()}\n".encode(), 0)
    except OSError as exc:
        if old is not None and (not old or old.startswith(LOCK_MARK)):
            with contextlib.suppress(OSError):  # ours (made now, or a killed sweep's): no leftover
                os.unlink(path)
        os.close(fd)
        reason = exc.strerror or type(exc).__name__
        if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EIO):
            raise WriteError(f"cannot write {str(path)!r}: {reason}") from None
        raise OutputError(f"{str(path)!r} cannot be the sweep's lock file: {reason}") from None
    except BaseException:
        os.close(fd)  # not ours to remove
        raise
    try:
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)  # while still holding the lock
        os.close(fd)
