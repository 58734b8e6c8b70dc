"""The design page's state: the rig, the user's choices, and the configuration they make.

Nothing here draws or serves; every configuration is built through scanvib's
own configuration path, so a value the page refuses is refused with the
command line's one-line message (:func:`error_line`):

* the rig (:class:`Rig`) is :func:`scanvib.config.sources.assemble` of a preset,
  optionally an uploaded TOML file (at most :data:`MAX_UPLOAD_BYTES`, parsed in memory
  by :func:`scanvib.gateway.reading.parse_toml`, never written or executed) and the command
  line's flags, over the long-scan suite's base rig (:data:`scanvib.suite.SUITE_BASE`),
  as ``scanvib tune`` and ``scanvib compare`` build theirs;
* the choices (:class:`Choice`: controller kind, α, β, T, the ``[design]``
  weights, sample rate, sensors, scenario, duration) go on top of it through
  :func:`scanvib.config.sources.apply`, the scenario through
  :func:`scanvib.suite.build_scenario`;
* :func:`compose` gives the configuration that runs (:class:`Composed`):
  ``scanvib simulate --config`` of its TOML (:func:`design_toml`) runs the same.

Examples
--------
>>> rig = rig_from_preset("mems")
>>> done = compose(rig, Choice.of(rig.config))
>>> done.config.controller.kind, done.config.controller.sample_rate, done.scenario.name
('paper', 1000.0, 'flat')
>>> compose(rig, Choice.of(rig.config)._replace(beta=-5.0))
Traceback (most recent call last):
...
scanvib.errors.ParameterError: controller.beta = -5.0 is out of range; allowed: a finite number > 0
"""

from __future__ import annotations

import dataclasses
import functools
import re
from typing import Any, NamedTuple

from scanvib.config.params import MEMS_SENSORS, Config, DesignParams, SensorParams
from scanvib.config.sources import apply, assemble, to_toml
from scanvib.errors import ConfigError, ParameterError
from scanvib.gateway.reading import decode_text, parse_toml
from scanvib.gateway.text import printable
from scanvib.studies.compare import METHODS, Cell, build_cell, method_config
from scanvib.suite import SUITE_BASE, ScenarioFile, build_scenario, read_scenarios
from scanvib.suite import Scenario as Scenario
from scanvib.tuning.design import design_config

__all__ = [
    "KINDS",
    "MAX_UPLOAD_BYTES",
    "OWN_KINDS",
    "SENSOR_PRESETS",
    "Choice",
    "Composed",
    "Rig",
    "compose",
    "design_toml",
    "error_line",
    "rig_from_preset",
    "rig_from_upload",
    "scenario_names",
    "upload_name",
]

#: Largest TOML file the page accepts, bytes (a configuration is a few kB).
MAX_UPLOAD_BYTES = 256 * 1024
#: Controller kinds of the configuration itself (``controller.kind``; ``simulate`` runs them).
OWN_KINDS = ("paper", "rig", "passive")
#: Every kind the page offers: its own, then the other methods of ``scanvib compare``.
KINDS = (*OWN_KINDS, *(m for m in METHODS if m not in OWN_KINDS))
#: Sensor presets: as the rig's configuration says, the ``mems`` parts, or ideal sensors.
SENSOR_PRESETS: dict[str, dict[str, Any] | None] = {
    "rig": None,
    "mems": MEMS_SENSORS.to_dict(),
    "ideal": SensorParams().to_dict(),
}


def error_line(exc: Exception) -> str:
    """The command line's one-line message of a scanvib error (``scanvib: error: ...``).

    Examples
    --------
    >>> error_line(ParameterError("controller.beta = -1.0 is out of range"))
    'scanvib: error: controller.beta = -1.0 is out of range'
    """
    return f"scanvib: error: {exc}"


@dataclasses.dataclass(frozen=True)
class Rig:
    """The rig the page designs for.

    Attributes
    ----------
    name : str
        Where it came from (``preset mems``, ``file design.toml``, ``command line``).
    preset : str
        The preset under it.
    config : Config
        The assembled configuration (suite base rig, file, flags).
    """

    name: str
    preset: str
    config: Config


def rig_from_preset(preset: str, config: Config | None = None) -> Rig:
    """The rig of a preset over the suite's base rig (or ``config``, e.g. the command line's).

    Examples
    --------
    >>> rig_from_preset("paper").config.controller.sample_rate
    1000.0
    """
    if config is not None:
        return Rig("command line", preset, config)
    return Rig(f"preset {preset}", preset, assemble(preset, defaults=SUITE_BASE).config)


def upload_name(filename: str) -> str:
    """The name messages give an uploaded file: the last part of the browser's name, control
    characters escaped, at most 80 characters; never used as a path.

    Examples
    --------
    >>> upload_name("C:\\\\Users\\\\me\\\\design.toml"), upload_name("..")
    ('design.toml', 'upload.toml')
    >>> upload_name("a\\x1b.toml")
    'a\\\\x1b.toml'
    """
    last = re.split(r"[/\\]", filename or "")[-1]
    name = printable(last)[:80]
    return "upload.toml" if name.strip(" .") == "" else name


def rig_from_upload(filename: str, data: bytes, preset: str = "mems") -> Rig:
    """The rig of an uploaded TOML file over ``preset`` (size-checked, parsed, never executed).

    The bytes are parsed in memory (:func:`scanvib.gateway.reading.decode_text`, then
    :func:`~scanvib.gateway.reading.parse_toml`: nesting and integer limits); nothing is
    written, and the browser's file name only names the file in messages (:func:`upload_name`).

    Raises
    ------
    ConfigError
        For a file over :data:`MAX_UPLOAD_BYTES`, not UTF-8, malformed, nested too deep,
        or with an unknown section or key (the message names the uploaded file's name).
    ParameterError
        For a value out of range, naming the field.

    Examples
    --------
    >>> rig_from_upload("a.toml", b"[controller]\\nbeta = 120.0\\n").config.controller.beta
    120.0
    >>> rig_from_upload("a.toml", b"[controller\\n")
    Traceback (most recent call last):
    ...
    scanvib.errors.ConfigError: config file 'a.toml' is malformed TOML: ...
    """
    name = upload_name(filename)
    what = f"config file {name!r}"
    if len(data) > MAX_UPLOAD_BYTES:
        raise ConfigError(
            f"{what} is {len(data)} bytes; allowed: a TOML configuration of at "
            f"most {MAX_UPLOAD_BYTES // 1024} kB"
        )
    values = parse_toml(decode_text(data, what=what), what=what)
    for section, entries in values.items():
        if not isinstance(entries, dict):
            raise ConfigError(
                f"{what} has the key {printable(section)[:80]} outside a [section] table; "
                "allowed: [section] tables of keys"
            )
    config = apply(assemble(preset, defaults=SUITE_BASE).config, values)
    return Rig(f"file {name}", preset, config)


@functools.cache
def _scenario_files() -> tuple[ScenarioFile, ...]:
    return tuple(read_scenarios())


def scenario_names() -> list[str]:
    """The long-scan suite's scenarios, in suite order.

    Examples
    --------
    >>> scenario_names()[:3]
    ['flat', 'rough', 'seams']
    """
    return [s.name for s in _scenario_files()]


class Choice(NamedTuple):
    """What the user picked on the page (values as typed: numbers or text, as flags are).

    ``weights`` is ``None`` for the rig controller's weights by ``scanvib design``'s
    rule (:func:`scanvib.tuning.design.design_config` on the scenario's model), or
    the ``[design]`` section to use. ``sensors`` names a :data:`SENSOR_PRESETS` entry.
    """

    kind: str = "paper"
    alpha: Any = 60.0
    beta: Any = 160.0
    T: Any = 0.1
    weights: DesignParams | None = None
    sample_rate: Any = 1000.0
    sensors: str = "rig"
    scenario: str = "flat"
    duration: Any = 30.0

    @classmethod
    def of(cls, config: Config) -> Choice:
        """The choices a configuration stands for (the page's first values)."""
        c = config.controller
        kind = c.kind if c.kind in OWN_KINDS else "paper"
        weights = config.design if kind == "rig" else None
        return cls(kind, c.alpha, c.beta, c.T, weights, c.sample_rate, "rig", "flat",
                   config.simulation.duration)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Composed:
    """A choice made on a rig: what runs, and what it is compared with.

    Attributes
    ----------
    choice : Choice
    base : Config
        The rig with the choices, before the scenario (what ``scanvib compare`` would run on).
    scenario : Scenario
        The scenario with the chosen duration (its plant and its design model).
    config : Config
        The configuration that runs (for a ``compare`` method: that method's).
    passive : Config
        The velocity-matched passive run beside it (``simulate --controller passive``).
    cell : Cell or None
        A ``compare`` method's design and run (:func:`scanvib.studies.compare.build_cell`).
    """

    choice: Choice
    base: Config
    scenario: Scenario
    config: Config
    passive: Config
    cell: Cell | None

    @property
    def own(self) -> bool:
        """Whether the kind is one of the configuration's own (simulate and analyze run it)."""
        return self.choice.kind in OWN_KINDS


def _with_duration(scenario: Scenario, duration: Any) -> Scenario:
    config = apply(scenario.config, {"simulation": {"duration": duration}})
    nominal = apply(scenario.nominal, {"simulation": {"duration": duration}})
    distance = None if scenario.distance is None else (
        config.reference.speed * config.simulation.duration / 2.0
    )  # fmt: skip
    return dataclasses.replace(scenario, config=config, nominal=nominal, distance=distance)


def compose(rig: Rig, choice: Choice) -> Composed:
    """The configuration of ``choice`` on ``rig`` (module docstring), validated.

    Raises
    ------
    ConfigError, ParameterError
        The command line's message for the first bad value, naming the field.
    """
    if choice.kind not in KINDS:
        raise ParameterError(f"controller.kind = {choice.kind!r} is unknown; allowed: "
                             + ", ".join(KINDS))  # fmt: skip
    if choice.sensors not in SENSOR_PRESETS:
        raise ParameterError(f"sensors preset {choice.sensors!r} is unknown; allowed: "
                             + ", ".join(SENSOR_PRESETS))  # fmt: skip
    by_name = {s.name: s for s in _scenario_files()}
    if choice.scenario not in by_name:
        raise ParameterError(
            f"scenario {choice.scenario!r} is unknown; allowed: {', '.join(by_name)}"
        )
    controller = {"alpha": choice.alpha, "beta": choice.beta, "T": choice.T,
                  "sample_rate": choice.sample_rate}  # fmt: skip
    if choice.kind in ("paper", "passive"):
        controller["kind"] = choice.kind
    values: dict[str, dict[str, Any]] = {"controller": controller}
    if (sensors := SENSOR_PRESETS[choice.sensors]) is not None:
        values["sensors"] = sensors
    base = apply(rig.config, values)
    scenario = _with_duration(build_scenario(by_name[choice.scenario], base), choice.duration)
    config, cell = scenario.config, None
    if choice.kind == "rig":
        designed = design_config(scenario.nominal)
        weights = choice.weights or designed.design
        tracker = designed.controller.offset_tracking
        if choice.weights is None and rig.config.controller.kind == "rig":
            weights, tracker = rig.config.design, rig.config.controller.offset_tracking
        config = apply(config, {"controller": {"kind": "rig", "offset_tracking": tracker},
                                "design": weights.to_dict()})  # fmt: skip
    elif choice.kind not in OWN_KINDS:
        cell = build_cell(scenario, choice.kind)
        config = cell.config
    passive = method_config(scenario.config, "passive")
    base = apply(base, {"simulation": {"duration": scenario.config.simulation.duration}})
    return Composed(choice, base, scenario, config, passive, cell)


def design_toml(done: Composed) -> str:
    """The TOML of the design that ``scanvib simulate --config`` takes (the project's writer).

    Raises
    ------
    ParameterError
        For a ``compare`` method (pi, shapers, ...), which is no configuration of its own.

    Examples
    --------
    >>> rig = rig_from_preset("mems")
    >>> "beta = 160.0" in design_toml(compose(rig, Choice.of(rig.config)))
    True
    """
    if not done.own:
        raise ParameterError(
            f"controller.kind = {done.choice.kind!r} is a method of scanvib compare, not a "
            f"configuration; allowed for save design: {', '.join(OWN_KINDS)}"
        )
    return to_toml(done.config)
