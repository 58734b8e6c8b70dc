"""What one command has read, claimed and created: the state behind :mod:`scanvib.io.files`.

A command's scope runs from :func:`reset` to :func:`reset`. In it:

- every file read through :mod:`scanvib.gateway.reading` is an input
  (a hook registered there calls :func:`record_read`), and so is every file
  named as one (:func:`protect`); once the command declares its outputs
  (:func:`begin_outputs`, which :class:`scanvib.io.files.Outputs` calls), the
  inputs are protected: no write of the command may replace one. A file read
  before that is only remembered, so a library caller that reads and writes
  the same file outside a command is not refused;
- the command's claimed outputs (:func:`claim`) are not inputs when they are
  read back (a sweep's manifest and chunks);
- the files and folders it creates are recorded (:func:`created_file`,
  :func:`created_dir`), so that :func:`discard_created` can remove them after a
  failure, and only them.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

from scanvib.gateway import reading

__all__ = [
    "begin_outputs",
    "claim",
    "claim_dir",
    "created_dir",
    "created_file",
    "discard_created",
    "protect",
    "protected_as",
    "protected_paths",
    "real_path",
    "record_read",
    "reset",
]

#: Real paths (and inode keys) of the current command's inputs → how they were named.
_PROTECTED: dict[str, str] = {}
#: Files read before the command declared its outputs (protected when it does) → name.
_READ: dict[str, str] = {}
#: Whether the command declared its outputs since :func:`reset`.
_ACTIVE: list[bool] = [False]
#: Real paths of the files and folders claimed as outputs in the current command.
_CLAIMED: set[str] = set()
_CLAIMED_DIRS: set[str] = set()
#: Folders created in the current command, oldest first.
_CREATED: list[Path] = []
#: Files created (not replaced) in the current command: (path, (device, inode, ctime)).
_CREATED_FILES: list[tuple[Path, tuple[int, int, int]]] = []
#: Most files remembered as read before outputs are declared (a long-lived page server).
_MAX_READ = 10_000


def real_path(path: str | Path) -> str:
    """The identity of a path: its real path (links resolved)."""
    return os.path.realpath(os.fspath(path))


def _inode_key(path: str | Path) -> str | None:
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return f"inode:{st.st_dev}:{st.st_ino}"


def protect(path: str | Path, what: str = "") -> None:
    """Mark ``path`` as an input of the current command (named ``what``): it is never written."""
    _PROTECTED.setdefault(real_path(path), what)
    if (inode := _inode_key(path)) is not None:
        _PROTECTED.setdefault(inode, what)


def record_read(path: str, what: str) -> None:
    """The hook of :mod:`scanvib.gateway.reading`: a file read is an input of the command.

    Examples
    --------
    >>> import tempfile
    >>> reset()
    >>> with tempfile.NamedTemporaryFile(suffix=".toml") as handle:
    ...     _ = reading.read_bytes(handle.name, what="config file 'x.toml'", max_bytes=10)
    ...     before = protected_as(handle.name)
    ...     begin_outputs()
    ...     after = protected_as(handle.name)
    >>> before, after
    (None, "config file 'x.toml'")
    >>> reset()
    """
    key = real_path(path)
    if key in _CLAIMED or os.path.dirname(key) in _CLAIMED_DIRS:
        return  # the command's own output, read back (a sweep's manifest and chunks)
    if _ACTIVE[0]:
        protect(path, what)
        return
    while len(_READ) >= _MAX_READ:  # two keys a file: one pop a read would not bound it
        _READ.pop(next(iter(_READ)))
    _READ.setdefault(key, what)
    if (inode := _inode_key(path)) is not None:
        _READ.setdefault(inode, what)


reading.on_read(record_read)


def begin_outputs() -> None:
    """The command declares its outputs: what it read so far and reads from now on is protected."""
    _ACTIVE[0] = True
    for key, what in _READ.items():
        _PROTECTED.setdefault(key, what)
    _READ.clear()


def protected_as(path: str | Path) -> str | None:
    """How the input at ``path`` was named ("" if unnamed), or None if it is no input."""
    for key in (real_path(path), _inode_key(path)):
        if key is not None and key in _PROTECTED:
            return _PROTECTED[key]
    return None


def protected_paths() -> dict[str, str]:
    """The protected inputs by real path (inode keys left out) → how they were named."""
    return {k: v for k, v in _PROTECTED.items() if not k.startswith("inode:")}


def claim(key: str) -> None:
    """``key`` (a real path) is an output file of the command: reading it back is no input."""
    _CLAIMED.add(key)


def claim_dir(key: str) -> None:
    """``key`` (a real path) is an output folder: the files directly in it are outputs."""
    _CLAIMED_DIRS.add(key)


def created_dir(path: Path) -> None:
    """The command created folder ``path`` (removed after a failure if it is empty)."""
    _CREATED.append(path.absolute())


def _identity(st: os.stat_result) -> tuple[int, int, int]:
    """Which file this is: an inode number is reused at once, its change time is not."""
    return st.st_dev, st.st_ino, st.st_ctime_ns


def created_file(path: Path) -> None:
    """The command created file ``path`` (not replaced one): removed after a failure."""
    with contextlib.suppress(OSError):
        st = os.lstat(path)
        _CREATED_FILES.append((path.absolute(), _identity(st)))


def reset() -> None:
    """Forget the inputs, outputs and created files (at the start and end of a command)."""
    for store in (_PROTECTED, _READ, _CLAIMED, _CLAIMED_DIRS):
        store.clear()
    _CREATED.clear()
    _CREATED_FILES.clear()
    _ACTIVE[0] = False


def discard_created(keep_files: bool | None = None) -> None:
    """Remove what the failed command created: its files, then its folders left empty.

    A file is removed only if it is still the one this command created (same
    inode and change time); files it replaced are never removed, nor anything it did not
    create. ``keep_files`` (by default: while a :class:`KeyboardInterrupt` is
    being handled) keeps the created files, so an interrupted job keeps what
    it finished; created folders left empty are removed either way.
    """
    if keep_files is None:
        keep_files = isinstance(sys.exc_info()[1], KeyboardInterrupt)
    if not keep_files:
        for path, identity in reversed(_CREATED_FILES):
            with contextlib.suppress(OSError):
                if _identity(os.lstat(path)) == identity:
                    os.unlink(path)
    _CREATED_FILES.clear()
    for path in sorted(_CREATED, key=lambda p: len(p.parts), reverse=True):
        with contextlib.suppress(OSError):
            path.rmdir()  # only succeeds on an empty folder
    _CREATED.clear()
