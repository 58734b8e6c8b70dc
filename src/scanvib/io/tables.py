"""One CSV reader: a header row, then columns of floats, refused in one line when unusable.

:func:`read_table` reads the CSV files scanvib takes as input (rig logs, test
plans, plate profiles). It checks the file before reading it (a regular
file, refused by its type before it is opened, and its size through the
caller's check), reads it through the one way in
(:func:`scanvib.gateway.reading.read_bytes`), drops a UTF-8 byte-order mark
(as spreadsheet programs write it), refuses binary and non-UTF-8 files,
skips blank lines and ``#`` comment lines, finds the wanted columns by their
header names and converts them to floats, refusing a non-number, a NaN or an
infinity and a value beyond the column's limit. A wanted name that the header
holds twice, or two wanted columns that read one header column, are refused:
the log would be ambiguous. A number is a plain decimal number
(:func:`parse_number`), not whatever :class:`float` takes (``1_000``, ``٣``).
:func:`read_text` is the first half alone (the checked text of a file).

Every refusal is one line that names the file and, for a cell, the row (or
line) and the column, and never quotes the file's content. Its wording comes
from :data:`MESSAGES`, which a caller may override entry by entry
(``messages=``) so that each kind of file keeps its own words; the fields each
entry can use are listed there. The error class is the caller's too
(``error=``, default :class:`~scanvib.errors.ConfigError`).

This module reads only: the "core is pure" contract lets the rooms below the
analysis (``rig``, ...) import it, so it imports neither :mod:`scanvib.io.files`
nor :mod:`scanvib.io.figures` nor :mod:`scanvib.io.progress`.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> from scanvib.io.tables import read_table
>>> with tempfile.TemporaryDirectory() as folder:
...     path = Path(folder) / "profile.csv"
...     _ = path.write_text("\\ufeffx,h,note\\n0,0,start\\n0.5,1e-5,\\n")
...     table = read_table(path, ("x", "h"), where="profile")
>>> table.header, table["h"].tolist(), table.rows
(('x', 'h', 'note'), [0.0, 1e-05], 2)
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanvib.errors import ConfigError, ScanvibError
from scanvib.gateway.reading import file_kind, read_bytes

__all__ = [
    "MESSAGES",
    "Rows",
    "Table",
    "parse_number",
    "read_rows",
    "read_table",
    "read_text",
]

#: The wording of each refusal, as :meth:`str.format` templates. Every entry has
#: ``where`` (the file as the caller names it). No entry can quote the file's
#: content (a header line, a cell as written): a file given by mistake (a scenario's
#: ``surface.file = "/etc/shadow"``) must not leak into a message. Entries and
#: their other fields:
#:
#: ``missing`` / ``unreadable``: the file does not exist / cannot be opened or read;
#: ``reason`` (the system's text, e.g. "No such file or directory") and ``error``
#: (the same). ``not_file``: not a regular file; ``kind`` ("a folder", "a FIFO (named
#: pipe)", ...). A file swapped or grown between the check and the read is refused in
#: the words of :func:`scanvib.gateway.reading.read_bytes`.
#: ``binary``: it holds NUL bytes. ``not_utf8``: ``byte``, ``offset`` and ``error``.
#: ``bad_csv``: ``reason``. ``empty``: no line but blank or comment lines.
#: ``no_column``: ``wanted`` (the first missing header name), ``missing`` (all of
#: them, joined by " or "), ``width`` (the header's number of columns) and ``hint``.
#: ``duplicate``: ``column`` (a wanted header name), ``first`` and ``second`` (its
#: positions in the header, from 1). ``same_column``: ``name`` and ``other`` (two of
#: the caller's columns that ``rename`` maps to one header name) and ``column``.
#: Cells (``row``: data row from 1, ``line``: line of the file from 1, ``column``:
#: header name, ``name``: the caller's name of the column, ``position``: the column's
#: position from 1): ``fields`` (``count`` fields against ``width``), ``blank`` (an
#: empty or absent cell), ``not_number`` (anything but a plain decimal number: see
#: :func:`parse_number`), ``not_finite`` (NaN, infinity, or a number beyond the
#: float range) and ``out_of_range`` (``value``: the number read, ``text``: as written,
#: a plain decimal number and nothing else, ``limit``, ``unit``).
#: ``few_rows``: ``rows`` against ``min_rows``.
MESSAGES: Mapping[str, str] = {
    "missing": "{where} cannot be read: {reason}",
    "unreadable": "{where} cannot be read: {reason}",
    "not_file": "{where} is not a regular file ({kind}); allowed: a CSV file",
    "binary": "{where} is a binary file (it holds NUL bytes); allowed: a text CSV",
    "not_utf8": (
        "{where} is not UTF-8 text (byte 0x{byte:02x} at offset {offset}); "
        "allowed: a UTF-8 CSV file"
    ),
    "bad_csv": "{where} is not a valid CSV file ({reason})",
    "empty": "{where} is empty",
    "no_column": (
        "{where} has no column {wanted!r} (none of the {width} names of its header row){hint}"
    ),
    "duplicate": (
        "{where} has the column {column!r} twice in its header (columns {first} and {second}); "
        "allowed: each name once"
    ),
    "same_column": (
        "{where}: {name!r} and {other!r} both read the column {column!r}; "
        "allowed: a column of their own for each"
    ),
    "fields": "{where}: row {row} has {count} fields, the header has {width}",
    "blank": "{where}: row {row}, column {column!r} is empty",
    "not_number": (
        "{where}: row {row}, column {column!r} is not a number; "
        "allowed: a decimal number such as -1.5e-3"
    ),
    "not_finite": (
        "{where}: row {row} has a non-finite value in column {column!r} (NaN or infinity); "
        "remove or repair the row"
    ),
    "out_of_range": (
        "{where}: row {row}, column {column!r} = {text} is out of range; "
        "allowed: |{name}| <= {limit:g} {unit}"
    ),
    "few_rows": "{where} has {rows} rows; at least {min_rows} are needed",
}

# A plain decimal number: ASCII digits, an optional sign, point and exponent. float() also
# takes "1_000", Unicode digits, "nan", "inf" and surrounding Unicode white space.
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
#: Characters stripped around a cell (blanks and tabs only).
_BLANKS = " \t"


def parse_number(text: str) -> float | None:
    """A CSV cell as a float, or None if it is not a plain decimal number.

    Blanks and tabs around the number are ignored. ``nan``, ``inf`` and a
    number beyond the float range give a non-finite float (refused by
    :func:`read_table` as ``not_finite``); everything else that
    :class:`float` would also take is not a number here: ``1_000``, Unicode
    digits (``"٣"``), ``0x10``, other white space.

    Examples
    --------
    >>> parse_number(" -1.5e-3 "), parse_number("1_000"), parse_number("\u0663")
    (-0.0015, None, None)
    >>> parse_number("NaN"), parse_number("1e999")
    (nan, inf)
    """
    text = text.strip(_BLANKS)
    if _NUMBER.fullmatch(text) or _NON_FINITE.fullmatch(text):
        return float(text)
    return None


@dataclass(frozen=True)
class Table:
    """The float columns :func:`read_table` found.

    Attributes
    ----------
    header : tuple of str
        Every header name of the file, in file order (stripped; lower case if asked).
    columns : dict
        The caller's column name → its values (float64, one per data row).
    lines : numpy.ndarray
        The line of the file (from 1) on which each data row starts.
    """

    header: tuple[str, ...]
    columns: dict[str, np.ndarray]
    lines: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    @property
    def rows(self) -> int:
        """Number of data rows."""
        return int(self.lines.size)


class _Refusal:
    """Raises ``error`` with the caller's wording of each refusal."""

    def __init__(self, where: str, messages: Mapping[str, str] | None, error: type) -> None:
        self.where, self.error = where, error
        self.messages = {**MESSAGES, **(messages or {})}

    def __call__(self, entry: str, /, **fields: object) -> ScanvibError:
        return self.error(self.messages[entry].format(where=self.where, **fields).rstrip())


def _first_line(exc: BaseException) -> str:
    text = str(exc)
    return text.splitlines()[0] if text else type(exc).__name__


def read_text(
    path: str | os.PathLike[str],
    *,
    where: str | None = None,
    check_size: Callable[[int], None] | None = None,
    messages: Mapping[str, str] | None = None,
    error: type[ScanvibError] = ConfigError,
) -> str:
    """The text of a file, checked before and while it is read; a leading BOM is dropped.

    The file is refused by its type before it is opened (a FIFO, a device, a
    folder), then ``check_size`` sees its size, then the one way in
    (:func:`scanvib.gateway.reading.read_bytes`) reads at most that many bytes
    from a non-blocking descriptor it checks again.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    where : str, optional
        How messages name the file (default: ``file 'PATH'``).
    check_size : callable, optional
        Called with the file's size in bytes before it is read; raises to
        refuse a file too big for this machine.
    messages : mapping, optional
        Wording overrides of :data:`MESSAGES`.
    error : type
        The exception raised.

    Raises
    ------
    error
        A missing, unreadable, non-regular, growing, binary or non-UTF-8 file.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from scanvib.errors import ConfigError
    >>> from scanvib.io.tables import read_text
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     _ = (Path(folder) / "a.csv").write_bytes(b"t,u\\x00\\n")
    ...     try:
    ...         read_text(Path(folder) / "a.csv", where="plan")
    ...     except ConfigError as exc:
    ...         print(exc)
    plan is a binary file (it holds NUL bytes); allowed: a text CSV
    """
    path = Path(path)
    refuse = _Refusal(where or f"file {str(path)!r}", messages, error)
    try:
        info = os.stat(path)
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the name
        if not isinstance(exc, OSError):
            raise refuse("unreadable", reason="the name holds a NUL byte", error="") from None
        kind = "missing" if isinstance(exc, FileNotFoundError) else "unreadable"
        reason = exc.strerror or _first_line(exc)
        raise refuse(kind, reason=reason, error=reason) from None
    kind = file_kind(info.st_mode)
    if kind is not None:  # refused by its type, never opened (a FIFO would block)
        raise refuse("not_file", kind=kind)
    if check_size is not None:
        check_size(int(info.st_size))
    raw = read_bytes(path, what=refuse.where, max_bytes=int(info.st_size), error=error,
                     allowed="a CSV file")  # fmt: skip
    if b"\x00" in raw:
        raise refuse("binary")
    try:
        return raw.decode("utf-8-sig")  # a leading byte-order mark is dropped
    except UnicodeDecodeError as exc:
        raise refuse(
            "not_utf8", byte=raw[exc.start], offset=exc.start, error=_first_line(exc)
        ) from None


@dataclass(frozen=True)
class Rows:
    """The cells of a CSV file as text, from :func:`read_rows`.

    Attributes
    ----------
    header : tuple of str
        The header names (stripped; lower case if asked).
    rows : list of list of str
        Each data row's cells, as written (quotes resolved).
    lines : numpy.ndarray
        The line of the file (from 1) on which each data row starts.
    header_line : str
        The header line as written, stripped.
    """

    header: tuple[str, ...]
    rows: list[list[str]]
    lines: np.ndarray
    header_line: str


def read_rows(
    path: str | os.PathLike[str],
    *,
    where: str | None = None,
    comment: str | None = "#",
    lower: bool = False,
    check_size: Callable[[int], None] | None = None,
    messages: Mapping[str, str] | None = None,
    error: type[ScanvibError] = ConfigError,
) -> Rows:
    """The header and the cells (as text) of a CSV file; blank and comment lines skipped.

    For tables whose cells are not all numbers (a sample table of settings);
    :func:`read_table` builds on it. The parameters are those of
    :func:`read_table`.

    Raises
    ------
    error
        Every refusal of :func:`read_text`, ``bad_csv`` and ``empty``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from scanvib.io.tables import read_rows
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = Path(folder) / "designs.csv"
    ...     _ = path.write_text("controller.kind,controller.beta\\npaper,10\\n\\npassive,20\\n")
    ...     table = read_rows(path)
    >>> table.header, table.rows, table.lines.tolist()
    (('controller.kind', 'controller.beta'), [['paper', '10'], ['passive', '20']], [2, 4])
    """
    refuse = _Refusal(where or f"file {str(Path(path))!r}", messages, error)
    text = read_text(path, where=refuse.where, check_size=check_size, messages=messages,
                     error=error)  # fmt: skip
    kept = [
        (n, line)
        for n, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not (comment and line.lstrip().startswith(comment))
    ]
    del text
    reader = csv.reader(line for _, line in kept)
    rows: list[list[str]] = []
    ends: list[int] = []
    try:
        for row in reader:
            rows.append(row)
            ends.append(reader.line_num)
    except csv.Error as exc:
        raise refuse("bad_csv", reason=exc) from None
    if not rows:
        raise refuse("empty")
    starts = [kept[0][0]] + [kept[k][0] for k in ends[:-1]]  # first line of each row
    header = tuple(h.strip().lower() if lower else h.strip() for h in rows[0])
    return Rows(header, rows[1:], np.asarray(starts[1:], dtype=np.int64), kept[0][1].strip())


def read_table(
    path: str | os.PathLike[str],
    required: Sequence[str],
    *,
    optional: Sequence[str] = (),
    rename: Mapping[str, str] | None = None,
    where: str | None = None,
    min_rows: int = 1,
    limits: Mapping[str, float] | None = None,
    units: Mapping[str, str] | None = None,
    comment: str | None = "#",
    lower: bool = False,
    ragged: bool = False,
    hint: str = "",
    check_size: Callable[[int], None] | None = None,
    messages: Mapping[str, str] | None = None,
    error: type[ScanvibError] = ConfigError,
) -> Table:
    """Read the named float columns of a CSV file with a header row.

    Parameters
    ----------
    path : str or os.PathLike
        The file (UTF-8, an optional byte-order mark, any line endings).
    required, optional : sequence of str
        Column names that must be present / are read when present.
    rename : mapping, optional
        Column name → its header name in the file, where they differ.
    where : str, optional
        How messages name the file (default: ``file 'PATH'``).
    min_rows : int
        Fewest data rows accepted.
    limits, units : mapping, optional
        Largest |value| of each column (by column name; ``"*"`` for the
        others) and the unit shown with it.
    comment : str or None
        Lines starting with it (after blanks) are skipped, like blank lines.
    lower : bool
        Compare header names in lower case (and report them so).
    ragged : bool
        Rows may be shorter or longer than the header; an absent or empty
        wanted cell is then refused as ``blank``. Without it every row must
        have the header's number of fields.
    hint : str
        Appended to ``no_column`` for a column that ``rename`` does not map;
        ``{name}`` is the column's name.
    check_size, messages, error
        See :func:`read_text`.

    Returns
    -------
    Table
        The columns (float64), the header and the line of each row.

    Raises
    ------
    error
        With one line naming the file (and the row and column of a bad cell):
        see :data:`MESSAGES` for every refusal.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from scanvib.errors import ConfigError
    >>> from scanvib.io.tables import read_table
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = Path(folder) / "log.csv"
    ...     _ = path.write_text("# rig 3\\ntime,u\\n0,1\\n0.1,inf\\n")
    ...     try:
    ...         read_table(path, ("t", "u"), rename={"t": "time"}, where="log")
    ...     except ConfigError as exc:
    ...         print(exc)
    log: row 2 has a non-finite value in column 'u' (NaN or infinity); remove or repair the row
    """
    refuse = _Refusal(where or f"file {str(Path(path))!r}", messages, error)
    cells = read_rows(path, where=refuse.where, comment=comment, lower=lower,
                      check_size=check_size, messages=messages, error=error)  # fmt: skip
    header, rows, lines = list(cells.header), cells.rows, cells.lines
    rename = rename or {}
    wanted = {col: rename.get(col, col) for col in (*required, *optional)}
    if lower:
        wanted = {col: name.lower() for col, name in wanted.items()}
    missing = [wanted[c] for c in required if wanted[c] not in header]
    if missing:
        first = next(c for c in required if wanted[c] not in header)
        raise refuse(
            "no_column", wanted=missing[0], missing=" or ".join(missing), width=len(header),
            hint=hint.format(name=first) if first not in rename else "",
        )  # fmt: skip
    readers: dict[str, str] = {}
    for col, name in wanted.items():
        if name not in header:
            continue
        positions = [k + 1 for k, h in enumerate(header) if h == name]
        if len(positions) > 1:
            raise refuse("duplicate", column=name, first=positions[0], second=positions[1])
        if name in readers:
            raise refuse("same_column", name=readers[name], other=col, column=name)
        readers[name] = col
    index = {col: header.index(name) for col, name in wanted.items() if name in header}
    limits = limits or {}
    bounds = [limits.get(col, limits.get("*", math.inf)) for col in index]
    data = np.empty((len(rows), len(index)))
    width = len(header)
    for i, row in enumerate(rows):
        if not ragged and len(row) != width:
            raise refuse("fields", count=len(row), width=width, row=i + 1, line=int(lines[i]))
        for j, (col, k) in enumerate(index.items()):
            cell = row[k] if k < len(row) else ""
            value = parse_number(cell)
            if value is None or not math.isfinite(value) or abs(value) > bounds[j]:
                at = {"row": i + 1, "line": int(lines[i]), "column": header[k], "name": col,
                      "position": k + 1}  # fmt: skip
                if not cell.strip(_BLANKS):
                    raise refuse("blank", **at)
                if value is None:
                    raise refuse("not_number", **at)
                if not math.isfinite(value):
                    raise refuse("not_finite", **at)
                unit = (units or {}).get(col, "")
                raise refuse("out_of_range", value=value, text=cell.strip(_BLANKS),
                             limit=bounds[j], unit=unit, **at)  # fmt: skip
            data[i, j] = value
    if data.shape[0] < min_rows:
        raise refuse("few_rows", rows=data.shape[0], min_rows=min_rows)
    return Table(cells.header, {col: data[:, j] for j, col in enumerate(index)}, lines)
