"""The one way out: the output-path policy, atomic file writes and run sidecars.

Every file is written to a temporary file in the destination folder, flushed,
``fsync``-ed and then renamed over the destination, so a reader never sees a
half-written file and an interrupted job leaves only the files it had
finished. The temporary name carries the writer's process id
(``.NAME.<pid>.<random>.tmp``): the next write of ``NAME`` into that folder
removes such files whose process is gone (a run killed by SIGKILL).

One policy for every command (:class:`Outputs`): all outputs of a command,
sidecars and folders included, are resolved and checked writable before any
work starts; two outputs that are the same file, an output that is one of the
command's inputs, an output that is a symbolic link, a FIFO or a device, or
an empty path are refused. Inputs are *protected* for the rest of the command
(:func:`protect`): :func:`atomic_open` refuses to replace a protected file.
Every file read through :mod:`scanvib.gateway.reading` (configurations,
scenarios of a folder, plates, logs, manifests) is recorded as an input of
the current command by a hook this module registers there, so no input can be
forgotten; a command's own outputs read back (a sweep's manifest and chunks)
are not inputs.

A write the system refuses midway (a full disk, a quota, an I/O error) is a
:class:`~scanvib.errors.WriteError` (exit 74) naming the file and the reason.
After any failure, :func:`discard_created` (the CLI calls it as
:func:`remove_created_dirs`) removes every file and folder the command
created; files it replaced stay complete (the old or the new one, never a
mix of the two). An interrupted command (Ctrl-C) keeps the files it finished.
The files of one set (a study's folder) are staged with :func:`batch` and
renamed together at its end, so a failure midway leaves an older complete set
as it was.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import math
import os
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from scanvib.config.params import Config
from scanvib.errors import OutputError, WriteError
from scanvib.gateway import reading
from scanvib.io import scope, stale
from scanvib.version import __version__

__all__ = [
    "Outputs",
    "atomic_open",
    "batch",
    "check_file_target",
    "csv_text",
    "discard_created",
    "json_safe",
    "prepare_dir",
    "protect",
    "provenance",
    "remove_created_dirs",
    "reset",
    "sidecar_path",
    "write_bytes_with",
    "write_csv",
    "write_json",
    "write_text",
]


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def json_safe(obj: Any) -> Any:
    """JSON-safe copy: NaN/inf become None, NumPy scalars become Python ones."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        obj = obj.tolist()
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


#: Open :func:`batch` scopes: the (temporary, destination) pairs each will rename.
_BATCHES: list[list[tuple[str, Path]]] = []
#: Folders :func:`prepare_dir` found writable in the current command.
_PROBED: set[str] = set()
#: errno values of a write the system refused midway (not a bad path): a WriteError, exit 74.
_IO_ERRNOS = frozenset(
    getattr(errno, name) for name in ("ENOSPC", "EDQUOT", "EIO", "EFBIG", "EROFS")
    if hasattr(errno, name)
)  # fmt: skip

_key = scope.real_path
protect = scope.protect
discard_created = scope.discard_created


def _is_protected(path: Path) -> bool:
    return scope.protected_as(path) is not None


def reset() -> None:
    """Forget the inputs, outputs and created files (at the start and end of a command)."""
    scope.reset()
    stale.forget()
    _PROBED.clear()


def remove_created_dirs() -> None:
    """The CLI's name of :func:`discard_created`: remove the created files and folders.

    The files stay while a Ctrl-C is handled (an interrupted job keeps what it finished).
    """
    scope.discard_created()


def _reason(exc: OSError) -> str:
    if exc.errno == errno.ENAMETOOLONG:
        return "the file name is too long"
    return exc.strerror or type(exc).__name__


def _write_error(path: str | Path, exc: OSError) -> WriteError:
    return WriteError(f"cannot write {str(path)!r}: {_reason(exc)}")


def prepare_dir(path: str | Path) -> Path:
    """Create ``path`` (and parents) as a writable folder, or raise OutputError.

    The first time in a command, one byte is written into the folder (and
    removed): a full disk is then a :class:`~scanvib.errors.WriteError` before
    any work, not after it.
    """
    if not os.fspath(path):
        raise OutputError("output folder '' is empty; allowed: a folder name")
    path = Path(path)
    missing: list[Path] = []
    try:
        missing = [p for p in (path, *path.parents) if not p.exists()]
        path.mkdir(parents=True, exist_ok=True)
        if _key(path) not in _PROBED:
            with tempfile.TemporaryFile(dir=path) as probe:
                probe.write(b"\0")
                probe.flush()
            if len(_PROBED) > 1000:
                _PROBED.clear()
            _PROBED.add(_key(path))
    except OSError as exc:
        if exc.errno in _IO_ERRNOS - {errno.EROFS}:
            raise WriteError(
                f"cannot write into the output folder {str(path)!r}: {_reason(exc)}"
            ) from None
        raise OutputError(f"output folder {str(path)!r} is not writable: {_reason(exc)}") from None
    finally:
        for p in reversed(missing):
            if p.is_dir():
                scope.created_dir(p)
    return path


def _name_fits(path: Path) -> None:
    """Refuse a file name the folder cannot hold, with the temporary name's extra characters."""
    folder = path.parent if str(path.parent) else Path(".")
    try:
        limit = os.pathconf(folder if folder.exists() else ".", "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    if len(path.name.encode()) + stale.TEMP_EXTRA > limit:
        raise OutputError(
            f"output file {str(path)!r} cannot be written: the file name is too long; "
            f"allowed: at most {limit - stale.TEMP_EXTRA} bytes"
        )


def _refuse_special(path: Path, label: str = "output file") -> None:
    """Refuse an existing ``path`` that is a link, a folder, a FIFO, a socket or a device."""
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return  # a new name (its folder, if it cannot be made, is reported by prepare_dir)
    except (OSError, ValueError) as exc:
        reason = _reason(exc) if isinstance(exc, OSError) else "the name holds a NUL byte"
        raise OutputError(f"{label} {str(path)!r} cannot be written: {reason}") from None
    if stat.S_ISLNK(st.st_mode):
        if os.path.isdir(path):
            raise OutputError(f"{label} {str(path)!r} is a folder")
        raise OutputError(
            f"{label} {str(path)!r} is a symbolic link; allowed: a regular file or a new name"
        )
    kind = reading.file_kind(st.st_mode)
    if kind == "a folder":
        raise OutputError(f"{label} {str(path)!r} is a folder")
    if kind is not None:
        raise OutputError(f"{label} {str(path)!r} is {kind}; allowed: a regular file or a new name")


def check_file_target(path: str | Path) -> Path:
    """Check that a file can be created at ``path`` (its folder is made if needed)."""
    if not os.fspath(path):
        raise OutputError("output file '' is empty; allowed: a file name")
    path = Path(path)
    _refuse_special(path)
    _name_fits(path)
    if _is_protected(path):
        raise OutputError(f"output file {str(path)!r} is one of the inputs; allowed: another file")
    prepare_dir(path.parent if str(path.parent) else Path("."))
    return path


class Outputs:
    """The outputs of one command, checked together before any work starts.

    Creating it starts the command's output scope: the files the command has
    read so far (through :mod:`scanvib.gateway.reading`) become protected
    inputs, and so does every file it reads from now on that is not one of
    its claimed outputs.

    Parameters
    ----------
    inputs : iterable of (label, path)
        The command's input files, e.g. ``[("--config", "cfg.toml")]``
        (``None`` paths are skipped). They are protected (:func:`protect`).

    Examples
    --------
    >>> out = Outputs([("--config", "cfg.toml")])
    >>> _ = out.file("--out", "run.csv", sidecar=True)
    >>> try:
    ...     out.file("--log", "run.json")
    ... except ValueError as e:
    ...     print(e)
    --log 'run.json' is the same file as the sidecar of --out; allowed: another file
    """

    def __init__(self, inputs: Iterable[tuple[str, str | Path | None]] = ()) -> None:
        self._seen: dict[str, str] = {}
        self._inputs: dict[str, str] = {}
        self._folders: dict[str, str] = {}  # real path of a claimed output folder → label
        self._companions: set[str] = set()  # outputs a folder's command places in it itself
        scope.begin_outputs()
        for label, path in inputs:
            if path is not None:
                self._inputs.setdefault(_key(path), label)
                protect(path, label)

    def _claim(self, label: str, path: Path) -> None:
        key = _key(path)
        what = self._inputs.get(key)
        if what is None:
            what = scope.protected_as(path)
        if what is not None:
            raise OutputError(
                f"{label} {str(path)!r} is the same file as "
                + (f"the input {what}" if what else "one of the inputs")
                + "; allowed: another file (inputs are never overwritten)"
            )
        if key in self._seen:
            raise OutputError(
                f"{label} {str(path)!r} is the same file as {self._seen[key]}; "
                "allowed: another file"
            )
        folder = self._folders.get(os.path.dirname(key))
        if folder is not None and key not in self._companions:
            raise OutputError(
                f"{label} {str(path)!r} lies in the output folder {folder}, whose files scanvib "
                "writes; allowed: a path outside that folder"
            )
        self._seen[key] = label
        scope.claim(key)

    def file(self, label: str, path: str | Path, *, sidecar: bool = False) -> Path:
        """Claim an output file (and its ``.json`` sidecar); check it can be created."""
        if not os.fspath(path):
            raise OutputError(f"{label} '' is empty; allowed: a file name")
        path = Path(path)
        self._claim(label, path)
        _refuse_special(path, label)
        check_file_target(path)
        if sidecar:
            side = sidecar_path(path)
            if _key(side) == _key(path):
                raise OutputError(
                    f"{label} {str(path)!r} ends in .json, the name of its own sidecar; "
                    f"allowed: another suffix, e.g. {str(path.with_suffix('.csv'))!r}"
                )
            self._claim(f"the sidecar of {label}", side)
            _refuse_special(side, f"the sidecar of {label}")
        return path

    def folder(
        self,
        label: str,
        path: str | Path,
        companions: Iterable[str | Path] = (),
        *,
        create: bool = True,
    ) -> Path:
        """Claim an output folder: every file directly in it is the command's to write.

        An input that lies directly in the folder, or another output there, is
        refused (sub-folders are not claimed), except the ``companions``: files
        the command itself places there beside the folder's own (``analyze``'s
        ``DIR/analysis.json``), claimed afterwards with :meth:`file`. The
        folder is created now (``create``; removed again if the command fails
        and it stayed empty), so that it is known to be writable before any
        work; otherwise its parent is checked, and the folder, if the command
        creates it, is removed after a failure when empty.
        """
        if not os.fspath(path):
            raise OutputError(f"{label} '' is empty; allowed: a folder name")
        path = Path(path)
        try:
            mode = os.stat(path).st_mode if path.exists() else None
        except OSError as exc:
            raise OutputError(f"{label} {str(path)!r} cannot be written: {_reason(exc)}") from None
        if mode is not None and not stat.S_ISDIR(mode):
            kind = "a file" if stat.S_ISREG(mode) else reading.file_kind(mode)
            raise OutputError(f"{label} {str(path)!r} is {kind}; allowed: a folder")
        key = _key(path)
        inputs = {**scope.protected_paths(), **self._inputs}
        for where, what in ((inputs, "the input"), (self._seen, "")):
            for other, other_label in where.items():
                if os.path.dirname(other) == key:
                    name = f"{what} {other_label}".strip() if other_label else "an input"
                    raise OutputError(
                        f"{name} {other!r} lies in the output folder {label} {str(path)!r}, "
                        "whose files scanvib writes; allowed: a path outside that folder"
                    )
        if key in self._folders or key in self._seen:
            raise OutputError(f"{label} {str(path)!r} is also another output; allowed: another")
        self._folders[key] = label
        self._companions.update(_key(c) for c in companions)
        scope.claim_dir(key)
        if create:
            prepare_dir(path)
        else:
            if not path.exists():
                scope.created_dir(path)  # the command makes it: removed if left empty
            prepare_dir(path.parent if str(path.parent) else Path("."))
        return path


def _fsync_dir(folder: Path) -> None:
    """Make the renames in ``folder`` durable (where the system allows it)."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _install(tmp: str, path: Path) -> None:
    """Rename the finished ``tmp`` over ``path``; remember ``path`` if it is new."""
    _refuse_special(path)  # swapped for a link or a device while the file was written
    existed = os.path.lexists(path)
    try:
        os.replace(tmp, path)
    except OSError as exc:
        raise _write_error(path, exc) from None
    if not existed:
        scope.created_file(path)


@contextlib.contextmanager
def batch() -> Iterator[None]:
    """Stage every :func:`atomic_open` inside, and rename them all when the block ends.

    If the block fails, no destination is touched: the temporary files are
    removed, so a folder that held an older complete set keeps it whole.
    Files written inside cannot be read back before the block ends.
    """
    staged: list[tuple[str, Path]] = []
    _BATCHES.append(staged)
    try:
        yield
    except BaseException:
        for tmp, _ in staged:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise
    finally:
        _BATCHES.remove(staged)
    done = 0
    try:
        for tmp, path in staged:
            _install(tmp, path)
            done += 1
    except BaseException:
        for tmp, _ in staged[done:]:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise
    for folder in {path.parent for _, path in staged}:
        _fsync_dir(folder)


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it over ``path`` on success.

    The file is flushed and ``fsync``-ed before the rename. An OSError of the
    write itself (a full disk) becomes a :class:`~scanvib.errors.WriteError`
    naming ``path``; the temporary file is removed on any failure.
    """
    path = Path(path)
    check_file_target(path)
    stale.remove_stale(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=stale.temp_prefix(path), suffix=".tmp")
    except OSError as exc:
        if exc.errno in _IO_ERRNOS:
            raise _write_error(path, exc) from None
        raise OutputError(f"output file {str(path)!r} cannot be written: {_reason(exc)}") from None
    try:
        try:
            with os.fdopen(fd, mode, encoding=None if "b" in mode else "utf-8") as handle:
                yield handle
                handle.flush()
                os.fsync(handle.fileno())
        except OSError as exc:
            if exc.filename is not None and exc.filename != tmp:
                raise  # about another file (one the writer read), not this write
            raise _write_error(path, exc) from None
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual mode
        if _BATCHES:
            _BATCHES[-1].append((tmp, path))
        else:
            _install(tmp, path)
            _fsync_dir(path.parent if str(path.parent) else Path("."))
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` atomically."""
    with atomic_open(path) as handle:
        handle.write(text)
    return Path(path)


def write_bytes_with(path: str | Path, writer: Callable[[IO[bytes]], None]) -> Path:
    """Write a binary file atomically through ``writer(handle)``."""
    with atomic_open(path, "wb") as handle:
        writer(handle)
    return Path(path)


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON atomically (NaN/inf stored as null)."""
    return write_text(path, json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


def csv_text(columns: tuple[str, ...] | list[str], data: np.ndarray) -> str:
    """CSV text of a numeric table, full precision (``%.17g``)."""
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", fmt="%.17g", header=",".join(columns), comments="")
    return buf.getvalue()


def write_csv(path: str | Path, columns: tuple[str, ...] | list[str], data: np.ndarray) -> Path:
    """Write a numeric table as CSV atomically."""
    return write_text(path, csv_text(columns, data))


def provenance(config: Config, **extra: Any) -> dict[str, Any]:
    """What to record beside an output: version, every parameter that took effect, extras.

    Fields that take no effect in ``config`` (:func:`scanvib.config.effect.inert_keys`)
    are left out, so the record shows what was run.
    """
    from scanvib.config.effect import effective_dict

    return {"scanvib_version": __version__, "parameters": effective_dict(config), **extra}


def sidecar_path(path: str | Path) -> Path:
    """``run.csv`` → ``run.json``."""
    return Path(path).with_suffix(".json")
