"""Stability maps: the largest real part of the closed-loop poles over a grid.

For each grid point the controller gains are replaced in the configuration
(``kind = 'paper'``), the linearised closed loop of :mod:`scanvib.model.linear` is
built and max Re(p) over its poles is recorded, in 1/s. A point is stable iff
that value is negative. The default grids bracket the paper's design
(α = 60 1/s, T = 0.1 s, β = 160 1/s) and reach the regions where it fails.

A grid is linear or geometric from start to stop (:func:`make_grid`; on the
command line ``start:stop:count`` or ``start:stop:count:log``), or explicit
values (:func:`grid_from_values`). It is validated before any computation: at
least one point, finite ends, start < stop (start = stop only for a single
point), and every value inside the parameter's allowed range (α ≥ 0, β > 0,
T > 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from scanvib.analysis.stability import max_real_part
from scanvib.config.params import Config, coerce_value, section_fields
from scanvib.errors import ParameterError

__all__ = [
    "BOUNDARY_LIMITS",
    "DEFAULT_GRIDS",
    "GRID_FIELDS",
    "MAX_POINTS",
    "MAX_VALUE",
    "MIN_LOG_START",
    "Grid",
    "StabilityMap",
    "default_grids",
    "grid_from_values",
    "make_grid",
    "stability_boundaries",
    "stability_boundary",
    "stability_map",
]

#: Grid names → controller fields.
GRID_FIELDS = ("alpha", "T", "beta")
#: Largest number of points per axis.
MAX_POINTS = 400
#: Largest grid value, and smallest start of a log grid (1/s or s): the linear
#: model holds β², 1/T² and the like, and a log axis over more decades than
#: this cannot be drawn.
MAX_VALUE, MIN_LOG_START = 1e9, 1e-9
#: Search limits of the distance to instability along each gain (1/s, s, 1/s).
BOUNDARY_LIMITS: dict[str, tuple[float, float]] = {
    "alpha": (0.0, 1e5),
    "T": (1e-5, 1e3),
    "beta": (1e-3, 1e6),
}
#: Default grids: name → (start, stop, count, log), α and β in 1/s, T in s.
DEFAULT_GRIDS: dict[str, tuple[float, float, int, bool]] = {
    "alpha": (0.0, 1000.0, 51, False),
    "T": (0.005, 0.5, 46, True),
    "beta": (1.0, 1000.0, 46, True),
}


@dataclass(frozen=True)
class Grid:
    """Validated values of one controller parameter.

    Attributes
    ----------
    name : str
        ``'alpha'`` (1/s), ``'T'`` (s) or ``'beta'`` (1/s).
    values : numpy.ndarray
        Strictly increasing, finite, in range.
    log : bool
        Geometric spacing (draw on a log axis).
    """

    name: str
    values: np.ndarray
    log: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"name": self.name, "values": self.values.tolist(), "log": self.log}


def _check_name(name: str) -> str:
    if name not in GRID_FIELDS:
        raise ParameterError(f"grid name {name!r} is invalid; allowed: {', '.join(GRID_FIELDS)}")
    return name


def _check_value(name: str, part: str, value: Any) -> float:
    """One grid value against the controller field's range (one-line error)."""
    meta = section_fields("controller")[name]
    try:
        return float(coerce_value("controller", name, meta, value))
    except ParameterError as exc:
        raise ParameterError(f"{name} grid {part}: {exc}") from None


def make_grid(name: str, start: Any, stop: Any, count: Any, log: bool = False) -> Grid:
    """A validated linear or geometric grid from ``start`` to ``stop``.

    Raises
    ------
    ParameterError
        For an empty grid, non-finite or out-of-range ends, reversed ends, or
        a non-positive start of a log grid.
    """
    _check_name(name)
    try:
        n = float(count)
    except (TypeError, ValueError):
        n = math.nan
    if not (math.isfinite(n) and n == int(n) and 1 <= n <= MAX_POINTS):
        raise ParameterError(
            f"{name} grid count = {count!r} is invalid; allowed: an integer from 1 to {MAX_POINTS}"
        )
    n = int(n)
    lo, hi = _check_value(name, "start", start), _check_value(name, "stop", stop)
    if lo > hi or (lo == hi and n > 1):
        raise ParameterError(
            f"{name} grid {lo:g}:{hi:g} is reversed or empty; allowed: start < stop "
            "(start = stop only with count 1)"
        )
    if log and not lo > 0.0:
        raise ParameterError(f"{name} grid start = {lo:g} is invalid for a log grid; allowed: > 0")
    if hi > MAX_VALUE:
        raise ParameterError(
            f"{name} grid stop = {hi:g} is out of range; allowed: <= {MAX_VALUE:g}"
        )
    if log and lo < MIN_LOG_START:
        raise ParameterError(
            f"{name} grid start = {lo:g} is out of range for a log grid; allowed: >= "
            f"{MIN_LOG_START:g}"
        )
    values = np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)
    return Grid(name, values, log)


def default_grids() -> dict[str, Grid]:
    """The :data:`DEFAULT_GRIDS` of ``alpha``, ``T`` and ``beta`` as grids.

    Examples
    --------
    >>> grids = default_grids()
    >>> grids["alpha"].values[:3], grids["T"].log
    (array([ 0., 20., 40.]), True)
    """
    return {name: make_grid(name, *spec) for name, spec in DEFAULT_GRIDS.items()}


def grid_from_values(name: str, values: Any) -> Grid:
    """A grid from explicit values (non-empty, finite, strictly increasing, in range)."""
    _check_name(name)
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or arr.size == 0 or arr.size > MAX_POINTS:
        raise ParameterError(
            f"{name} grid has {arr.size} values; allowed: 1 to {MAX_POINTS} values in one row"
        )
    for i, v in enumerate(arr):
        _check_value(name, f"value {i}", float(v))
    if np.any(np.diff(arr) <= 0.0):
        raise ParameterError(f"{name} grid is not strictly increasing; allowed: increasing values")
    if float(arr[-1]) > MAX_VALUE:
        raise ParameterError(
            f"{name} grid value {float(arr[-1]):g} is out of range; allowed: <= {MAX_VALUE:g}"
        )
    return Grid(name, arr, False)


@dataclass(frozen=True)
class StabilityMap:
    """max Re(p) of the closed loop over a grid of two controller parameters.

    Attributes
    ----------
    x, y : Grid
        The two axes.
    max_real : numpy.ndarray
        Shape (len(y.values), len(x.values)), in 1/s.
    design : tuple of float
        The configuration's own (x, y) values (the paper's design point for the preset).
    design_max_real : float
        max Re(p) at the design point, in 1/s.
    """

    x: Grid
    y: Grid
    max_real: np.ndarray
    design: tuple[float, float]
    design_max_real: float

    @property
    def stable(self) -> np.ndarray:
        """Boolean mask of the stable grid points."""
        return self.max_real < 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "x": self.x.to_dict(),
            "y": self.y.to_dict(),
            "max_real_part": self.max_real.tolist(),
            "stable_fraction": float(np.mean(self.stable)),
            "design": {self.x.name: self.design[0], self.y.name: self.design[1]},
            "design_max_real_part": self.design_max_real,
            "units": {"alpha": "1/s", "T": "s", "beta": "1/s", "max_real_part": "1/s"},
        }


def _at(config: Config, **gains: float) -> Config:
    return config.with_values("controller", kind="paper", **gains)


def stability_map(config: Config, x: Grid, y: Grid) -> StabilityMap:
    """Largest real part of the closed-loop poles over the grid ``x`` × ``y``.

    Parameters
    ----------
    config : Config
        Everything not on the axes is taken from here.
    x, y : Grid
        Two different controller parameters.
    """
    if x.name == y.name:
        raise ParameterError(f"map axes are both {x.name!r}; allowed: two different parameters")
    out = np.empty((y.values.size, x.values.size))
    for j, yv in enumerate(y.values):
        for i, xv in enumerate(x.values):
            out[j, i] = max_real_part(_at(config, **{x.name: float(xv), y.name: float(yv)}))
    c = config.controller
    design = (float(getattr(c, x.name)), float(getattr(c, y.name)))
    return StabilityMap(x, y, out, design, max_real_part(_at(config)))


def stability_boundary(
    config: Config, name: str, direction: float, limit: float, steps: int = 200
) -> float | None:
    """The nearest value of one gain, moving away from the design, that is unstable.

    Starting at the configuration's value of ``name`` (which must be stable),
    the gain is stepped geometrically towards ``limit`` (``direction`` > 0:
    upwards, < 0: downwards) until the loop becomes unstable; the crossing is
    then refined by bisection to a relative 1e-9. Returns None if the loop
    stays stable all the way to ``limit``. Units as the gain (α, β in 1/s; T in s).
    """
    _check_name(name)
    start = float(getattr(config.controller, name))
    if max_real_part(_at(config)) >= 0.0:
        raise ParameterError(
            f"the design is unstable; allowed: a stable design for {name} boundary"
        )
    if start <= 0.0:  # α = 0: step from a small positive value
        start = 1e-6 if direction > 0 else 0.0
    if (direction > 0 and limit <= start) or (direction < 0 and limit >= start):
        return None
    if start > 0.0 and limit > 0.0:
        grid = np.geomspace(start, limit, steps)
    else:
        grid = np.linspace(start, limit, steps)
    prev = start
    for v in grid[1:]:
        if max_real_part(_at(config, **{name: float(v)})) >= 0.0:
            a, b = prev, float(v)  # a stable, b unstable
            while abs(b - a) > 1e-9 * abs(b):
                mid = 0.5 * (a + b)
                if max_real_part(_at(config, **{name: mid})) >= 0.0:
                    b = mid
                else:
                    a = mid
            return b
        prev = float(v)
    return None


def stability_boundaries(config: Config) -> dict[str, dict[str, float | None]]:
    """Nearest unstable value of each gain below and above the design (the others fixed).

    Each gain is searched by :func:`stability_boundary` within :data:`BOUNDARY_LIMITS`;
    ``None``: stable all the way to the limit. The design must be stable.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> b = stability_boundaries(PRESETS["paper"])
    >>> b["alpha"]["design"], b["alpha"]["unstable_below"] is None
    (60.0, True)
    """
    out: dict[str, dict[str, float | None]] = {}
    for name, (lo, hi) in BOUNDARY_LIMITS.items():
        value = float(getattr(config.controller, name))
        below = stability_boundary(config, name, -1.0, lo) if value > lo else None
        out[name] = {"design": value, "unstable_below": below, "unstable_above": None}
        out[name]["unstable_above"] = stability_boundary(config, name, 1.0, hi)
    return out
