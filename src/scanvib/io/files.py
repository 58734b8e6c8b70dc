"""Output at the edges: one output-path policy, atomic file writes and run sidecars.

Every file is written to a temporary file in the destination folder and then
renamed over the destination, so a reader never sees a half-written file and
an interrupted job leaves only the files it had finished.

One policy for every command (:class:`Outputs`): all outputs of a command,
sidecars included, are resolved before any work starts; two outputs that are
the same file, an output that is one of the command's inputs, or an empty
path are refused. The inputs are also *protected* for the rest of the process
(:func:`protect`): :func:`atomic_open` refuses to replace a protected file,
so no input is overwritten even by an output nobody declared. Folders that a
failed command created are removed again if they stayed empty
(:func:`remove_created_dirs`); existing files are never removed.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from scanvib.config.params import Config
from scanvib.errors import OutputError
from scanvib.version import __version__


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


#: Real paths of the current command's inputs; :func:`atomic_open` never replaces them.
_PROTECTED: set[str] = set()
#: Folders created by :func:`prepare_dir` in the current command, oldest first.
_CREATED: list[Path] = []


def _key(path: str | Path) -> str:
    """The identity of a path: its real path (links resolved), or the inode if it exists."""
    return os.path.realpath(os.fspath(path))


def protect(path: str | Path) -> None:
    """Mark ``path`` as an input of the current command: it will never be written."""
    _PROTECTED.add(_key(path))
    with contextlib.suppress(OSError):
        st = os.stat(path)
        _PROTECTED.add(f"inode:{st.st_dev}:{st.st_ino}")


def _is_protected(path: Path) -> bool:
    if _key(path) in _PROTECTED:
        return True
    try:
        st = os.stat(path)
    except OSError:
        return False
    return f"inode:{st.st_dev}:{st.st_ino}" in _PROTECTED


def reset() -> None:
    """Forget the protected inputs and created folders (at the start of a command)."""
    _PROTECTED.clear()
    _CREATED.clear()


def remove_created_dirs() -> None:
    """Remove the folders this command created that are still empty (deepest first)."""
    for path in sorted(_CREATED, key=lambda p: len(p.parts), reverse=True):
        with contextlib.suppress(OSError):
            path.rmdir()  # only succeeds on an empty folder
    _CREATED.clear()


def _reason(exc: OSError) -> str:
    if exc.errno == errno.ENAMETOOLONG:
        return "the file name is too long"
    return exc.strerror or type(exc).__name__


def prepare_dir(path: str | Path) -> Path:
    """Create ``path`` (and parents) as a writable folder, or raise OutputError."""
    if not os.fspath(path):
        raise OutputError("output folder '' is empty; allowed: a folder name")
    path = Path(path)
    try:
        missing = [p for p in (path, *path.parents) if not p.exists()]
        path.mkdir(parents=True, exist_ok=True)
        _CREATED.extend(reversed(missing))
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise OutputError(f"output folder {str(path)!r} is not writable: {_reason(exc)}") from None
    return path


def _name_fits(path: Path) -> None:
    """Refuse a file name the folder cannot hold, with the temporary name's extra characters."""
    folder = path.parent if str(path.parent) else Path(".")
    try:
        limit = os.pathconf(folder if folder.exists() else ".", "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    extra = len(".") + len(".") + 8 + len(".tmp")  # the name mkstemp gives the temporary file
    if len(path.name.encode()) + extra > limit:
        raise OutputError(
            f"output file {str(path)!r} cannot be written: the file name is too long; "
            f"allowed: at most {limit - extra} bytes"
        )


def check_file_target(path: str | Path) -> Path:
    """Check that a file can be created at ``path`` (its folder is made if needed)."""
    if not os.fspath(path):
        raise OutputError("output file '' is empty; allowed: a file name")
    path = Path(path)
    try:
        if path.is_dir():
            raise OutputError(f"output file {str(path)!r} is a folder")
    except OSError as exc:
        raise OutputError(f"output file {str(path)!r} cannot be written: {_reason(exc)}") from None
    _name_fits(path)
    if _is_protected(path):
        raise OutputError(f"output file {str(path)!r} is one of the inputs; allowed: another file")
    prepare_dir(path.parent if str(path.parent) else Path("."))
    return path


class Outputs:
    """The outputs of one command, checked together before any work starts.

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
        for label, path in inputs:
            if path is not None:
                self._inputs.setdefault(_key(path), label)
                protect(path)

    def _claim(self, label: str, path: Path) -> None:
        key = _key(path)
        if key in self._inputs or _is_protected(path):
            what = self._inputs.get(key)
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

    def file(self, label: str, path: str | Path, *, sidecar: bool = False) -> Path:
        """Claim an output file (and its ``.json`` sidecar); check it can be created."""
        if not os.fspath(path):
            raise OutputError(f"{label} '' is empty; allowed: a file name")
        path = Path(path)
        self._claim(label, path)
        check_file_target(path)
        if sidecar:
            side = sidecar_path(path)
            if _key(side) == _key(path):
                raise OutputError(
                    f"{label} {str(path)!r} ends in .json, the name of its own sidecar; "
                    f"allowed: another suffix, e.g. {str(path.with_suffix('.csv'))!r}"
                )
            self._claim(f"the sidecar of {label}", side)
        return path

    def folder(self, label: str, path: str | Path, companions: Iterable[str | Path] = ()) -> Path:
        """Claim an output folder: every file directly in it is the command's to write.

        An input that lies directly in the folder, or another output there, is
        refused (sub-folders are not claimed), except the ``companions``: files
        the command itself places there beside the folder's own (``analyze``'s
        ``DIR/analysis.json``), claimed afterwards with :meth:`file`.
        """
        if not os.fspath(path):
            raise OutputError(f"{label} '' is empty; allowed: a folder name")
        path = Path(path)
        try:
            is_file = path.exists() and not path.is_dir()
        except OSError as exc:
            raise OutputError(f"{label} {str(path)!r} cannot be written: {_reason(exc)}") from None
        if is_file:
            raise OutputError(f"{label} {str(path)!r} is a file; allowed: a folder")
        key = _key(path)
        for where, what in ((self._inputs, "the input"), (self._seen, "")):
            for other, other_label in where.items():
                if os.path.dirname(other) == key:
                    raise OutputError(
                        f"{what + ' ' if what else ''}{other_label} {other!r} lies in the output "
                        f"folder {label} {str(path)!r}, whose files scanvib writes; allowed: "
                        "a path outside that folder"
                    )
        if key in self._folders or key in self._seen:
            raise OutputError(f"{label} {str(path)!r} is also another output; allowed: another")
        self._folders[key] = label
        self._companions.update(_key(c) for c in companions)
        return path


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it over ``path`` on success."""
    path = Path(path)
    check_file_target(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise OutputError(f"output file {str(path)!r} cannot be written: {_reason(exc)}") from None
    try:
        with os.fdopen(fd, mode, encoding=None if "b" in mode else "utf-8") as handle:
            yield handle
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, path)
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
