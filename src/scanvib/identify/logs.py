"""Rig logs: the CSV format that ``identify`` and ``replay`` read and ``simulate --log`` writes.

Format
------
A CSV file with a header row. Required columns (SI units):

========== ====== ==========================================================
column     unit   meaning
========== ====== ==========================================================
t          s      sample time, strictly increasing
u          input  motor input applied from this sample to the next
drive_vel  m/s    drive velocity ẋ_t (encoder)
drive_acc  m/s²   drive accelerometer reading (raw: offset not removed)
head_acc   m/s²   head accelerometer reading (raw)
========== ====== ==========================================================

``drive_pos`` (m) and any other columns are optional and ignored by the
identification; other header names are mapped with ``--columns
name=csvname`` (e.g. ``head_acc=accel_x``). The relative acceleration is
``rel_acc = head_acc - drive_acc``, as on the rig. Lines starting with
``#`` before the header are comments.

Each row holds the readings taken at time t *before* u of that row is
applied (the convention of the sampled simulator); ``identify`` detects a
different alignment of u by up to three samples.

A UTF-8 byte-order mark at the start (as spreadsheet programs write it) is
accepted.

Refused with a one-line :class:`LogError` (a :class:`~scanvib.errors.ConfigError`):
an unreadable, empty, binary or non-UTF-8 file, one that is not a regular
file, a file too big to read on this machine (its size is checked with
:func:`scanvib.sim.budget.check_cost` before it is read), a missing column, a column
whose name the header holds twice (two ``head_acc``, two ``t``: which one is
meant?), two names mapped to one column (``--columns head_acc=drive_acc``), a
row with the wrong number of fields, a cell that is not a plain decimal number
(``1_000``, ``0x10``, Unicode digits: :func:`scanvib.io.tables.parse_number`),
a non-finite (NaN, inf) value, a value outside the physical range of its column
(:data:`VALUE_LIMITS`), time that does not increase, a gap of more than
:data:`MAX_GAP` median steps, and too few rows. No refusal quotes the file's
content: a cell is named by its row and column.

Physical ranges (:data:`VALUE_LIMITS`, |value| at most): t 1e7 s (116 days),
u 1e6 input units, drive_vel 100 m/s, drive_acc and head_acc 1e5 m/s²
(about 10 000 g), drive_pos 1e3 m; any other column 1e9. They are far beyond
any rig of this kind and keep every later sum of squares finite; a reading
outside them is a broken export, not a measurement. Non-uniform sampling is
resampled onto a uniform grid at the median step (linear interpolation, u
held) with a :class:`LogWarning` that says by how much the steps varied.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanvib.errors import ConfigError
from scanvib.io.files import write_csv
from scanvib.io.tables import read_table
from scanvib.sim.budget import check_cost, format_bytes, memory_limit, time_limit

__all__ = [
    "BYTES_PER_FILE_BYTE",
    "DEFAULT_LIMIT",
    "LOG_COLUMNS",
    "LOG_MESSAGES",
    "MAX_GAP",
    "MAX_RATE",
    "MIN_RATE",
    "MIN_ROWS",
    "OPTIONAL_COLUMNS",
    "SECONDS_PER_FILE_BYTE",
    "UNIFORM_TOL",
    "UNITS",
    "VALUE_LIMITS",
    "Log",
    "LogError",
    "LogWarning",
    "check_rate",
    "check_values",
    "log_from_samples",
    "parse_columns",
    "read_columns",
    "read_input",
    "read_log",
    "size_check",
    "uniform",
    "write_log",
]

#: Required columns, in file order.
LOG_COLUMNS = ("t", "u", "drive_vel", "drive_acc", "head_acc")
#: Optional columns that are read when present.
OPTIONAL_COLUMNS = ("drive_pos",)
#: Fewest rows a log may have.
MIN_ROWS = 100
#: Largest step, in median steps, that resampling may bridge.
MAX_GAP = 10.0
#: Relative step variation below which a log counts as uniform (float rounding).
UNIFORM_TOL = 1e-6
#: Largest |value| of each column (SI units; the module docstring explains them).
VALUE_LIMITS = {"t": 1e7, "u": 1e6, "drive_vel": 100.0, "drive_acc": 1e5, "head_acc": 1e5,
                "drive_pos": 1e3}  # fmt: skip
#: Largest |value| of a column without a limit of its own.
DEFAULT_LIMIT = 1e9
#: Units of the columns, for messages.
UNITS = {"t": "s", "u": "input units", "drive_vel": "m/s", "drive_acc": "m/s²",
         "head_acc": "m/s²", "drive_pos": "m"}  # fmt: skip
#: Highest sample rate of a log or test plan, Hz. The head modes of these rigs lie below
#: 100 Hz (k_s/m_s up to 4e5 1/s²) and their accelerometers' bandwidths below 10 kHz, so a
#: faster time base only multiplies the work (and a 1 GHz one is a unit error: ns for s).
MAX_RATE = 1e5
#: Lowest sample rate of a log or test plan, Hz (a 0.5 Hz mode needs rate/4 above it).
MIN_RATE = 10.0
#: Peak memory of reading a CSV, per byte of file (text, lines, fields, floats; pessimistic).
BYTES_PER_FILE_BYTE = 16.0
#: Compute time of reading a CSV, per byte of file, s (about 3x the measured rate).
SECONDS_PER_FILE_BYTE = 3e-7


#: The wording of the log's own refusals (the others: :data:`scanvib.io.tables.MESSAGES`).
LOG_MESSAGES = {
    "same_column": (
        "{where}: {name} and {other} would both be read from the column {column!r}; "
        "allowed: a column of its own for each"
    ),
}


class LogError(ConfigError):
    """A log file is unusable (one line; CLI exit status 2)."""


class LogWarning(UserWarning):
    """A log was usable only after a repair (e.g. resampling)."""


@dataclass(frozen=True)
class Log:
    """A uniformly sampled rig log.

    Attributes
    ----------
    t, u, drive_vel, drive_acc, head_acc : numpy.ndarray
        The columns of :data:`LOG_COLUMNS` (SI units).
    drive_pos : numpy.ndarray or None
        Optional drive position, m.
    source : str
        Where the log came from (file name).
    jitter : float
        Largest relative deviation of a step from the median step before
        resampling (0 for a uniform log).
    """

    t: np.ndarray
    u: np.ndarray
    drive_vel: np.ndarray
    drive_acc: np.ndarray
    head_acc: np.ndarray
    drive_pos: np.ndarray | None = None
    source: str = "<memory>"
    jitter: float = 0.0

    @property
    def rel_acc(self) -> np.ndarray:
        """Relative acceleration x̃̈_s = head_acc - drive_acc, m/s²."""
        return self.head_acc - self.drive_acc

    @property
    def period(self) -> float:
        """Sample period h, s."""
        return float((self.t[-1] - self.t[0]) / (self.t.size - 1))

    @property
    def rate(self) -> float:
        """Sample rate 1/h, Hz."""
        return 1.0 / self.period

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    def table(self) -> tuple[tuple[str, ...], np.ndarray]:
        """(columns, data) of the log as a table, ``drive_pos`` last if present."""
        cols = list(LOG_COLUMNS)
        data = [self.t, self.u, self.drive_vel, self.drive_acc, self.head_acc]
        if self.drive_pos is not None:
            cols.append("drive_pos")
            data.append(self.drive_pos)
        return tuple(cols), np.column_stack(data)


def parse_columns(items: Sequence[str] | None) -> dict[str, str]:
    """``["head_acc=accel_x", ...]`` → ``{"head_acc": "accel_x", ...}`` (checked).

    Two names read from one CSV column (``head_acc=drive_acc``: the relative
    acceleration would be 0) are refused, naming both.

    Examples
    --------
    >>> parse_columns(["head_acc=accel_x"])
    {'head_acc': 'accel_x'}
    >>> try:
    ...     parse_columns(["head_acc=drive_acc"])
    ... except LogError as exc:
    ...     print(exc)
    --columns reads drive_acc and head_acc from one CSV column 'drive_acc'; allowed: one each
    """
    names = (*LOG_COLUMNS, *OPTIONAL_COLUMNS)
    out: dict[str, str] = {}
    for item in items or []:
        name, sep, header = (part.strip() for part in item.partition("="))
        if not sep or name not in names or not header:
            raise LogError(
                f"--columns {item!r} is invalid; "
                f"allowed: NAME=CSVNAME with NAME in {', '.join(names)}"
            )
        out[name] = header
    reader: dict[str, str] = {}
    for name in names:
        header = out.get(name, name)
        if header in reader:
            raise LogError(
                f"--columns reads {reader[header]} and {name} from one CSV column {header!r}; "
                "allowed: one each"
            )
        reader[header] = name
    return out


def size_check(name: str, what: str = "log") -> Callable[[int], None]:
    """The check of a file's size before it is read (for :func:`scanvib.io.tables.read_table`).

    The returned callable takes the size in bytes and raises
    :class:`~scanvib.errors.ParameterError` if reading the file would take
    more memory or time than :func:`scanvib.sim.budget.check_cost` allows
    (:data:`BYTES_PER_FILE_BYTE`, :data:`SECONDS_PER_FILE_BYTE`).

    Examples
    --------
    >>> from scanvib.identify.logs import size_check
    >>> size_check("rig.csv")(1_000_000)  # 1 MB: affordable
    """

    def check(size: int) -> None:
        largest = min(memory_limit() / BYTES_PER_FILE_BYTE, time_limit() / SECONDS_PER_FILE_BYTE)
        check_cost(
            f"{what} {name!r} ({format_bytes(size)})",
            nbytes=size * BYTES_PER_FILE_BYTE,
            seconds=size * SECONDS_PER_FILE_BYTE,
            allowed=f"a file of at most {format_bytes(largest)} on this machine; split the log",
        )

    return check


def read_columns(
    path: str | Path,
    required: Sequence[str],
    optional: Sequence[str] = (),
    columns: dict[str, str] | None = None,
    min_rows: int = MIN_ROWS,
) -> dict[str, np.ndarray]:
    """Read the named columns of a log-like CSV file, with every refusal of the module docstring.

    The reading is :func:`scanvib.io.tables.read_table`'s; returns name → values.
    Time is checked to increase strictly (column ``t``), every value to lie in
    its column's range (:data:`VALUE_LIMITS`).
    """
    path = Path(path)
    name = str(path)
    table = read_table(
        path, required, optional=optional, rename=columns, where=f"log {name!r}",
        min_rows=min_rows, limits={**VALUE_LIMITS, "*": DEFAULT_LIMIT}, units=UNITS,
        hint="; map one with --columns {name}=NAME", check_size=size_check(name),
        messages=LOG_MESSAGES, error=LogError,
    )  # fmt: skip
    out = dict(table.columns)
    step = np.diff(out["t"])
    bad = np.flatnonzero(step <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise LogError(
            f"log {name!r}: time does not increase at row {i + 1} "
            f"(t = {out['t'][i]:.9g} s after {out['t'][i - 1]:.9g} s)"
        )
    return out


def uniform(
    values: dict[str, np.ndarray], held: Sequence[str], name: str,
    warn: Callable[[str], None] | None = None,
) -> tuple[dict[str, np.ndarray], float]:  # fmt: skip
    """Resample non-uniform columns onto a uniform grid at the median step.

    Columns in ``held`` are held (zero-order), the others interpolated
    linearly. Returns the columns and the largest relative step deviation.

    Raises
    ------
    LogError
        For a gap longer than :data:`MAX_GAP` median steps.
    """
    t = values["t"]
    step = np.diff(t)
    h = float(np.median(step))
    jitter = float(np.max(np.abs(step - h)) / h)
    if jitter <= UNIFORM_TOL:
        return values, 0.0
    worst = int(np.argmax(step))
    if step[worst] > MAX_GAP * h:
        raise LogError(
            f"log {name!r} has a gap of {step[worst]:.6g} s at row {worst + 2} "
            f"({step[worst] / h:.1f} median steps, allowed: <= {MAX_GAP:g}); split the log there"
        )
    n = math.floor((t[-1] - t[0]) / h + 1e-9) + 1
    grid = t[0] + h * np.arange(n)
    out = {"t": grid}
    for col, v in values.items():
        if col == "t":
            continue
        if col in held:
            idx = np.clip(np.searchsorted(t, grid + 1e-9 * h, side="right") - 1, 0, t.size - 1)
            out[col] = v[idx]
        else:
            out[col] = np.interp(grid, t, v)
    message = (
        f"log {name!r} is not uniformly sampled (steps vary by up to {100 * jitter:.3g}% of the "
        f"median {h * 1e3:.6g} ms, {int(np.sum(np.abs(step - h) > 0.01 * h))} of {step.size} "
        f"off by > 1%); resampled to {n} uniform samples at {1 / h:.6g} Hz (linear, u held)"
    )
    (warn or (lambda text: warnings.warn(text, LogWarning, stacklevel=3)))(message)
    return out, jitter


def read_log(
    path: str | Path,
    columns: dict[str, str] | None = None,
    *,
    min_rows: int = MIN_ROWS,
    warn: Callable[[str], None] | None = None,
) -> Log:
    """Read and check a rig log (see the module docstring for the format and refusals).

    Parameters
    ----------
    path : str or Path
        The CSV file.
    columns : dict, optional
        Log column → header name in the file (from :func:`parse_columns`).
    min_rows : int
        Fewest rows accepted.
    warn : callable, optional
        Receives the resampling warning text (default: :func:`warnings.warn`
        with :class:`LogWarning`).

    Returns
    -------
    Log
        The columns in SI units, uniformly sampled.

    Raises
    ------
    LogError
        With one line naming the file (and the row and column), for every
        refusal of the module docstring.

    Examples
    --------
    A three-row log at 1 kHz whose head accelerometer is exported as ``accel_x``:

    >>> import tempfile
    >>> from pathlib import Path
    >>> from scanvib.identify.logs import read_log
    >>> rows = ["t,u,drive_vel,drive_acc,accel_x", "0,0,0,0.1,0.2", "0.001,1,0,0.1,0.3",
    ...         "0.002,1,0.0005,0.6,0.1"]
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = Path(folder) / "rig.csv"
    ...     _ = path.write_text("\\n".join(rows) + "\\n")
    ...     log = read_log(path, {"head_acc": "accel_x"}, min_rows=3)
    >>> log.n, round(log.rate), log.rel_acc.round(3).tolist()
    (3, 1000, [0.1, 0.2, -0.5])
    """
    values = read_columns(path, LOG_COLUMNS, OPTIONAL_COLUMNS, columns, min_rows)
    values, jitter = uniform(values, ("u",), str(path), warn)
    return Log(
        t=values["t"], u=values["u"], drive_vel=values["drive_vel"],
        drive_acc=values["drive_acc"], head_acc=values["head_acc"],
        drive_pos=values.get("drive_pos"), source=str(path), jitter=jitter,
    )  # fmt: skip


def check_values(log: Log) -> None:
    """Refuse a log (read or built in memory) with a non-finite or out-of-range value.

    The same ranges as :func:`read_columns` (:data:`VALUE_LIMITS`); rows count from 1.

    Raises
    ------
    LogError
        Naming the column, row and value and the allowed range.
    """
    cols, data = log.table()
    for j, col in enumerate(cols):
        limit = VALUE_LIMITS.get(col, DEFAULT_LIMIT)
        bad = np.flatnonzero(~(np.abs(data[:, j]) <= limit))
        if bad.size:
            i = int(bad[0])
            raise LogError(
                f"log {log.source!r}: row {i + 1}, column {col!r} = {data[i, j]:g} is out of "
                f"range; allowed: |{col}| <= {limit:g} {UNITS.get(col, '')}".rstrip()
            )


def check_rate(rate: float, what: str) -> None:
    """Refuse a sample rate outside :data:`MIN_RATE` .. :data:`MAX_RATE` (``what`` names it)."""
    if not (math.isfinite(rate) and MIN_RATE <= rate <= MAX_RATE):
        raise LogError(
            f"{what} is sampled at {rate:.6g} Hz, out of range; allowed: {MIN_RATE:g} Hz to "
            f"{MAX_RATE:g} Hz (check the unit of the t column: seconds)"
        )


def read_input(
    path: str | Path, warn: Callable[[str], None] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``t,u`` input file (a test plan), with the same checks; u is held."""
    values = read_columns(path, ("t", "u"), min_rows=2)
    values, _ = uniform(values, ("u",), str(path), warn)
    return values["t"], values["u"]


def log_from_samples(samples: np.ndarray, source: str = "<simulation>") -> Log:
    """The log of a sampled run: the controller's raw readings and its output.

    ``samples`` has the columns of :data:`scanvib.sim.hybrid.SAMPLE_COLUMNS`
    (t, drive_vel, drive_acc, head_acc, command, u).
    """
    s = np.asarray(samples, dtype=float)
    return Log(t=s[:, 0], u=s[:, 5], drive_vel=s[:, 1], drive_acc=s[:, 2], head_acc=s[:, 3],
               source=source)  # fmt: skip


def write_log(path: str | Path, log: Log) -> Path:
    """Write a log in the format above, atomically (full precision)."""
    cols, data = log.table()
    return write_csv(path, cols, data)
