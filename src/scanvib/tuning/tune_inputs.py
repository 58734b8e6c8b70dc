"""The checks of a design search's inputs (:func:`scanvib.tuning.tune.tune_spec`).

Each names the argument or field at fault (``u_max``, ``seeds``, ``family``,
``perturb[0]``, ``ranges['design.damping']``, ``plant.ks_ms``);
:mod:`scanvib.tuning.tune` re-exports :func:`check_limits` and :func:`plant_scenario`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from numbers import Real
from typing import Any

from scanvib.config.params import Config
from scanvib.config.runs import normalize
from scanvib.config.sources import apply, split_key
from scanvib.errors import ConfigError, ParameterError
from scanvib.tuning.spec import FAMILIES, Knob

__all__ = [
    "MAX_SEEDS",
    "MAX_STARTS",
    "check_family",
    "check_limits",
    "min_maxiter",
    "plant_scenario",
    "search_box",
    "start_values",
]

#: Most seeds per scenario, and most random starts.
MAX_SEEDS, MAX_STARTS = 50, 1000


def _limit(name: str, value: Any) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ParameterError(f"{name} = {value!r} is invalid; allowed: a number > 0")
    if not (math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} = {value!r} is out of range; allowed: a number > 0")


def _count(name: str, value: Any, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(f"{name} = {value!r} is invalid; allowed: an integer {lo} to {hi}")
    if not lo <= value <= hi:
        raise ParameterError(f"{name} = {value} is out of range; allowed: {lo} to {hi}")


def check_family(family: Any) -> str:
    """``family`` if it is one of :data:`~scanvib.tuning.spec.FAMILIES`.

    Examples
    --------
    >>> check_family("rig")
    'rig'
    >>> check_family("pid")
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: family = 'pid' is invalid; allowed: paper, rig
    """
    if family not in FAMILIES:
        raise ParameterError(f"family = {family!r} is invalid; allowed: {', '.join(FAMILIES)}")
    return str(family)


def min_maxiter(family: str) -> int:
    """Fewest Nelder–Mead evaluations of a refinement: its simplex (knobs + 1) and one step."""
    return len(FAMILIES[family]) + 2


def check_limits(
    *,
    u_max: float | None = None,
    speed_error: float | None = None,
    pole_rate: float | None = None,
    seeds: int = 4,
    starts: int = 8,
    maxiter: int = 40,
    family: str = "paper",
    confirm: int = 0,
) -> None:
    """Refuse a limit that is not a number > 0, or a bad seeds, starts, confirm or maxiter.

    Raises
    ------
    ParameterError
        Naming the argument, e.g. ``u_max = -1.0 is out of range; allowed: a number > 0``.

    Examples
    --------
    >>> check_limits(u_max=0.3, seeds=3)
    >>> check_limits(seeds=0)
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: seeds = 0 is out of range; allowed: 1 to 50
    """
    check_family(family)
    for name, limit in (("u_max", u_max), ("speed_error", speed_error), ("pole_rate", pole_rate)):
        _limit(name, limit)
    _count("seeds", seeds, 1, MAX_SEEDS)
    _count("starts", starts, 0, MAX_STARTS)
    _count("confirm", confirm, 0, MAX_SEEDS)
    low = min_maxiter(family)
    if isinstance(maxiter, bool) or not isinstance(maxiter, int):
        raise ParameterError(f"maxiter = {maxiter!r} is invalid; allowed: an integer")
    if not (maxiter == 0 or maxiter >= low):
        raise ParameterError(
            f"maxiter = {maxiter} is out of range; allowed: 0 (no refinement) or >= {low} "
            f"(the Nelder-Mead simplex of the {family} family's {low - 2} values, and a step)"
        )


def plant_scenario(
    base: Config, perturbation: Mapping[str, Any], index: int = 0
) -> dict[str, dict[str, Any]]:
    """A checked plant perturbation ``{"plant": {key: value}}`` on top of ``base``.

    Parameters
    ----------
    base : Config
        The nominal configuration.
    perturbation : mapping
        Plant values by ``"plant.key"`` (``{"plant.ks_ms": 2000.0}``) or nested
        (``{"plant": {"ks_ms": 2000.0}}``), in the units of each field.
    index : int
        Its place in ``perturb``, for the messages.

    Raises
    ------
    ConfigError, ParameterError
        For a key that is not a plant key, or a value or combination the
        plant refuses (naming the field).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> plant_scenario(PRESETS["paper"], {"plant.ks_ms": 2000})
    {'plant': {'ks_ms': 2000.0}}
    """
    if not isinstance(perturbation, Mapping):
        raise ConfigError(
            f"perturb[{index}] = {perturbation!r} is invalid; allowed: a mapping of plant keys "
            "to values, e.g. {'plant.ks_ms': 2000.0}"
        )
    flat: dict[str, Any] = {}
    for key, value in perturbation.items():
        if key == "plant" and isinstance(value, Mapping):
            flat.update({f"plant.{name}": v for name, v in value.items()})
        else:
            flat[str(key)] = value
    values: dict[str, Any] = {}
    for key, value in flat.items():
        section, name = split_key(key)
        if section != "plant":
            raise ConfigError(f"perturb[{index}] key {key} is not a plant key; allowed: plant.KEY")
        values[name] = normalize(key, value)
    out = {"plant": values}
    apply(base, out)  # validates the combination
    return out


def start_values(base: Config, family: str) -> tuple[float, ...]:
    """The base configuration's own values of the family's knobs (the search's start).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> start_values(PRESETS["mems"], "paper")
    (60.0, 160.0, 0.1)
    """
    out = []
    for knob in FAMILIES[family]:
        section, key = split_key(knob.key)
        out.append(float(getattr(getattr(base, section), key)))
    return tuple(out)


def search_box(
    family: str, ranges: Mapping[str, Any] | None, start: Sequence[float]
) -> tuple[Knob, ...]:
    """The family's knobs with ``ranges`` applied; a default range grows to hold the start.

    Raises
    ------
    ConfigError
        For a key that is not one of the family's knobs, a range that is not two
        finite numbers lo < hi, a log-scale range not > 0, or a start outside a
        range the user gave.

    Examples
    --------
    >>> box = search_box("paper", {"controller.beta": (50, 300)}, (60.0, 160.0, 0.1))
    >>> box[1].lo, box[1].hi, box[1].scale
    (50.0, 300.0, 'log')
    """
    knobs = {k.key: k for k in FAMILIES[family]}
    given = dict(ranges or {})
    allowed = ", ".join(knobs)
    for key in given:
        if key not in knobs:
            raise ConfigError(
                f"ranges key {key!r} is invalid for family {family}; allowed: {allowed}"
            )
    out = []
    for knob, value in zip(FAMILIES[family], start, strict=True):
        span = given.get(knob.key)
        if span is None:
            lo, hi = min(knob.lo, value), max(knob.hi, value)
            out.append(knob._replace(lo=lo, hi=hi))
            continue
        try:
            lo, hi = span
            if not all(isinstance(v, Real) and not isinstance(v, bool) for v in (lo, hi)):
                raise TypeError
        except (TypeError, ValueError):
            raise ConfigError(
                f"ranges[{knob.key!r}] = {span!r} is invalid; allowed: (lo, hi), two numbers"
            ) from None
        lo, hi = float(lo), float(hi)
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
            raise ConfigError(
                f"ranges[{knob.key!r}] = {lo:g}:{hi:g} is invalid; allowed: finite lo < hi"
            )
        if knob.scale == "log" and lo <= 0:
            raise ConfigError(
                f"ranges[{knob.key!r}] = {lo:g}:{hi:g} is out of range; allowed: lo > 0 "
                "(searched on a log scale)"
            )
        if not lo <= value <= hi:
            raise ConfigError(
                f"ranges[{knob.key!r}] = {lo:g}:{hi:g} does not hold the start "
                f"{knob.key} = {value:g}; allowed: a range around it (or set {knob.key})"
            )
        out.append(knob._replace(lo=lo, hi=hi))
    return tuple(out)
