"""The checks of a design search's inputs (:func:`scanvib.tuning.tune.tune_spec`).

Each names the argument or field at fault (``u_max``, ``coarse``,
``perturb[0]``, ``ranges['controller.beta']``, ``plant.ks_ms``);
:mod:`scanvib.tuning.tune` re-exports :func:`check_limits`,
:func:`plant_scenario` and :data:`MIN_MAXITER`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from numbers import Real
from typing import Any

from scanvib.config.params import Config
from scanvib.config.runs import normalize
from scanvib.config.sources import apply, split_key
from scanvib.errors import ConfigError, ParameterError
from scanvib.tuning.spec import DEFAULT_BOUNDS, STUDY_SETS, TUNED

__all__ = ["MIN_MAXITER", "check_limits", "plant_scenario", "search_bounds"]

#: Fewest COBYLA iterations of a refinement: the number of tuned gains + 2
#: (SciPy raises a smaller ``maxiter`` to this, with a warning, so it could not
#: take effect).
MIN_MAXITER = len(TUNED) + 2


def _limit(name: str, value: Any) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ParameterError(f"{name} = {value!r} is invalid; allowed: a number > 0")
    if not (math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} = {value!r} is out of range; allowed: a number > 0")


def check_limits(
    *,
    u_max: float | None = None,
    speed_error: float | None = None,
    pole_rate: float | None = None,
    coarse: int = 5,
    maxiter: int = 60,
) -> None:
    """Refuse a limit that is not a number > 0, a coarse grid below 2 or a bad maxiter.

    Raises
    ------
    ParameterError
        Naming the argument, e.g. ``u_max = -1.0 is out of range; allowed: a number > 0``.

    Examples
    --------
    >>> check_limits(u_max=0.6, coarse=3)
    >>> check_limits(u_max=-1.0)
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: u_max = -1.0 is out of range; allowed: a number > 0
    """
    for name, limit in (("u_max", u_max), ("speed_error", speed_error), ("pole_rate", pole_rate)):
        _limit(name, limit)
    if isinstance(coarse, bool) or not isinstance(coarse, int):
        raise ParameterError(f"coarse = {coarse!r} is invalid; allowed: an integer >= 2")
    if coarse < 2:
        raise ParameterError(f"coarse = {coarse} is out of range; allowed: >= 2 grid points a gain")
    if isinstance(maxiter, bool) or not isinstance(maxiter, int):
        raise ParameterError(f"maxiter = {maxiter!r} is invalid; allowed: an integer")
    if not (maxiter == 0 or maxiter >= MIN_MAXITER):
        raise ParameterError(
            f"maxiter = {maxiter} is out of range; allowed: 0 (no refinement) or >= "
            f"{MIN_MAXITER} (COBYLA needs the number of gains + 2 evaluations)"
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


def search_bounds(ranges: Mapping[str, Any] | None) -> dict[str, tuple[float, float]]:
    """The search box: :data:`~scanvib.tuning.spec.DEFAULT_BOUNDS` with ``ranges`` applied.

    Raises
    ------
    ConfigError
        For a key other than ``controller.alpha``, ``controller.beta`` or
        ``controller.T``, or a range that is not two numbers.

    Examples
    --------
    >>> search_bounds({"controller.beta": (50, 300)})["beta"]
    (50.0, 300.0)
    """
    bounds = dict(DEFAULT_BOUNDS)
    allowed = ", ".join(f"controller.{k}" for k in TUNED)
    for key, span in (ranges or {}).items():
        if key not in STUDY_SETS:
            raise ConfigError(f"ranges key {key!r} is invalid; allowed: {allowed}")
        if span is None:
            continue
        try:
            lo, hi = span
            if not all(isinstance(v, Real) and not isinstance(v, bool) for v in (lo, hi)):
                raise TypeError
        except (TypeError, ValueError):
            raise ConfigError(
                f"ranges[{key!r}] = {span!r} is invalid; allowed: (lo, hi), two numbers"
            ) from None
        bounds[key.removeprefix("controller.")] = (float(lo), float(hi))
    return bounds
