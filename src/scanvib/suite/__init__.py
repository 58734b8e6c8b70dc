"""The long-scan suite: named scenarios shipped as TOML files (issue 14, point 1).

Every scenario is a plant to run a controller on and the model its design is
made on, layered on the suite's *base rig* (:func:`suite_base`): the ``mems``
preset (MEMS accelerometers, encoder, fault detection) sampled at 1 kHz with
the causal hold, |u| ≤ 0.3, 30 s runs scored from 1 s on (:data:`SUITE_BASE`).
The causal hold is the hybrid kernel without computation delay
(``controller.delay = false``): the sensors are read at t_k, after the plant has
run under the input held since t_{k−1}, and u[k] is applied from t_k on
(:mod:`scanvib.sim.rig_loop`). ``delay = true`` would hold u[k−1] one more sample.

The shipped scenarios are the ``*.toml`` files of the package
``scanvib.suite.scenarios`` (:func:`shipped_folder`); ``scanvib compare --list``
lists them. A user adds their own with ``--scenarios DIR``: every ``*.toml`` in
``DIR``. A user file whose name is that of a shipped scenario is refused (a
name always means the same scenario); so is any malformed file, before any run.
Every entry of ``DIR`` named ``*.toml`` must be a regular file (or a link to
one): a folder, FIFO, socket or device of that name is refused by its type
before any scenario is opened (a FIFO would block the command for good);
entries with other names are not looked at. Each file is read through the one
way in (:func:`scanvib.gateway.reading.read_toml`: at most 1 MiB, UTF-8,
nesting and integer limits). Control characters in a description (ESC, CR,
BEL, ...) are kept as their escapes (:func:`scanvib.gateway.text.printable`),
so no report or listing carries them raw.

File format
-----------
A scenario ``NAME.toml`` (NAME: letters, digits, ``_``, ``+``, ``-``) holds a
``[scenario]`` table and, optionally, the usual configuration sections
(``[plant]``, ``[surface]``, ``[scan]``, ...; any key of ``scanvib show``) as
overrides on the base rig::

    [scenario]
    description = "weld seams every 40 mm"   # required, one line
    mode_error = -0.2      # optional: the plant's mode this fraction off the model
    [scenario.nominal]     # optional: sections applied to get the design model
    plant = { d = 0.5 }

    [surface]
    profile = "bumps"

* ``mode_error`` e (−0.5 ≤ e ≤ 1): the simulated plant has k_s/m_s × (1 + e)²,
  while every design is made on the scenario without it;
* ``[scenario.nominal]``: sections applied on top of the scenario (before any
  mode error) to get the model the designs are made on; without it, and
  without ``mode_error``, the designs are made on the plant that is run;
* a raster job (``scan.pattern = "raster"``) sizes its own run: the job plus a
  tail of 5 m_t/c_t (≤ 20 s) for the drive to come to rest, and never less than
  the base's duration (30 s).

The base rig's user settings (``--preset``, ``--config``, flags, ``--set``) come
under each scenario's overrides: a scenario's own keys win.

Examples
--------
>>> [s.name for s in load_suite()]
['flat', 'rough', 'seams', 'mode_-20', 'mode_+20', 'coulomb', 'raster']
>>> flat = load_suite(only=["flat"])[0]
>>> flat.config.controller.sample_rate, flat.config.actuator.u_max, flat.config.simulation.duration
(1000.0, 0.3, 30.0)
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from scanvib.config.params import PRESETS, Config
from scanvib.config.sources import MAX_CONFIG_BYTES, apply
from scanvib.errors import ConfigError, ParameterError, ScanvibError
from scanvib.gateway.reading import file_kind, read_toml
from scanvib.gateway.text import printable
from scanvib.rig.scan import job_duration

__all__ = [
    "MODE_ERROR_RANGE",
    "NAME_PATTERN",
    "RASTER_TAIL_MAX",
    "RASTER_TAIL_TAUS",
    "SAMPLE_RATE",
    "SCENARIO_KEYS",
    "SEED_OFFSETS",
    "SHIPPED_ORDER",
    "SUITE_BASE",
    "SUITE_PRESET",
    "Scenario",
    "ScenarioFile",
    "build_scenario",
    "load_suite",
    "raster_tail",
    "read_scenario",
    "read_scenarios",
    "sampled_base",
    "seeded",
    "shipped_folder",
    "suite_base",
]

#: The preset under the base rig.
SUITE_PRESET = "mems"
#: The base rig's settings over the preset: 1 kHz, causal hold, |u| ≤ 0.3, 30 s from 1 s.
SUITE_BASE: dict[str, dict[str, Any]] = {
    "controller": {"sample_rate": 1000.0, "delay": False},
    "actuator": {"u_max": 0.3},
    "simulation": {"duration": 30.0, "window_start": 1.0},
}
#: Order of the shipped scenarios in tables (others follow by name, then the user's).
SHIPPED_ORDER = ("flat", "rough", "seams", "mode_-20", "mode_+20", "coulomb", "raster")
#: Keys of a file's ``[scenario]`` table.
SCENARIO_KEYS = ("description", "mode_error", "nominal")
#: Allowed mode errors (plant f_n / model f_n − 1).
MODE_ERROR_RANGE = (-0.5, 1.0)
#: Allowed scenario names (the file's stem).
NAME_PATTERN = re.compile(r"[A-Za-z0-9_+\-]+")
#: Tail after a raster job, in drive time constants m_t/c_t, and its cap (s).
RASTER_TAIL_TAUS, RASTER_TAIL_MAX = 5.0, 20.0


@dataclass(frozen=True)
class Scenario:
    """A plant to run every method on, and the model they are designed on.

    ``distance`` is the scan distance D of a step scenario (m; ``None`` for a raster job).
    """

    name: str
    description: str
    config: Config
    nominal: Config
    distance: float | None


@dataclass(frozen=True)
class ScenarioFile:
    """A scenario as read from its TOML file, before it is put on a base rig."""

    name: str
    path: str  #: where it was read from (shown in errors)
    description: str
    overrides: dict[str, dict[str, Any]]  #: configuration sections over the base rig
    nominal: dict[str, dict[str, Any]] | None  #: sections giving the design model
    mode_error: float | None
    shipped: bool


def suite_base(config: Config | None = None) -> Config:
    """The base rig: :data:`SUITE_BASE` over ``config`` (default: the ``mems`` preset)."""
    return apply(PRESETS[SUITE_PRESET] if config is None else config, SUITE_BASE)


#: Sample rate given to a continuous base configuration (every suite verdict is sampled), Hz.
SAMPLE_RATE = 1000.0
#: Seed k of a suite study: ``sensors.seed = 1000 + k``, ``surface.seed = 2000 + k``.
SEED_OFFSETS = (1000, 2000)


def sampled_base(config: Config) -> Config:
    """``config`` sampled at :data:`SAMPLE_RATE` if it is continuous, else as it is.

    Examples
    --------
    >>> sampled_base(PRESETS["paper"]).controller.sample_rate
    1000.0
    """
    if config.controller.sample_rate > 0:
        return config
    return config.with_values("controller", sample_rate=SAMPLE_RATE)


def seeded(config: Config, k: int) -> Config:
    """``config`` with seed number ``k`` of the sensors and the plate (:data:`SEED_OFFSETS`).

    Examples
    --------
    >>> c = seeded(suite_base(), 3)
    >>> c.sensors.seed, c.surface.seed
    (1003, 2003)
    """
    sensors, surface = SEED_OFFSETS
    return config.with_values("sensors", seed=sensors + k).with_values("surface", seed=surface + k)


def shipped_folder() -> Path:
    """The folder of the shipped scenario files."""
    return Path(str(resources.files("scanvib.suite.scenarios")))


def raster_tail(config: Config) -> float:
    """Time after a raster job in which a drive can come to rest, s."""
    ct = config.plant.ct_mt
    return RASTER_TAIL_MAX if ct <= 0 else min(RASTER_TAIL_TAUS / ct, RASTER_TAIL_MAX)


def _refuse(path: str, text: str) -> ConfigError:
    return ConfigError(f"scenario file {path!r}: {text}")


def read_scenario(path: str | Path, shipped: bool = False) -> ScenarioFile:
    """Read and check one scenario file (format in the module docstring).

    Raises :class:`~scanvib.errors.ConfigError` naming the file and the field.
    """
    path = Path(path)
    name, where = path.stem, str(path)
    if not NAME_PATTERN.fullmatch(name):
        raise _refuse(where, f"name {name!r} is invalid; allowed: letters, digits, _ + -")
    raw = read_toml(path, what=f"scenario file {where!r}", max_bytes=MAX_CONFIG_BYTES)
    table = raw.pop("scenario", None)
    if not isinstance(table, dict):
        raise _refuse(where, "[scenario] table is missing; allowed: description = '...'")
    for key in table:
        if key not in SCENARIO_KEYS:
            raise _refuse(where, f"unknown key scenario.{key}; allowed: {', '.join(SCENARIO_KEYS)}")
    text = table.get("description")
    if not isinstance(text, str) or not text.strip() or "\n" in text:
        raise _refuse(where, f"scenario.description = {text!r}; allowed: a one-line text")
    err = table.get("mode_error")
    lo, hi = MODE_ERROR_RANGE
    if err is not None and (isinstance(err, bool) or not isinstance(err, int | float)
                            or not lo <= err <= hi):  # fmt: skip
        raise _refuse(
            where, f"scenario.mode_error = {err!r} is out of range; allowed: {lo:g} to {hi:g}"
        )
    nominal = table.get("nominal")
    if nominal is not None and not isinstance(nominal, dict):
        raise _refuse(where, f"scenario.nominal = {nominal!r}; allowed: a table of sections")
    mode_error = None if err is None else float(err)
    spec = ScenarioFile(name, where, printable(text.strip()), raw, nominal, mode_error, shipped)
    build_scenario(spec, suite_base())  # every key and value checked on the default rig
    return spec


def read_scenarios(folder: str | Path | None = None) -> list[ScenarioFile]:
    """The shipped scenarios (:data:`SHIPPED_ORDER`), then those of ``folder`` by name.

    A user file named as a shipped scenario, a folder that is missing or holds no
    scenario file, and any bad file are refused (:class:`~scanvib.errors.ConfigError`).
    """
    files = sorted(shipped_folder().glob("*.toml"))
    rank = {name: i for i, name in enumerate(SHIPPED_ORDER)}
    files.sort(key=lambda p: (rank.get(p.stem, len(rank)), p.stem))
    specs = [read_scenario(p, shipped=True) for p in files]
    if folder is None:
        return specs
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(
            f"--scenarios {str(folder)!r} is not a folder; allowed: a folder of *.toml"
        )
    mine = sorted(folder.glob("*.toml"))
    for path in mine:  # every entry by its type first: none is opened before all are files
        _check_entry(path)
    if not mine:
        raise ConfigError(
            f"--scenarios {str(folder)!r} holds no *.toml file; allowed: NAME.toml files"
        )
    shipped = {s.name for s in specs}
    for path in mine:
        if path.stem in shipped:
            raise _refuse(
                str(path), f"name {path.stem!r} is a shipped scenario; allowed: another name"
            )
        specs.append(read_scenario(path))
    return specs


def _check_entry(path: Path) -> None:
    """Refuse a ``*.toml`` entry of a scenario folder that is not a regular file, unopened."""
    try:
        kind = file_kind(os.stat(path).st_mode)
    except OSError as exc:  # a dangling link, a permission
        reason = exc.strerror or type(exc).__name__
        raise ConfigError(f"scenario file {str(path)!r} cannot be read: {reason}") from None
    if kind is not None:
        raise ConfigError(
            f"scenario file {str(path)!r} is {kind}; allowed: a regular file "
            "(every *.toml of the folder is read)"
        )


def build_scenario(spec: ScenarioFile, base: Config) -> Scenario:
    """``spec`` on the base rig ``base``: the plant that is run and the design model."""
    try:
        config = apply(base, spec.overrides)
        nominal = config if spec.nominal is None else apply(config, spec.nominal)
        if spec.mode_error is not None:
            config = config.with_values(
                "plant", ks_ms=config.plant.ks_ms * (1 + spec.mode_error) ** 2
            )
        if config.scan.pattern == "raster":
            duration = max(config.simulation.duration, job_duration(config) + raster_tail(config))
            config = config.with_values("simulation", duration=duration)
            nominal = nominal.with_values("simulation", duration=duration)
    except (ConfigError, ParameterError) as exc:
        raise _refuse(spec.path, str(exc)) from None
    except ScanvibError as exc:  # pragma: no cover - every rule raises one of the two above
        raise _refuse(spec.path, str(exc)) from None
    raster = config.scan.pattern == "raster"
    distance = None if raster else config.reference.speed * config.simulation.duration / 2.0
    return Scenario(spec.name, spec.description, config, nominal, distance)


def load_suite(
    base: Config | None = None,
    folder: str | Path | None = None,
    only: Iterable[str] | None = None,
) -> list[Scenario]:
    """The suite's scenarios on ``base`` (default: :func:`suite_base`), in suite order.

    ``folder``: a user folder of scenario files (``--scenarios DIR``); ``only``:
    the names to keep (an unknown name is refused with the allowed ones).

    Examples
    --------
    >>> mode = load_suite(only=["mode_-20"])[0]
    >>> round(mode.config.plant.ks_ms / mode.nominal.plant.ks_ms, 12)
    0.64
    """
    specs = read_scenarios(folder)
    known = [s.name for s in specs]
    for name in only or []:
        if name not in known:
            raise ParameterError(f"scenario {name!r} is unknown; allowed: {', '.join(known)}")
    keep = set(only or known)
    rig = suite_base() if base is None else base
    return [build_scenario(s, rig) for s in specs if s.name in keep]
