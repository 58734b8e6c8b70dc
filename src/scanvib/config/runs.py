"""Run tables: a base configuration plus columns of varied ``section.key`` values.

The keys are those of ``--set``. Building one configuration per row is the
per-run Python cost of a batch or sweep, so it is done with the validation
split in two: each distinct value is checked once against its field
(:func:`normalize`), and each row's sections and configuration then run only
their cross-field and cross-section rules.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from scanvib.config.params import Config, coerce_value, section_fields
from scanvib.config.sources import split_key
from scanvib.errors import ParameterError

__all__ = ["RunTable", "normalize"]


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


@dataclass(frozen=True)
class RunTable:
    """A base configuration and columns of varied values, one row per run.

    Attributes
    ----------
    base : Config
        Values of every key that does not vary.
    columns : dict
        ``"section.key"`` → sequence of values (all the same length), e.g.
        ``{"controller.beta": [5.0, 10.0], "simulation.dt": [1e-4, 2e-4]}``.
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

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0

    @property
    def keys(self) -> tuple[str, ...]:
        """The varied keys, in column order."""
        return tuple(self.columns)

    def configs(self, start: int = 0, stop: int | None = None) -> list[Config]:
        """Validated configurations of runs ``start`` to ``stop`` (exclusive).

        Raises
        ------
        ParameterError
            For a value, or a combination of values, the dataclasses reject.
        """
        stop = len(self) if stop is None else stop
        by_section: dict[str, list[tuple[str, str]]] = {}
        for key, (section, name) in self._split.items():
            by_section.setdefault(section, []).append((key, name))
        seen: dict[tuple[str, Any], Any] = {}
        cache: dict[tuple[str, tuple[Any, ...]], Any] = {}
        out = []
        for i in range(start, stop):
            changed = {}
            for section, items in by_section.items():
                raw = tuple(self.columns[key][i] for key, _ in items)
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
