"""The manifest of a sweep (``OUT.json``): read within limits, every field checked.

The manifest is read through :mod:`scanvib.gateway.reading` (a regular file
only, so a FIFO cannot hang the sweep; a size limit; nesting depth and
integer length limits) and then its structure is checked field by field
(:func:`manifest_problem`), so that a manifest that is not one (``{"definition":
null}``, a list, a field of the wrong type) is one refusal, never an internal
error. A finished sweep's manifest records the size, row count and SHA-256 of
the table it wrote (``output``): a rerun reports "already complete" only if
the table still verifies against it (:func:`output_problem`).
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path
from typing import IO, Any

from scanvib.errors import OutputError, ScanvibError
from scanvib.gateway.reading import file_digest, read_json

__all__ = [
    "MANIFEST_KIND",
    "HashingWriter",
    "manifest_problem",
    "output_problem",
    "read_manifest",
]

#: The ``kind`` of a sweep manifest.
MANIFEST_KIND = "scanvib sweep"

_HEX64 = re.compile(r"[0-9a-f]{64}")
#: Each field of a manifest → the JSON types it may have (None: null).
_FIELDS: dict[str, tuple[type | None, ...]] = {
    "kind": (str,),
    "complete": (bool,),
    "definition": (dict,),
    "columns": (list,),
    "n_chunks": (int,),
    "diverged": (int, None),
    "data": (str,),
    "output": (dict, None),
}
_TYPE_NAMES = {dict: "an object", list: "a list", str: "a string", bool: "true or false",
               int: "an integer", float: "a number", None: "null"}  # fmt: skip


def _json_type(value: Any) -> type | None:
    if value is None:
        return None
    if isinstance(value, bool):
        return bool
    return type(value)


def _output_fields_problem(record: dict[str, Any]) -> str | None:
    for name in ("bytes", "rows"):
        value = record.get(name)
        if _json_type(value) is not int or value < 0:
            return f"its field output.{name} is not a count"
    if not isinstance(record.get("sha256"), str) or not _HEX64.fullmatch(record["sha256"]):
        return "its field output.sha256 is not a SHA-256 digest"
    return None


def manifest_problem(manifest: Any) -> str | None:
    """What makes ``manifest`` (parsed JSON) not a sweep manifest; None if it is one.

    Examples
    --------
    >>> manifest_problem({"definition": None})
    "its field 'kind' is missing"
    >>> good = {"kind": "scanvib sweep", "complete": False, "definition": {}, "columns": ["a"],
    ...         "n_chunks": 1, "diverged": None, "data": "s.csv", "output": None}
    >>> manifest_problem(good) is None
    True
    >>> manifest_problem({**good, "definition": None})
    "its field 'definition' is null, not an object"
    """
    if not isinstance(manifest, dict):
        return f"it is {_TYPE_NAMES.get(_json_type(manifest), 'a number')}, not an object"
    for name, types in _FIELDS.items():
        if name not in manifest:
            return f"its field {name!r} is missing"
        got = _json_type(manifest[name])
        if got not in types:
            allowed = " or ".join(_TYPE_NAMES[t] for t in types)
            return f"its field {name!r} is {_TYPE_NAMES.get(got, 'a number')}, not {allowed}"
    if manifest["kind"] != MANIFEST_KIND:
        return f"its field 'kind' is not {MANIFEST_KIND!r}"
    if not all(isinstance(c, str) for c in manifest["columns"]):
        return "its field 'columns' holds a value that is not a string"
    if manifest["complete"] != (manifest["output"] is not None):
        return "its fields 'complete' and 'output' disagree"
    if manifest["output"] is not None:
        return _output_fields_problem(manifest["output"])
    return None


def read_manifest(path: Path, out: Path, max_bytes: int) -> dict[str, Any]:
    """The manifest at ``path`` (of the sweep into ``out``), read and checked.

    Raises
    ------
    OutputError
        If it cannot be read within the limits or is not a sweep manifest; the
        message names the file and what to do.
    """
    hint = f"move it away, or choose another output than {str(out)!r}"
    what = f"sweep manifest {str(path)!r}"
    try:
        manifest = read_json(path, what=what, max_bytes=max_bytes, error=OutputError)
    except ScanvibError as exc:
        raise OutputError(f"{exc}; {hint}") from None
    problem = manifest_problem(manifest)
    if problem is not None:
        raise OutputError(f"{what} is not a scanvib sweep manifest: {problem}; {hint}")
    return manifest


def output_problem(out: Path, record: dict[str, Any]) -> str | None:
    """Why the table ``out`` is not the one ``record`` (a manifest's ``output``) describes.

    None if its size and SHA-256 are those recorded. Reads ``out`` in blocks
    (:func:`scanvib.gateway.reading.file_digest`), never more than its recorded size.
    """
    try:
        size = os.stat(out).st_size
    except OSError as exc:
        return f"it cannot be read: {exc.strerror or type(exc).__name__}"
    if size != record["bytes"]:
        return f"it holds {size} bytes, not the {record['bytes']} the sweep wrote"
    try:
        digest, size = file_digest(
            out, what=f"sweep table {str(out)!r}", max_bytes=record["bytes"], error=OutputError
        )
    except ScanvibError as exc:
        return str(exc)
    if size != record["bytes"]:
        return f"it holds {size} bytes, not the {record['bytes']} the sweep wrote"
    if digest != record["sha256"]:
        return "its content is not what the sweep wrote (its SHA-256 differs)"
    return None


class HashingWriter:
    """A binary file that hashes (SHA-256) and counts every byte written through it.

    Examples
    --------
    >>> import io
    >>> sink = HashingWriter(io.BytesIO())
    >>> sink.write(b"abc")
    3
    >>> sink.size, sink.hexdigest()[:16]
    (3, 'ba7816bf8f01cfea')
    """

    def __init__(self, handle: IO[bytes]) -> None:
        self._handle = handle
        self._digest = hashlib.sha256()
        self.size = 0

    def write(self, data: bytes) -> int:
        """Write ``data`` (bytes or a buffer), hashing it."""
        data = bytes(data)
        self._digest.update(data)
        self.size += len(data)
        return self._handle.write(data)

    def tell(self) -> int:
        """The bytes written so far."""
        return self.size

    def flush(self) -> None:
        """Flush the file."""
        self._handle.flush()

    def writable(self) -> bool:
        """Always true."""
        return True

    @property
    def closed(self) -> bool:
        """Whether the file is closed."""
        return self._handle.closed

    def close(self) -> None:
        """Do nothing: the file belongs to whoever opened it."""

    def hexdigest(self) -> str:
        """The SHA-256 of what was written, in hex."""
        return self._digest.hexdigest()

    def record(self, rows: int) -> dict[str, Any]:
        """The manifest's ``output`` record of the table written."""
        return {"bytes": self.size, "rows": rows, "sha256": self.hexdigest()}
