"""Field declarations and validation for the parameter dataclasses.

Each field of a parameter dataclass carries its kind, SI unit and allowed
range in its metadata (declared with :func:`num`, :func:`flag`, :func:`integer`
and :func:`choice`). :class:`Validated` checks every field in
``__post_init__`` and raises :class:`~scanvib.errors.ParameterError` with a
one-line message that names the field, the value and the allowed range.
"""

from __future__ import annotations

import math
from dataclasses import asdict, field, fields
from typing import Any

from scanvib.errors import ParameterError

#: The spelling of ``passive_input = None`` (velocity-matched input) in TOML.
MATCHED = "matched"


def num(
    default: float,
    unit: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
    inf: bool = False,
    doc: str = "",
) -> Any:
    """A real-valued field with its unit and bounds (``gt``/``ge``/``le``).

    ``inf=True`` also admits +inf (meaning "no limit").
    """
    meta = {"kind": "float", "unit": unit, "gt": gt, "ge": ge, "le": le, "inf": inf, "doc": doc}
    return field(default=default, metadata=meta)


def flag(default: bool, doc: str = "") -> Any:
    return field(default=default, metadata={"kind": "bool", "doc": doc})


def integer(default: int, unit: str, *, ge: int, le: int | None = None, doc: str = "") -> Any:
    meta = {"kind": "int", "unit": unit, "ge": ge, "le": le, "doc": doc}
    return field(default=default, metadata=meta)


def _integer(where: str, value: Any, meta: dict[str, Any]) -> int | None:
    """An exact integer (a Python int or its decimal text, not rounded through a float)
    checked against the field's bounds; None if ``value`` is neither."""
    if isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            return None
    if isinstance(value, bool) or not isinstance(value, int):
        return None
    ge, le = meta["ge"], meta.get("le")
    if value < ge or (le is not None and value > le):
        upper = f" and <= {le}" if le is not None else ""
        raise ParameterError(
            f"{where} = {value!r} is out of range; allowed: an integer >= {ge}{upper}"
        )
    return value


def choice(default: str, choices: tuple[str, ...], doc: str = "") -> Any:
    return field(default=default, metadata={"kind": "choice", "choices": choices, "doc": doc})


def _range_text(meta: dict[str, Any]) -> str:
    parts = []
    if meta.get("gt") is not None:
        parts.append(f"> {meta['gt']:g}")
    if meta.get("ge") is not None:
        parts.append(f">= {meta['ge']:g}")
    if meta.get("le") is not None:
        parts.append(f"<= {meta['le']:g}")
    kind = "a number (inf allowed)" if meta.get("inf") else "a finite number"
    return f"{kind} " + " and ".join(parts) if parts else kind


def coerce_value(section: str, name: str, meta: dict[str, Any], value: Any) -> Any:
    """Check one field value against its metadata and return it normalised.

    Parameters
    ----------
    section, name : str
        Where the value lives, used in the error message (``section.name``).
    meta : dict
        The field's metadata (kind, bounds, choices).
    value : object
        The raw value (already parsed from TOML, a flag or Python).

    Raises
    ------
    ParameterError
        If the value has the wrong type, is not finite or is out of range.
    """
    where = f"{section}.{name}"
    kind = meta["kind"]
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        raise ParameterError(f"{where} = {value!r} is invalid; allowed: true or false")
    if kind == "choice":
        if value in meta["choices"]:
            return value
        allowed = ", ".join(meta["choices"])
        raise ParameterError(f"{where} = {value!r} is invalid; allowed: {allowed}")
    if kind == "text":
        if isinstance(value, str):
            return value
        raise ParameterError(f"{where} = {value!r} is invalid; allowed: a string")
    if kind == "optional_float" and (value is None or value == MATCHED):
        return None
    if kind == "int" and (exact := _integer(where, value, meta)) is not None:
        return exact
    if isinstance(value, bool) or not isinstance(value, int | float):
        try:
            value = float(str(value))
        except ValueError:
            extra = f" or '{MATCHED}'" if kind == "optional_float" else ""
            raise ParameterError(
                f"{where} = {value!r} is not a number; allowed: {_range_text(meta)}{extra}"
            ) from None
    value = float(value)
    if kind == "int":
        le = meta.get("le")
        if (not math.isfinite(value) or value != int(value) or value < meta["ge"]
                or (le is not None and value > le)):  # fmt: skip
            upper = f" and <= {le}" if le is not None else ""
            raise ParameterError(
                f"{where} = {value!r} is out of range; allowed: an integer >= {meta['ge']}{upper}"
            )
        return int(value)
    gt, ge, le = meta.get("gt"), meta.get("ge"), meta.get("le")
    bad = (
        math.isnan(value)
        or (not math.isfinite(value) and not (meta.get("inf") and value > 0))
        or (gt is not None and not value > gt)
        or (ge is not None and not value >= ge)
        or (le is not None and not value <= le)
    )
    if bad:
        raise ParameterError(f"{where} = {value!r} is out of range; allowed: {_range_text(meta)}")
    return value


class Validated:
    """Mixin: validate every field in ``__post_init__`` (frozen-safe)."""

    SECTION = ""

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            value = coerce_value(self.SECTION, f.name, dict(f.metadata), getattr(self, f.name))
            object.__setattr__(self, f.name, value)
        self._check()

    def _check(self) -> None:
        """Cross-field checks; overridden where needed."""

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict, ready for TOML/JSON."""
        return asdict(self)  # type: ignore[call-overload]
