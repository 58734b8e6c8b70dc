"""The parts folder of a sweep: chunk files that prove which sweep wrote them.

Each chunk file carries, in the same atomic write as its rows, the sweep's
identity and a checksum of the rows:

CSV chunks
    A first line ``# scanvib-sweep 1 sweep=<id> chunk=<k> rows=<n> sha256=<hex>``,
    then the rows (no header). ``sha256`` is the SHA-256 of the rows' bytes.
Parquet chunks
    The same fields, as JSON, in the schema metadata key ``scanvib-sweep``;
    ``sha256`` is :func:`table_digest` of the table (its columns, their types
    and every value).

``id`` is :func:`sweep_digest` of the sweep's definition, which holds the base
configuration, the grid or samples, the chunk size, the output format and the
scanvib version; with the chunk index ``k`` and its row count ``n`` it names
the one place the rows belong to. The proof is inside the file, not in a
sidecar, so that one rename installs rows and proof together: no interruption
can leave a finished chunk without its proof (which the sweep could then
neither keep nor remove, as it could not tell it from a file it did not write).

On resume (:meth:`Parts.scan`), before any new work, every entry of the folder
is examined: a chunk of this sweep whose identity and checksum verify is kept;
a hidden temporary file of an interrupted chunk write is ignored (and removed
when the sweep finishes). Anything else is refused with one line naming it
and what to do (:class:`~scanvib.errors.OutputError`, exit 2): an unknown
file, a symbolic link (never followed), a folder, a chunk of another sweep, a
damaged chunk. Nothing is deleted that the sweep did not write itself:
:meth:`Parts.clean` removes only regular files under the sweep's own names,
and a chunk only once it has verified.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import stat
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.errors import OutputError, ScanvibError
from scanvib.gateway.reading import decode_text, file_kind, parse_json, read_bytes
from scanvib.io.files import atomic_open
from scanvib.tuning.sweep_table import arrow_schema, arrow_table, csv_rows

__all__ = [
    "CHUNK_MARK",
    "METADATA_KEY",
    "ROW_BYTES",
    "Parts",
    "chunk_header",
    "sweep_digest",
    "table_digest",
]

#: The first words of a CSV chunk's first line (the version of the chunk layout follows).
CHUNK_MARK = "# scanvib-sweep"
#: The schema metadata key of a Parquet chunk's identity.
METADATA_KEY = b"scanvib-sweep"
#: Bytes allowed per row and column of a chunk file, plus a fixed allowance per row (a
#: failure reason): a file larger than that is refused by its size before it is read.
ROW_BYTES = (256, 16384)

_HEADER = re.compile(
    rb"# scanvib-sweep 1 sweep=(?P<sweep>[0-9a-f]{64}) chunk=(?P<chunk>[0-9]{1,10}) "
    rb"rows=(?P<rows>[0-9]{1,12}) sha256=(?P<sha256>[0-9a-f]{64})"
)
_HINT = "remove it, or choose another output"


def sweep_digest(definition: dict[str, Any]) -> str:
    """The identity of a sweep: the SHA-256 of its definition as canonical JSON.

    Examples
    --------
    >>> sweep_digest({"b": 1, "a": [2.5]}) == sweep_digest({"a": [2.5], "b": 1})
    True
    >>> len(sweep_digest({}))
    64
    """
    text = json.dumps(definition, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def chunk_header(sweep: str, k: int, rows: bytes, n: int) -> bytes:
    """The first line of CSV chunk ``k`` of sweep ``sweep`` holding ``n`` ``rows``.

    Examples
    --------
    >>> chunk_header("0" * 64, 3, b"1.0,2.0\\n", 1).decode()[:40]
    '# scanvib-sweep 1 sweep=0000000000000000'
    """
    digest = hashlib.sha256(rows).hexdigest()
    return f"{CHUNK_MARK} 1 sweep={sweep} chunk={k} rows={n} sha256={digest}\n".encode()


def table_digest(table: Any) -> str | None:
    """SHA-256 of an Arrow table's columns: names, types and values (None if it holds nulls).

    Deterministic for equal tables however they are chunked or stored (NaN is
    hashed as one value), so a table read back from Parquet hashes as written.
    """
    import pyarrow as pa

    digest = hashlib.sha256()
    for name, column in zip(table.column_names, table.columns, strict=True):
        if column.null_count:
            return None
        digest.update(f"{name}\0{column.type}\0{len(column)}\0".encode())
        if pa.types.is_string(column.type):
            for text in column.to_pylist():
                data = text.encode("utf-8", "surrogatepass")
                digest.update(len(data).to_bytes(8, "little") + data)
            continue
        values = np.asarray(column.to_numpy())
        if values.dtype.kind == "f":
            values = np.where(np.isnan(values), np.nan, values)
        digest.update(np.ascontiguousarray(values, dtype=values.dtype.newbyteorder("<")).tobytes())
    return digest.hexdigest()


class Parts:
    """The chunk files of one sweep in its parts folder (see the module docstring).

    Parameters
    ----------
    folder : Path
        The parts folder (:func:`scanvib.tuning.lock.parts_dir`).
    fmt : str
        ``"csv"`` or ``"parquet"``.
    sweep : str
        The sweep's identity (:func:`sweep_digest`).
    columns : list of str
        The table's columns, in order.
    kinds : dict
        Column → kind (:func:`scanvib.tuning.sweep_table.arrow_schema`).
    chunk_size, n_runs : int
        Runs per chunk, and in the whole sweep.
    """

    def __init__(
        self,
        folder: Path,
        fmt: str,
        sweep: str,
        columns: list[str],
        kinds: dict[str, str],
        chunk_size: int,
        n_runs: int,
    ) -> None:
        self.folder, self.fmt, self.sweep = folder, fmt, sweep
        self.columns, self.kinds = list(columns), dict(kinds)
        self.chunk_size, self.n_runs = chunk_size, n_runs
        self.n_chunks = -(-n_runs // chunk_size)
        self._name = re.compile(rf"chunk-(?P<k>[0-9]{{7,10}})\.{fmt}")
        self._temp = re.compile(rf"\.chunk-[0-9]{{7,10}}\.{fmt}\..+\.tmp", re.DOTALL)
        #: Names of the chunk files verified or written by this object (safe to remove).
        self._ours: set[str] = set()

    def rows(self, k: int) -> int:
        """Number of runs of chunk ``k``."""
        return min((k + 1) * self.chunk_size, self.n_runs) - k * self.chunk_size

    def path(self, k: int) -> Path:
        """The file of chunk ``k``."""
        return self.folder / f"chunk-{k:07d}.{self.fmt}"

    def _max_bytes(self, k: int) -> int:
        per_cell, per_row = ROW_BYTES
        return 65536 + self.rows(k) * (per_cell * len(self.columns) + per_row)

    def _refuse(self, path: Path, problem: str, hint: str = _HINT) -> OutputError:
        return OutputError(f"{str(path)!r} in the sweep's parts folder {problem}; {hint}")

    # --- writing ---------------------------------------------------------------------------

    def write(self, k: int, chunk: dict[str, Any]) -> None:
        """Write chunk ``k`` atomically with its identity and checksum."""
        path = self.path(k)
        if self.fmt == "csv":
            rows = csv_rows(self.columns, chunk).encode("utf-8", "surrogateescape")
            with atomic_open(path, "wb") as handle:
                handle.write(chunk_header(self.sweep, k, rows, self.rows(k)))
                handle.write(rows)
        else:
            import pyarrow.parquet as pq

            table = arrow_table(self.columns, self.kinds, chunk)
            identity = {"sweep": self.sweep, "chunk": k, "rows": table.num_rows}
            identity["sha256"] = table_digest(table)
            table = table.replace_schema_metadata({METADATA_KEY: json.dumps(identity).encode()})
            with atomic_open(path, "wb") as handle:
                pq.write_table(table, handle)
        self._ours.add(path.name)

    # --- reading ---------------------------------------------------------------------------

    def load(self, k: int) -> Any:
        """Chunk ``k``, verified: its rows (bytes, CSV) or its table (Parquet, no metadata).

        Raises
        ------
        OutputError
            If the file is not chunk ``k`` of this sweep exactly as the sweep wrote it.
        """
        path = self.path(k)
        try:
            raw = read_bytes(
                path, what=f"sweep chunk {str(path)!r}", max_bytes=self._max_bytes(k),
                error=OutputError, allowed="a chunk file the sweep wrote",
            )  # fmt: skip
        except ScanvibError as exc:
            raise OutputError(f"{exc}; {_HINT}") from None
        loaded = (
            self._load_csv(path, k, raw) if self.fmt == "csv" else self._load_parquet(path, k, raw)
        )
        self._ours.add(path.name)
        return loaded

    def _check_identity(self, path: Path, k: int, sweep: str, chunk: int, rows: int) -> None:
        if sweep != self.sweep:
            raise self._refuse(
                path,
                "belongs to another sweep (another definition, chunk size, format or "
                "scanvib version)",
            )
        if chunk != k:
            raise self._refuse(path, f"holds chunk {chunk} of this sweep, not chunk {k}")
        if rows != self.rows(k):
            raise self._refuse(
                path, f"is damaged: it says it holds {rows} rows, chunk {k} has {self.rows(k)}"
            )

    def _damaged(self, path: Path) -> OutputError:
        return self._refuse(
            path,
            "is damaged: its rows do not match the checksum the sweep wrote",
            "remove it (the sweep computes it again), or choose another output",
        )

    def _load_csv(self, path: Path, k: int, raw: bytes) -> bytes:
        head, newline, rows = raw.partition(b"\n")
        match = _HEADER.fullmatch(head) if newline else None
        if match is None:
            raise self._refuse(
                path, f"does not start with the {CHUNK_MARK!r} line of a chunk the sweep wrote"
            )
        self._check_identity(
            path, k, match["sweep"].decode(), int(match["chunk"]), int(match["rows"])
        )
        if hashlib.sha256(rows).hexdigest() != match["sha256"].decode():
            raise self._damaged(path)
        return rows

    def _load_parquet(self, path: Path, k: int, raw: bytes) -> Any:
        import pyarrow as pa
        import pyarrow.parquet as pq

        try:
            source = pq.ParquetFile(pa.BufferReader(raw))
            meta = source.schema_arrow.metadata or {}
        except Exception:  # pyarrow's many errors: not a Parquet file we can read
            raise self._refuse(path, "is not a readable Parquet file") from None
        if METADATA_KEY not in meta:
            raise self._refuse(path, "has no scanvib-sweep identity: the sweep did not write it")
        try:
            text = decode_text(meta[METADATA_KEY], what="identity", error=OutputError)
            identity = parse_json(text, what="identity", error=OutputError)
        except ScanvibError:
            identity = None
        fields = {"sweep": str, "chunk": int, "rows": int, "sha256": str}
        if not isinstance(identity, dict) or any(
            type(identity.get(name)) is not kind for name, kind in fields.items()
        ):
            raise self._refuse(path, "has a damaged scanvib-sweep identity")
        self._check_identity(path, k, identity["sweep"], identity["chunk"], identity["rows"])
        try:
            table = source.read().replace_schema_metadata(None)
        except Exception:  # a damaged data page
            raise self._damaged(path) from None
        schema = arrow_schema(self.columns, self.kinds)
        if not table.schema.equals(schema) or table.num_rows != self.rows(k):
            raise self._damaged(path)
        if table_digest(table) != identity["sha256"]:
            raise self._damaged(path)
        return table

    # --- the folder ------------------------------------------------------------------------

    def _entry_problem(self, path: Path, info: os.stat_result) -> str | None:
        """What is wrong with an entry of the folder by its name and type (None: a chunk)."""
        match = self._name.fullmatch(path.name)
        if stat.S_ISLNK(info.st_mode):
            return "is a symbolic link, not a chunk the sweep wrote"
        kind = file_kind(info.st_mode)
        if kind is not None:
            return f"is {kind}, not a chunk the sweep wrote"
        if match is None:
            return "is not a file the sweep writes"
        k = int(match["k"])
        if k >= self.n_chunks or self.path(k).name != path.name:
            return f"is not one of this sweep's {self.n_chunks} chunk files"
        return None

    def _entries(self) -> list[tuple[Path, os.stat_result]]:
        """The folder's entries, sorted (none if it does not exist); the folder itself checked."""
        try:
            info = os.lstat(self.folder)
        except FileNotFoundError:
            return []
        except OSError as exc:
            raise OutputError(
                f"the sweep's parts folder {str(self.folder)!r} cannot be read: "
                f"{exc.strerror or type(exc).__name__}"
            ) from None
        if not stat.S_ISDIR(info.st_mode):
            kind = "a symbolic link" if stat.S_ISLNK(info.st_mode) else file_kind(info.st_mode)
            raise OutputError(
                f"the sweep's parts folder {str(self.folder)!r} is {kind or 'a file'}; allowed: "
                f"a folder the sweep creates itself; {_HINT}"
            )
        try:
            names = sorted(os.listdir(self.folder))
            return [(self.folder / n, os.lstat(self.folder / n)) for n in names]
        except OSError as exc:
            raise OutputError(
                f"the sweep's parts folder {str(self.folder)!r} cannot be read: "
                f"{exc.strerror or type(exc).__name__}"
            ) from None

    def holds_anything(self) -> bool:
        """Whether the parts folder exists and is not an empty folder."""
        try:
            return bool(self._entries())
        except OutputError:
            return True

    def scan(self) -> set[int]:
        """The chunks already finished, each verified; anything else refused.

        Raises
        ------
        OutputError
            At the first entry (by name) that is not a temporary file of the
            sweep's writes or a chunk of this sweep that verifies.
        """
        chunks = []
        for path, info in self._entries():
            if self._temp.fullmatch(path.name) and stat.S_ISREG(info.st_mode):
                continue  # an interrupted write of a chunk: removed by clean()
            problem = self._entry_problem(path, info)
            if problem is not None:
                link = stat.S_ISLNK(info.st_mode)
                hint = "remove the link (what it points to is left alone)" if link else "remove it"
                raise self._refuse(path, problem, f"{hint}, or choose another output")
            chunks.append(int(self._name.fullmatch(path.name)["k"]))  # type: ignore[index]
        for k in chunks:
            self.load(k)
        return set(chunks)

    def clean(self) -> None:
        """Remove the sweep's own files, then the folder if it is empty.

        A chunk file is removed only if this object wrote or verified it, or
        it verifies now; a temporary file only if its name is one of a chunk
        write's; links, folders and anything else are left alone (and not
        followed).
        """
        try:
            entries = self._entries()
        except OutputError:
            return
        for path, info in entries:
            if not stat.S_ISREG(info.st_mode):
                continue
            ours = bool(self._temp.fullmatch(path.name)) or path.name in self._ours
            match = self._name.fullmatch(path.name)
            if not ours and match is not None and self._entry_problem(path, info) is None:
                with contextlib.suppress(OutputError):
                    self.load(int(match["k"]))
                    ours = True
            if ours:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(path)
        with contextlib.suppress(OSError):  # not empty: a file scanvib did not write
            self.folder.rmdir()
