"""The sweep's result table: its formats, CSV cells, Arrow tables and progress bar.

:mod:`scanvib.tuning.sweep` writes each chunk with :func:`csv_rows` or
:func:`arrow_table` and shows :func:`sweep_bar`; it re-exports the names
of this module's ``__all__`` but :func:`arrow_schema`, :func:`arrow_table` and
:func:`cell_text`.
"""

from __future__ import annotations

from typing import IO, Any

import numpy as np

from scanvib.config.validation import MATCHED
from scanvib.io.progress import progress_bar
from scanvib.tuning.chunk import FAILURE_COLUMN

__all__ = [
    "BAR_FORMAT",
    "CELL_BYTES",
    "FORMATS",
    "arrow_schema",
    "arrow_table",
    "cell_text",
    "csv_rows",
    "failed",
    "sweep_bar",
]

FORMATS = {".csv": "csv", ".parquet": "parquet"}
#: Estimated bytes of one cell of the result table on disk (a float in
#: shortest round-trip form and its separator).
CELL_BYTES = 24


def failed(chunk: dict[str, Any]) -> int:
    """Number of failed runs in a computed chunk."""
    return sum(1 for text in chunk[FAILURE_COLUMN] if text)


def cell_text(value: Any) -> str:
    """One value as a CSV cell: ``matched`` for None, ``true``/``false``, floats by ``repr``.

    Examples
    --------
    >>> [cell_text(v) for v in (None, True, 0.1, 'a,b')]
    ['matched', 'true', '0.1', '"a,b"']
    """
    if value is None:
        return MATCHED
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    if any(ch in text for ch in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def csv_rows(columns: list[str], chunk: dict[str, Any]) -> str:
    """CSV text (no header) of a computed chunk, floats in shortest round-trip form."""
    lists = [chunk[c].tolist() if isinstance(chunk[c], np.ndarray) else chunk[c] for c in columns]
    return "".join(",".join(cell_text(v) for v in row) + "\n" for row in zip(*lists, strict=True))


def arrow_schema(columns: list[str], kinds: dict[str, str]) -> Any:
    """The :class:`pyarrow.Schema` of a chunk (``kinds``: column → float, int, bool, str or
    text; str and text columns are strings), without metadata."""
    import pyarrow as pa

    types = {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_()}
    return pa.schema([(c, types.get(kinds.get(c, "float"), pa.string())) for c in columns])


def arrow_table(columns: list[str], kinds: dict[str, str], chunk: dict[str, Any]) -> Any:
    """A computed chunk as a :class:`pyarrow.Table` of :func:`arrow_schema` (a str column is
    written as its CSV cells)."""
    import pyarrow as pa

    schema = arrow_schema(columns, kinds)
    arrays = []
    for c, field in zip(columns, schema, strict=True):
        kind = kinds.get(c, "float")
        if kind == "text":
            arrays.append(pa.array([str(v) for v in chunk[c]], type=field.type))
        elif kind == "str":
            arrays.append(pa.array([cell_text(v) for v in chunk[c]], type=field.type))
        else:
            arrays.append(pa.array(chunk[c], type=field.type))
    return pa.Table.from_arrays(arrays, schema=schema)


#: The sweep's bar: done/total runs, rate and time left (tqdm's ``bar_format``).
BAR_FORMAT = (
    "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} runs [{elapsed}<{remaining}, {rate_fmt}]"
)


def sweep_bar(
    total: int, done: int = 0, enabled: bool | None = None, file: IO[str] | None = None
) -> Any:
    """The sweep's progress bar (:func:`scanvib.io.progress.progress_bar`), kept when finished.

    Parameters
    ----------
    total : int
        Runs of the sweep.
    done : int
        Runs already finished (a resumed sweep).
    enabled : bool or None
        ``None``: drawn only if ``file`` is a terminal and ``CI`` is unset.
    file : file, optional
        Where it goes (default: standard error).

    Examples
    --------
    >>> import io
    >>> pipe = io.StringIO()
    >>> with sweep_bar(10, 4, file=pipe) as bar:  # not a terminal: nothing drawn
    ...     bar.update(6)
    >>> pipe.getvalue()
    ''
    """
    return progress_bar(
        total, "sweep", enabled, "run", initial=done, file=file, leave=True, bar_format=BAR_FORMAT
    )
