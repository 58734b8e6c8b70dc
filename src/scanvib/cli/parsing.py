"""The text of command-line flags → the Python values the library takes.

The library validates typed values and its errors name fields or arguments
(``controller.sample_rate``, ``u_max``); the syntax of a flag's text
(``START:STOP:COUNT[:log]``, ``LO:HI``, ``plant.KEY=*FACTOR``, ``--grid``) is parsed here,
and its messages name the flag where the text is at fault. :func:`with_flags`
rewords a library error that names an argument the user set by a flag.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from scanvib.analysis.maps import Grid, make_grid
from scanvib.analysis.theorem1 import check_beta_range, check_weight
from scanvib.config.params import Config
from scanvib.config.runs import normalize
from scanvib.config.sources import apply, parse_value, split_key
from scanvib.errors import ConfigError, ParameterError, ScanvibError
from scanvib.identify.testplan import check_band
from scanvib.tuning.grid import Axis

__all__ = [
    "GRID_SYNTAX",
    "TUNE_FLAGS",
    "grid_flags",
    "parse_band",
    "parse_beta_range",
    "parse_grid",
    "parse_grid_item",
    "parse_map_grid",
    "parse_perturbation",
    "parse_range",
    "parse_range_item",
    "parse_sample_rate",
    "parse_weight",
    "with_flags",
]

#: Library wording → the flags of ``scanvib tune`` (see :func:`with_flags`).
TUNE_FLAGS = (
    ("u_max = ", "--u-max "),
    ("speed_error = ", "--speed-error "),
    ("pole_rate = ", "--pole-rate "),
    ("seeds = ", "--seeds "),
    ("starts = ", "--starts "),
    ("confirm = ", "--confirm "),
    ("maxiter = ", "--maxiter "),
    ("family = ", "--family "),
    ("ranges key ", "--range key "),
    ("ranges[", "search range["),
    ("; maxiter ", "; --maxiter "),
    (", starts ", ", --starts "),
    (", seeds ", ", --seeds "),
    ("a smaller maxiter or starts, fewer seeds", "a smaller --maxiter or --starts, fewer --seeds"),
)


def with_flags(exc: ScanvibError, words: Iterable[tuple[str, str]]) -> ScanvibError:
    """``exc`` with its message in the words of the command line (same class and attributes).

    Each ``(library, flag)`` pair replaces its first occurrence; a pair whose
    library text ends with ``" = "`` replaces it only at the start.

    Examples
    --------
    >>> str(with_flags(ParameterError("u_max = -1.0 is out of range"), TUNE_FLAGS))
    '--u-max -1.0 is out of range'
    """
    text = str(exc)
    for library, flag in words:
        if library.endswith(" = "):
            if text.startswith(library):
                text = flag + text.removeprefix(library)
        else:
            text = text.replace(library, flag, 1)
    exc.args = (text, *exc.args[1:])
    return exc


def parse_map_grid(name: str, text: str) -> Grid:
    """``start:stop:count`` or ``start:stop:count:log`` → a stability-map axis.

    The values are checked by :func:`scanvib.analysis.maps.make_grid`.

    Examples
    --------
    >>> parse_map_grid("T", "0.01:1:3:log").values
    array([0.01, 0.1 , 1.  ])
    """
    parts = str(text).split(":")
    log = len(parts) == 4 and parts[3].strip().lower() == "log"
    if len(parts) not in (3, 4) or (len(parts) == 4 and not log):
        raise ParameterError(
            f"{name} grid {text!r} is invalid; allowed: start:stop:count or start:stop:count:log"
        )
    return make_grid(name, parts[0].strip(), parts[1].strip(), parts[2].strip(), log)


def parse_beta_range(text: str) -> tuple[float, float]:
    """``start:stop`` (1/s) → the β search range of Theorem 1 (checked).

    Examples
    --------
    >>> parse_beta_range("1:1e4")
    (1.0, 10000.0)
    """
    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ParameterError(
            f"theorem1 beta range {text!r} is invalid; allowed: start:stop with 0 < start < stop"
        ) from None
    return check_beta_range((lo, hi))


def parse_weight(text: str, n: int, name: str) -> np.ndarray:
    """One number q (q·I) or ``n`` comma-separated diagonal entries → a Lyapunov weight.

    Examples
    --------
    >>> parse_weight("1,2", 2, "Q_beta")
    array([[1., 0.],
           [0., 2.]])
    """
    try:
        values = [float(v) for v in str(text).split(",")]
    except ValueError:
        values = []
    if len(values) not in (1, n):
        raise ParameterError(
            f"{name} = {text!r} is invalid; allowed: one positive number or {n} "
            "comma-separated positive numbers (the diagonal)"
        )
    Q = values[0] * np.eye(n) if len(values) == 1 else np.diag(values)
    return check_weight(Q, n, name)


def parse_band(text: str) -> tuple[float, float]:
    """``"f1:f2"`` (Hz) → (f1, f2), checked by :func:`scanvib.identify.testplan.check_band`.

    Examples
    --------
    >>> parse_band("1.5:40")
    (1.5, 40.0)
    """
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        band = float(parts[0]), float(parts[1])
    except ValueError:
        raise ParameterError(f"testplan band {text!r} is invalid; allowed: F1:F2 in Hz") from None
    return check_band(band)


def parse_sample_rate(text: str) -> float:
    """The text of ``--sample-rate`` → a sample rate in Hz (finite, > 0).

    Examples
    --------
    >>> parse_sample_rate("1e3")
    1000.0
    """
    try:
        rate = float(text)
    except (TypeError, ValueError):
        raise ParameterError(
            f"controller.sample_rate = {text!r} is invalid; allowed: a number > 0 Hz"
        ) from None
    if not (math.isfinite(rate) and rate > 0.0):
        raise ParameterError(
            f"controller.sample_rate = {text!r} is out of range; allowed: finite > 0 Hz"
        )
    return rate


def parse_range(text: str, key: str) -> tuple[float, float]:
    """``lo:hi`` → (lo, hi), the search range of ``--KEY-range`` (checked by the search).

    Examples
    --------
    >>> parse_range("5:300", "beta")
    (5.0, 300.0)
    """
    lo, sep, hi = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return float(lo), float(hi)
    except ValueError:
        raise ConfigError(f"--{key}-range {text!r} is invalid; allowed: LO:HI") from None


def parse_range_item(text: str) -> tuple[str, tuple[float, float]]:
    """``KEY=LO:HI`` (one ``--range``) → (key, (lo, hi)), checked by the search.

    Examples
    --------
    >>> parse_range_item("design.damping=-1:2")
    ('design.damping', (-1.0, 2.0))
    """
    key, sep, span = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--range {text!r} is invalid; allowed: SECTION.KEY=LO:HI")
    lo, sep, hi = span.partition(":")
    try:
        if not sep:
            raise ValueError
        return key, (float(lo), float(hi))
    except ValueError:
        raise ConfigError(f"--range {text!r} is invalid; allowed: SECTION.KEY=LO:HI") from None


def parse_perturbation(text: str, base: Config) -> dict[str, dict[str, Any]]:
    """``plant.ks_ms=*0.8,plant.d=1.2`` → a plant scenario (``*f`` scales the base value).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> parse_perturbation("plant.ct_mt=*2", PRESETS["paper"])
    {'plant': {'ct_mt': 1.1}}
    """
    out: dict[str, dict[str, Any]] = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(
                f"--perturb {text!r} is invalid; allowed: plant.KEY=VALUE|*FACTOR,..."
            )
        section, name = split_key(key.strip())
        if section != "plant":
            raise ConfigError(f"--perturb key {key.strip()} is not a plant key")
        value = value.strip()
        if value.startswith("*"):
            try:
                factor = float(value[1:])
            except ValueError:
                raise ConfigError(f"--perturb factor {value!r} is not a number") from None
            value = getattr(base.plant, name) * factor
        out.setdefault(section, {})[name] = normalize(f"plant.{name}", value)
    apply(base, out)  # validates the combination
    return out


#: The syntax of one ``--grid`` item.
GRID_SYNTAX = "KEY=START:STOP:COUNT or KEY=V1,V2,..."


def _grid_number(text: str, what: str, item: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"--grid {item!r}: {what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"--grid {item!r}: {what} {text!r} is not finite")
    return value


def parse_grid_item(item: str) -> Axis:
    """One ``--grid`` item → a sweep axis (:class:`scanvib.tuning.grid.Axis`), values unbuilt.

    ``KEY=START:STOP:COUNT`` is ``COUNT`` evenly spaced values, ends included;
    ``KEY=V1,V2,...`` lists them (each parsed as ``--set`` parses a value).

    Examples
    --------
    >>> parse_grid_item("controller.beta=10:30:3").values()
    (10.0, 20.0, 30.0)
    >>> parse_grid_item("controller.kind=paper,passive").listed
    ('paper', 'passive')
    """
    key, sep, spec = item.partition("=")
    key, spec = key.strip(), spec.strip()
    if not sep or not key or not spec:
        raise ConfigError(f"--grid {item!r} is invalid; allowed: {GRID_SYNTAX}")
    split_key(key)
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ConfigError(f"--grid {item!r} is invalid; allowed: {GRID_SYNTAX}")
        start = _grid_number(parts[0], "start", item)
        stop = _grid_number(parts[1], "stop", item)
        try:
            count = int(parts[2])
        except ValueError:
            raise ConfigError(f"--grid {item!r}: count {parts[2]!r} is not an integer") from None
        if count < 1:
            raise ConfigError(f"--grid {item!r}: count {count} is out of range; allowed: >= 1")
        if stop < start:
            raise ConfigError(f"--grid {item!r}: stop {stop:g} < start {start:g}")
        return Axis.linspace(key, start, stop, count)
    texts = [t.strip() for t in spec.split(",")]
    if any(not t for t in texts):
        raise ConfigError(f"--grid {item!r} has an empty value; allowed: {GRID_SYNTAX}")
    return Axis.listing(key, [parse_value(t) for t in texts])


def parse_grid(items: Sequence[str]) -> list[Axis]:
    """The ``--grid`` items → their axes, in order (:func:`parse_grid_item`).

    Examples
    --------
    >>> [a.count for a in parse_grid(["controller.beta=5,10", "controller.alpha=0:60:4"])]
    [2, 4]
    """
    return [parse_grid_item(item) for item in items]


def grid_flags(items: Sequence[str], axes: Sequence[Axis]) -> list[tuple[str, str]]:
    """The library's names of the grid (``sweep.grid ...``) → the ``--grid`` items they came from.

    For :func:`with_flags` on an error of :func:`scanvib.tuning.sweep.run_sweep`.

    Examples
    --------
    >>> items = ["controller.beta=5,10"]
    >>> error = ConfigError("sweep.grid controller.beta (2 values) is too large")
    >>> str(with_flags(error, grid_flags(items, parse_grid(items))))
    "--grid 'controller.beta=5,10' (controller.beta: 2 values) is too large"
    """
    words = [("sweep.grid key ", "--grid key ")]
    for item, axis in zip(items, axes, strict=True):
        words.append((axis.label, f"--grid {item!r} ({axis.key}: {axis.count} values)"))
    return words
