"""Sweep definitions: grids and sample tables over the ``--set`` keys.

A sweep is a base configuration plus the varied keys (``section.key``, as in
``--set``) and their values, either

* a Cartesian grid of axes, each ``key=start:stop:count`` (``count`` evenly
  spaced values, ends included, like :func:`numpy.linspace`) or
  ``key=v1,v2,...``; the last axis varies fastest, as in
  :func:`itertools.product`; or
* a sample table: a CSV file whose header names the keys, one run per row.

Every run's configuration is validated by the parameter dataclasses before
anything runs, including cross-field and cross-section rules
(``simulation.dt <= duration``, rig features that need a sampled controller),
so a sweep never fails half-way on bad input.

A :class:`Sweep` is a :class:`~scanvib.config.runs.RunTable` (its
:attr:`Sweep.table`: a product of the axes, or the sample columns) plus what a
sweep adds: the cost checks, the check that every swept key takes effect, and
the definition stored in its manifest.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.config.params import MATCHED, Config
from scanvib.config.runs import RunTable, normalize
from scanvib.config.sources import parse_value, split_key
from scanvib.errors import ConfigError
from scanvib.gateway.reading import decode_text, file_kind, read_bytes
from scanvib.io.tables import parse_number
from scanvib.sim.budget import check_cost, check_run, format_bytes, memory_limit, run_cost
from scanvib.version import __version__

__all__ = [
    "BYTES_PER_CONFIG",
    "BYTES_PER_VALUE",
    "COST_SAMPLES",
    "EFFECT_SAMPLES",
    "REFUSAL_SAMPLES",
    "SAMPLES_MEMORY_FACTOR",
    "SAMPLES_SECONDS_PER_BYTE",
    "SECONDS_PER_CONFIG",
    "SECONDS_PER_VALUE",
    "Axis",
    "Sweep",
    "canonical",
    "check_axes",
    "check_sweep_cost",
    "read_samples",
]


@dataclass(frozen=True)
class Axis:
    """One grid axis of a sweep, parsed but not yet built (its values are made on demand).

    Make one with :meth:`linspace` or :meth:`listing`; the command line's
    ``--grid`` text is parsed into axes by :func:`scanvib.cli.parsing.parse_grid`.

    Attributes
    ----------
    key : str
        The ``section.key`` it varies.
    count : int
        Number of values, >= 1.
    span : tuple of float, optional
        (start, stop) of an evenly spaced range (``count`` values, ends
        included, as :func:`numpy.linspace`), finite with stop >= start.
    listed : tuple, optional
        The raw values of a listed axis (validated by :meth:`values`).

    Raises
    ------
    ConfigError
        For an unknown key, or a count, span or list out of range (the
        message names ``sweep.grid`` and the key).

    Examples
    --------
    >>> Axis.linspace("controller.beta", 10.0, 30.0, 3).values()
    (10.0, 20.0, 30.0)
    >>> Axis.listing("controller.kind", ["paper", "passive"]).count
    2
    """

    key: str
    count: int
    span: tuple[float, float] | None = None
    listed: tuple[Any, ...] | None = None

    def __post_init__(self) -> None:
        split_key(self.key)
        where = f"sweep.grid {self.key}"
        if (self.span is None) == (self.listed is None):
            raise ConfigError(f"{where} needs a span or a list of values, not both or neither")
        if self.listed is not None and (not self.listed or self.count != len(self.listed)):
            raise ConfigError(
                f"{where} lists {len(self.listed)} values with count = {self.count}; "
                "allowed: >= 1 value, count = their number"
            )
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 1:
            raise ConfigError(f"{where} count = {self.count!r} is out of range; allowed: >= 1")
        if self.span is not None:
            start, stop = self.span
            if not (math.isfinite(start) and math.isfinite(stop)):
                raise ConfigError(
                    f"{where} span = ({start!r}, {stop!r}) is out of range; allowed: finite ends"
                )
            if stop < start:
                raise ConfigError(
                    f"{where} stop = {stop:g} is out of range; allowed: >= start = {start:g}"
                )

    @classmethod
    def linspace(cls, key: str, start: float, stop: float, count: int) -> Axis:
        """``count`` evenly spaced values from ``start`` to ``stop``, ends included."""
        return cls(key, count, span=(float(start), float(stop)))

    @classmethod
    def listing(cls, key: str, values: Sequence[Any]) -> Axis:
        """The values ``values``, in this order (validated against the key's field)."""
        values = tuple(values)
        return cls(key, len(values), listed=values)

    @property
    def label(self) -> str:
        """How messages name the axis: ``sweep.grid KEY (COUNT values)``."""
        return f"sweep.grid {self.key} ({self.count} values)"

    def raw(self, i: int) -> Any:
        """The ``i``-th raw value (as :func:`numpy.linspace` computes it), unvalidated."""
        if self.listed is not None:
            return self.listed[i]
        assert self.span is not None
        start, stop = self.span
        if i == self.count - 1:
            return float(stop)
        return float(start + i * ((stop - start) / (self.count - 1))) if i else float(start)

    def values(self) -> tuple[Any, ...]:
        """Every value, validated against the key's field."""
        if self.listed is not None:
            raw: list[Any] = list(self.listed)
        else:
            assert self.span is not None
            raw = [float(v) for v in np.linspace(self.span[0], self.span[1], self.count)]
        return tuple(normalize(self.key, v) for v in raw)


def check_axes(axes: Sequence[Axis]) -> None:
    """Refuse axes whose values alone would not fit (before any is built).

    About :data:`BYTES_PER_VALUE` bytes and :data:`SECONDS_PER_VALUE` s a value;
    the message names the axis by its :attr:`Axis.label`.
    """
    for axis in axes:
        check_cost(
            axis.label,
            nbytes=axis.count * BYTES_PER_VALUE,
            seconds=axis.count * SECONDS_PER_VALUE,
            allowed=f"a count <= {int(memory_limit() / BYTES_PER_VALUE)}",
        )


#: Largest samples file read, in bytes of memory per byte of file (parsed rows,
#: cells as Python strings, the validated columns).
SAMPLES_MEMORY_FACTOR = 40.0
#: Parse and validation time of a samples file, s per byte.
SAMPLES_SECONDS_PER_BYTE = 2e-6
#: Memory (bytes) and time (s) of one grid value: a Python float, its
#: validation, its place in the manifest.
BYTES_PER_VALUE, SECONDS_PER_VALUE = 120.0, 1e-5
#: Per-run Python cost of a sweep beside the simulation: building and checking
#: its configuration (twice: before the run and in its chunk), s and bytes
#: while its chunk is held.
SECONDS_PER_CONFIG, BYTES_PER_CONFIG = 4e-5, 2500.0
#: Configurations drawn to estimate a sweep's cost.
COST_SAMPLES = 256


def _read_bounded(path: Path) -> str:
    """The text of a samples file, after checking that it is a regular file and its size.

    The file is refused by its type before it is opened (a FIFO would block) and by
    its size (:func:`scanvib.sim.budget.check_cost`) before it is read; the read is
    the one way in's (:func:`scanvib.gateway.reading.read_bytes`).
    """
    what = f"samples file {str(path)!r}"
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise ConfigError(f"{what} does not exist") from None
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ConfigError(f"{what} cannot be read: {reason}") from None
    kind = file_kind(info.st_mode)
    if kind is not None:
        raise ConfigError(f"{what} is not a regular file ({kind}); allowed: a CSV file")
    size = int(info.st_size)
    limit = memory_limit() / SAMPLES_MEMORY_FACTOR
    check_cost(
        f"{what} ({format_bytes(size)})",
        nbytes=size * SAMPLES_MEMORY_FACTOR,
        seconds=size * SAMPLES_SECONDS_PER_BYTE,
        allowed=f"a samples file of at most {format_bytes(limit)}",
    )
    raw = read_bytes(path, what=what, max_bytes=size, allowed="a CSV file")
    return decode_text(raw, what=what)  # a BOM, as spreadsheets write it, is accepted


def read_samples(path: str | Path) -> dict[str, list[Any]]:
    """Read a sample table (CSV, header = keys) into validated columns.

    The file's size is checked (:func:`scanvib.sim.budget.check_cost`) before it is read.
    """
    path = Path(path)
    text = _read_bounded(path)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise ConfigError(f"samples file {str(path)!r} is not valid CSV: {exc}") from None
    rows = [r for r in rows if any(cell.strip() for cell in r)]
    if len(rows) < 2:
        raise ConfigError(f"samples file {str(path)!r} needs a header of keys and >= 1 row")
    keys = [k.strip() for k in rows[0]]
    if len(set(keys)) != len(keys):
        raise ConfigError(f"samples file {str(path)!r} repeats a key in its header")
    for key in keys:
        split_key(key)
    columns: dict[str, list[Any]] = {k: [] for k in keys}
    cache: dict[tuple[str, str], Any] = {}
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(keys):
            raise ConfigError(
                f"samples file {str(path)!r} line {line} has {len(row)} fields, "
                f"the header has {len(keys)}"
            )
        for key, cell in zip(keys, row, strict=True):
            text = cell.strip()
            if (key, text) not in cache:
                value = parse_value(text)
                number = isinstance(value, int | float) and not isinstance(value, bool)
                if number and parse_number(text) is None:  # TOML's 1_000, 0x10: not in a CSV
                    raise ConfigError(
                        f"samples file {str(path)!r} line {line}, column {key!r} is not a "
                        "plain decimal number; allowed: digits, a point and an exponent"
                    )
                cache[(key, text)] = normalize(key, value)
            columns[key].append(cache[(key, text)])
    return columns


def check_sweep_cost(
    base: Config,
    n_runs: int,
    draw: Callable[[np.random.Generator], dict[str, Any]],
    what: str,
    corners: Sequence[dict[str, Any]] = (),
) -> None:
    """Refuse a sweep of ``n_runs`` runs whose estimated cost is over the limits.

    The time is the mean cost (:func:`scanvib.sim.budget.run_cost`) of up to
    :data:`COST_SAMPLES` runs drawn uniformly from the sweep (all of them when
    there are fewer; seeded, so the answer does not change from call to call)
    times ``n_runs``, plus the per-run Python cost; each drawn run (and each
    of ``corners``) must also pass :func:`scanvib.sim.budget.check_run` alone.

    Parameters
    ----------
    base : Config
        The values that do not vary.
    n_runs : int
        Number of runs.
    draw : callable
        ``draw(rng)`` → one run's varied values (``key → raw value``).
    what : str
        What multiplies the runs, for the message (e.g. ``"the sweep grid of 1e9 runs"``).
    corners : sequence of dict
        Runs that must each fit alone besides the drawn ones (a grid's corners,
        where a run's cost is largest: it grows or falls along each axis).
    """
    rng = np.random.default_rng(0)
    samples = [draw(rng) for _ in range(min(COST_SAMPLES, n_runs))]
    if not samples:
        return
    keys = list(samples[0])
    columns = {k: [s[k] for s in samples] for k in keys}
    configs = RunTable(base, columns).configs() if keys else [base] * len(samples)
    costs = [run_cost(c, trajectory=False) for c in configs]  # a sweep keeps only metrics
    extremes = list(configs)
    if corners:
        extremes += RunTable(base, {k: [c[k] for c in corners] for k in corners[0]}).configs()
    for config in extremes:
        check_run(config, trajectory=False)  # each run alone, named by its field
    seconds = n_runs * (sum(c[1] for c in costs) / len(costs) + SECONDS_PER_CONFIG)
    check_cost(
        what,
        nbytes=max(c[0] for c in costs),
        seconds=seconds,
        allowed="fewer runs or shorter ones",
    )


def _jsonable(value: Any) -> Any:
    return MATCHED if value is None else value


def canonical(obj: Any) -> Any:
    """A JSON round-trip-stable copy: non-finite floats become strings ('inf')."""
    if isinstance(obj, dict):
        return {str(k): canonical(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [canonical(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    return obj


#: Runs drawn by :meth:`Sweep.check_effect`.
EFFECT_SAMPLES = 256
#: Of those, the runs checked until one is allowed (a sweep of only refused runs is refused).
REFUSAL_SAMPLES = 32


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: base configuration, varied keys and their values.

    Attributes
    ----------
    base : Config
        Values of the keys that do not vary.
    keys : tuple of str
        The varied ``section.key`` names, in output column order.
    axes : tuple of tuple, optional
        Grid values of each key (Cartesian product, last key fastest).
    samples : dict, optional
        Sample table: key → one value per run.
    table : RunTable
        The runs: the product of ``axes`` or the ``samples`` columns.
    """

    base: Config
    keys: tuple[str, ...]
    axes: tuple[tuple[Any, ...], ...] | None = None
    samples: dict[str, list[Any]] | None = None
    table: RunTable = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.axes is not None:
            table = RunTable.product(self.base, dict(zip(self.keys, self.axes, strict=True)))
        else:
            assert self.samples is not None
            table = RunTable(self.base, {k: self.samples[k] for k in self.keys})
        object.__setattr__(self, "table", table)

    @classmethod
    def from_grid(cls, base: Config, axes: Sequence[Axis]) -> Sweep:
        """A grid sweep over ``axes`` (Cartesian product, last fastest; a key once).

        The grid's size and cost are checked from the axis lengths before any
        axis is built (:func:`check_axes`, :func:`check_sweep_cost`).

        Raises
        ------
        ConfigError
            If a key has more than one axis (``sweep.grid key KEY is given more
            than once``), or for a value its field refuses.
        ParameterError
            If the grid is too large (its axes' values, or its runs).
        """
        lazy = list(axes)
        keys = [a.key for a in lazy]
        for key in keys:
            if keys.count(key) > 1:
                raise ConfigError(f"sweep.grid key {key} is given more than once")
        n = math.prod(a.count for a in lazy)
        check_axes(lazy)
        sizes = " × ".join(f"{a.key}: {a.count}" for a in lazy)

        def draw(rng: np.random.Generator) -> dict[str, Any]:
            return {a.key: a.raw(int(rng.integers(a.count))) for a in lazy}

        ends = [(0, a.count - 1) if a.count > 1 else (0,) for a in lazy]
        picks = list(itertools.islice(itertools.product(*ends), 64))
        corners = [{a.key: a.raw(i) for a, i in zip(lazy, pick, strict=True)} for pick in picks]
        check_sweep_cost(base, n, draw, f"the sweep grid of {n} runs ({sizes})", corners)
        sweep = cls(base, tuple(keys), axes=tuple(a.values() for a in lazy))
        sweep.check_combinations()
        sweep.check_effect()
        return sweep

    @classmethod
    def from_samples(cls, base: Config, path: str | Path) -> Sweep:
        """A sample-table sweep from a CSV file (its size checked before it is read)."""
        columns = read_samples(path)
        n = len(next(iter(columns.values())))

        def draw(rng: np.random.Generator) -> dict[str, Any]:
            i = int(rng.integers(n))
            return {k: v[i] for k, v in columns.items()}

        check_sweep_cost(base, n, draw, f"the samples file {str(path)!r} of {n} runs")
        sweep = cls(base, tuple(columns), samples=columns)
        sweep.check_combinations()
        sweep.check_effect()
        return sweep

    def __len__(self) -> int:
        return len(self.table)

    def columns(self, start: int, stop: int) -> dict[str, list[Any]]:
        """The varied values of runs ``start`` to ``stop`` (exclusive), by key."""
        return self.table.rows(start, stop)

    def check_effect(self, n: int = EFFECT_SAMPLES) -> None:
        """Refuse a swept key that takes effect in none of the runs.

        The runs looked at are the first, the last and ``n`` seeded draws
        (:func:`scanvib.config.effect.check_settings` with ``runs``): a key counts if
        it takes effect in any of them, e.g. a sensor bias swept together
        with ``sensors.enabled``.
        """
        from scanvib.config.effect import check_settings

        if not self.keys:
            return
        rng = np.random.default_rng(1)
        picks = {0, len(self) - 1, *rng.integers(len(self), size=min(n, len(self))).tolist()}
        configs = [c for i in sorted(picks) for c in self.table.configs(i, i + 1)]
        check_settings(configs[0], self.keys, runs=configs[1:])
        self._check_some_run_allowed(configs[:REFUSAL_SAMPLES])

    @staticmethod
    def _check_some_run_allowed(configs: Sequence[Config]) -> None:
        """Refuse a sweep whose runs are all refused (e.g. a base sample rate below the rule).

        A sweep where only some runs are refused runs, and flags those rows.
        """
        from scanvib.errors import RunRefusedError
        from scanvib.sim.preflight import preflight

        first = None
        for config in configs:
            problem = preflight(config)
            if not isinstance(problem, RunRefusedError):
                return
            first = first or problem
        if first is not None:
            raise first

    def check_combinations(self, chunk: int = 20_000) -> None:
        """Validate every run's configuration (cross-field and cross-section rules).

        About 10 µs a run; nothing is kept.
        """
        for lo in range(0, len(self), chunk):
            self.table.configs(lo, min(lo + chunk, len(self)))

    def definition(self) -> dict[str, Any]:
        """What identifies the sweep's results (stored in its manifest)."""
        out: dict[str, Any] = {
            "scanvib_version": __version__,
            "base": self.base.to_dict(),
            "keys": list(self.keys),
            "n_runs": len(self),
        }
        if self.axes is not None:
            out["grid"] = [[_jsonable(v) for v in axis] for axis in self.axes]
        else:
            assert self.samples is not None
            text = json.dumps([[_jsonable(v) for v in self.samples[k]] for k in self.keys])
            out["samples_sha256"] = hashlib.sha256(text.encode()).hexdigest()
        return json.loads(json.dumps(canonical(out)))

    def kinds(self) -> dict[str, str]:
        """Value type of each key's column: ``float``, ``int``, ``bool`` or ``str``."""
        out = {}
        for i, key in enumerate(self.keys):
            values = self.axes[i] if self.axes is not None else self.samples[key]  # type: ignore[index]
            types = {type(v) for v in values}
            if types == {bool}:
                out[key] = "bool"
            elif types == {int}:
                out[key] = "int"
            elif types <= {float, int}:
                out[key] = "float"
            else:
                out[key] = "str"
        return out
