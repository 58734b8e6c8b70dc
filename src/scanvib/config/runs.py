"""Run tables: a base configuration plus columns of varied ``section.key`` values.

The one "base plus varied keys" abstraction of scanvib: a batch
(:func:`scanvib.sim.batch.simulate_many`), a sweep's grid or sample table
(:class:`scanvib.tuning.grid.Sweep`) and a sweep's chunk are each a
:class:`RunTable`. The columns are given as lists (one value per run) or, for
a Cartesian grid, as axes (:meth:`RunTable.product`), whose columns are
computed on demand, so a grid of a billion runs costs nothing until a range
of its rows is asked for.

The keys are those of ``--set``. Building one configuration per row is the
per-run Python cost of a batch or sweep, so it is done with the validation
split in two: each distinct value is checked once against its field
(:func:`normalize`), and each row's sections and configuration then run only
their cross-field and cross-section rules.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, overload

import numpy as np

from scanvib.config.params import Config, coerce_value, section_fields
from scanvib.config.sources import split_key
from scanvib.errors import ParameterError

__all__ = ["ProductColumn", "RunTable", "normalize"]


@functools.cache
def _field_meta(section: str, name: str) -> dict[str, Any]:
    return section_fields(section)[name]


def normalize(key: str, value: Any) -> Any:
    """``value`` for ``key`` as the configuration stores it (validated alone).

    This is the per-field rule the dataclasses apply on construction
    (:func:`~scanvib.config.validation.coerce_value`).

    Raises
    ------
    ConfigError, ParameterError
        For an unknown key or a value its field does not accept.

    Examples
    --------
    >>> normalize("controller.beta", "160")
    160.0
    >>> normalize("controller.kind", "passive")
    'passive'
    """
    section, name = split_key(key)
    return coerce_value(section, name, _field_meta(section, name), value)


def _with_values(sub: Any, values: dict[str, Any]) -> Any:
    """A section with some fields set to values already normalized by :func:`normalize`.

    Each field's own rule depends only on its value, so it was checked by
    :func:`normalize`; the section's cross-field rules (``_check``) are run
    here, and ``Config`` runs its cross-section rules on construction. That
    is the full validation of the dataclasses at a tenth of the cost.
    """
    new = copy.copy(sub)
    for name, value in values.items():
        object.__setattr__(new, name, value)
    new._check()
    return new


class ProductColumn(Sequence[Any]):
    """One column of a Cartesian product of axes, computed on demand.

    Row ``i`` of the product holds, on axis ``k``, the value at index
    ``(i // stride_k) % len(axis_k)``, where ``stride_k`` is the product of the
    lengths of the axes after ``k``: the last axis varies fastest, as in
    :func:`itertools.product`.

    Parameters
    ----------
    axes : sequence of sequence
        The values of every axis, in order.
    index : int
        Which axis this column shows.

    Examples
    --------
    >>> col = ProductColumn(((1, 2), ("a", "b", "c")), 1)
    >>> len(col), list(col)
    (6, ['a', 'b', 'c', 'a', 'b', 'c'])
    >>> ProductColumn(((1, 2), ("a", "b", "c")), 0)[2:5]
    [1, 2, 2]
    """

    def __init__(self, axes: Sequence[Sequence[Any]], index: int) -> None:
        self.axis = tuple(axes[index])
        self.stride = math.prod(len(a) for a in axes[index + 1 :])
        self.size = math.prod(len(a) for a in axes)

    def __len__(self) -> int:
        return self.size

    @overload
    def __getitem__(self, i: int) -> Any: ...
    @overload
    def __getitem__(self, i: slice) -> list[Any]: ...
    def __getitem__(self, i: int | slice) -> Any:
        if isinstance(i, slice):
            start, stop, step = i.indices(self.size)
            rows = np.arange(start, stop, step, dtype=np.int64)
            picks = (rows // self.stride) % len(self.axis)
            return [self.axis[k] for k in picks.tolist()]
        if i < 0:
            i += self.size
        if not 0 <= i < self.size:
            raise IndexError(f"row {i} of a product of {self.size} runs")
        return self.axis[(i // self.stride) % len(self.axis)]

    def __iter__(self) -> Iterator[Any]:
        return (self[i] for i in range(self.size))


@dataclass(frozen=True)
class RunTable:
    """A base configuration and columns of varied values, one row per run.

    Attributes
    ----------
    base : Config
        Values of every key that does not vary.
    columns : dict
        ``"section.key"`` → sequence of values (all the same length), e.g.
        ``{"controller.beta": [5.0, 10.0], "simulation.dt": [1e-4, 2e-4]}``;
        for a grid, :class:`ProductColumn` objects (:meth:`product`).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> table = RunTable(PRESETS["paper"], {"controller.beta": [5.0, 10.0]})
    >>> len(table), [c.controller.beta for c in table.configs()]
    (2, [5.0, 10.0])
    >>> grid = RunTable.product(PRESETS["paper"], {"controller.alpha": [0, 60],
    ...                                            "controller.beta": [5, 10, 20]})
    >>> len(grid), grid.rows(2, 4)
    (6, {'controller.alpha': [0, 60], 'controller.beta': [20, 5]})
    """

    base: Config
    columns: Mapping[str, Sequence[Any]]
    _split: dict[str, tuple[str, str]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        split = {key: split_key(key) for key in self.columns}
        lengths = {len(v) for v in self.columns.values()}
        if len(lengths) > 1:
            raise ParameterError(f"run table columns differ in length: {sorted(lengths)}")
        object.__setattr__(self, "_split", split)

    @classmethod
    def product(cls, base: Config, axes: Mapping[str, Sequence[Any]]) -> RunTable:
        """The Cartesian product of ``axes`` (key → values; the last key varies fastest).

        No row is built here: each column is a :class:`ProductColumn`.
        """
        values = [tuple(v) for v in axes.values()]
        columns = {key: ProductColumn(values, k) for k, key in enumerate(axes)}
        return cls(base, columns)

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    @property
    def keys(self) -> tuple[str, ...]:
        """The varied keys, in column order."""
        return tuple(self.columns)

    def rows(self, start: int = 0, stop: int | None = None) -> dict[str, list[Any]]:
        """The varied values of runs ``start`` to ``stop`` (exclusive) as plain lists, by key."""
        stop = len(self) if stop is None else stop
        return {key: list(values[start:stop]) for key, values in self.columns.items()}

    def configs(self, start: int = 0, stop: int | None = None) -> list[Config]:
        """Validated configurations of runs ``start`` to ``stop`` (exclusive).

        Raises
        ------
        ParameterError
            For a value, or a combination of values, the dataclasses reject.
        """
        stop = len(self) if stop is None else stop
        columns = self.rows(start, stop)
        by_section: dict[str, list[tuple[str, str]]] = {}
        for key, (section, name) in self._split.items():
            by_section.setdefault(section, []).append((key, name))
        seen: dict[tuple[str, Any], Any] = {}
        cache: dict[tuple[str, tuple[Any, ...]], Any] = {}
        out = []
        for i in range(stop - start):
            changed = {}
            for section, items in by_section.items():
                raw = tuple(columns[key][i] for key, _ in items)
                sub = cache.get((section, raw))
                if sub is None:
                    values = {}
                    for (key, name), v in zip(items, raw, strict=True):
                        if (key, v) not in seen:
                            seen[(key, v)] = normalize(key, v)
                        values[name] = seen[(key, v)]
                    sub = _with_values(getattr(self.base, section), values)
                    if len(cache) < 4096:
                        cache[(section, raw)] = sub
                changed[section] = sub
            out.append(replace(self.base, **changed) if changed else self.base)
        return out
