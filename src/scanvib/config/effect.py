"""Which settings take effect: one table of rules, used to refuse ignored settings.

Many fields matter only under a switch: the sensor model only when
``sensors.enabled``, α, β and T only for ``controller.kind = 'paper'``, the
sine amplitude only for ``surface.profile = 'sine'``, and so on. A user who
sets such a field while its switch is off would otherwise get a run that
silently ignores it. :data:`RULES` lists every such dependency once;
:func:`inert_keys` evaluates them on a configuration and
:func:`check_settings` refuses any key the user set (explicitly, or to a
value other than the base's) that cannot take effect, naming the switch
that would make it count.

The same table decides what :func:`effective_dict` (and so ``scanvib config``
and every provenance record) shows: the keys that take effect, so a saved
configuration never carries a value that was not used.

Examples
--------
>>> from scanvib.config.params import Config
>>> from scanvib.config.effect import inert_keys
>>> "controller.passive_input" in inert_keys(Config())
True
>>> "controller.beta" in inert_keys(Config().with_values("controller", kind="passive"))
True
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass
from typing import Any

from scanvib.config.params import SECTIONS, Config
from scanvib.config.sensor_limits import stuck_threshold
from scanvib.config.validation import MATCHED
from scanvib.errors import ParameterError

__all__ = ["RULES", "Rule", "check_settings", "effective_dict", "inert_keys"]


@dataclass(frozen=True)
class Rule:
    """Fields that take effect only while ``applies(config)`` holds.

    Attributes
    ----------
    keys : tuple of str
        The dependent fields, as ``section.key``.
    applies : callable
        ``applies(config) -> bool``.
    switch : str
        What the user must set for the fields to count (for the message).
    shows : tuple of str
        The switch fields whose values say why the rule does not apply (the
        message's "while ..." part).
    """

    keys: tuple[str, ...]
    applies: Callable[[Config], bool]
    switch: str
    shows: tuple[str, ...]


def _keys(section: str, *names: str) -> tuple[str, ...]:
    return tuple(f"{section}.{n}" for n in names)


def _sampled(c: Config) -> bool:
    return c.controller.sample_rate > 0


def _monitored(c: Config) -> bool:
    """The sampled controller reads sensors (a passive design reads none)."""
    return _sampled(c) and c.controller.kind != "passive"


def _stuck_can_work(c: Config) -> bool:
    """The stuck-reading check can tell a stuck sensor from a normal one (noisy readings)."""
    stuck = max(1, c.controller.stuck_samples)
    return stuck_threshold(c.sensors, c.controller.sample_rate, stuck) > 0


def _friction(*laws: str) -> Callable[[Config], bool]:
    return lambda c: not c.plant.linear and c.plant.friction in laws


def _profile(*kinds: str) -> Callable[[Config], bool]:
    return lambda c: c.surface.profile in kinds


_SENSOR_KEYS = tuple(
    f"sensors.{name}"
    for name in SECTIONS["sensors"].__dataclass_fields__  # type: ignore[attr-defined]
    if name not in ("enabled", "seed", "calibration_time")
)

_PLANT = ("plant.linear", "plant.friction")
_SURFACE = ("surface.profile",)
_FAULTS = ("faults.kind",)

#: Every dependency of a field on a switch.
RULES: tuple[Rule, ...] = (
    Rule(_SENSOR_KEYS, lambda c: c.sensors.enabled, "sensors.enabled = true", ("sensors.enabled",)),
    Rule(
        ("sensors.seed",),
        lambda c: (
            c.sensors.enabled and (c.sensors.drive_acc_noise > 0 or c.sensors.head_acc_noise > 0)
        ),
        "sensors.enabled = true with a noise density > 0",
        ("sensors.enabled", "sensors.drive_acc_noise", "sensors.head_acc_noise"),
    ),
    Rule(
        ("sensors.calibration_time",),
        lambda c: c.sensors.enabled and c.sensors.calibrate_bias,
        "sensors.enabled = true and sensors.calibrate_bias = true",
        ("sensors.enabled", "sensors.calibrate_bias"),
    ),
    Rule(
        _keys("controller", "alpha", "beta", "T", "feedforward"),
        lambda c: c.controller.kind == "paper",
        "controller.kind = 'paper'",
        ("controller.kind",),
    ),
    Rule(
        tuple(f"design.{name}" for name in SECTIONS["design"].__dataclass_fields__),  # type: ignore[attr-defined]
        lambda c: c.controller.kind == "rig",
        "controller.kind = 'rig'",
        ("controller.kind",),
    ),
    Rule(
        ("controller.passive_input",),
        lambda c: c.controller.kind == "passive",
        "controller.kind = 'passive'",
        ("controller.kind",),
    ),
    Rule(
        _keys("controller", "delay", "spike_threshold", "recover_samples", "offset_tracking"),
        _monitored,
        "controller.sample_rate > 0 with controller.kind = 'paper'",
        ("controller.sample_rate", "controller.kind"),
    ),
    Rule(
        ("controller.stuck_samples",),
        lambda c: _monitored(c) and _stuck_can_work(c),
        "controller.sample_rate > 0, sensors.enabled = true and accelerometer noise well above "
        "the lsb (exact repeats of quiet readings are normal, not a stuck sensor)",
        ("controller.sample_rate", "controller.kind", "sensors.enabled"),
    ),
    Rule(
        ("simulation.solver",),
        lambda c: not _sampled(c),
        "controller.sample_rate = 0",
        ("controller.sample_rate",),
    ),
    Rule(
        ("simulation.reference_rtol",),
        lambda c: not _sampled(c) and c.simulation.solver == "reference",
        "simulation.solver = 'reference'",
        ("controller.sample_rate", "simulation.solver"),
    ),
    Rule(
        ("actuator.anti_windup",),
        lambda c: math.isfinite(c.actuator.u_max) or math.isfinite(c.actuator.rate_max),
        "a finite actuator.u_max or actuator.rate_max",
        ("actuator.u_max", "actuator.rate_max"),
    ),
    Rule(
        ("plant.friction",), lambda c: not c.plant.linear, "plant.linear = false", ("plant.linear",)
    ),
    Rule(
        ("plant.d",),
        _friction("deadzone"),
        "plant.linear = false, plant.friction = 'deadzone'",
        _PLANT,
    ),
    Rule(
        _keys("plant", "friction_static", "friction_coulomb", "stick_velocity"),
        _friction("coulomb", "viscous_coulomb"),
        "plant.linear = false, plant.friction = 'coulomb' or 'viscous_coulomb'",
        _PLANT,
    ),
    Rule(
        ("plant.friction_viscous",),
        _friction("viscous_coulomb"),
        "plant.linear = false, plant.friction = 'viscous_coulomb'",
        _PLANT,
    ),
    Rule(
        _keys("surface", "normal_load", "length"),
        lambda c: c.surface.profile != "none",
        "surface.profile other than 'none'",
        _SURFACE,
    ),
    Rule(
        _keys("surface", "amplitude", "wavelength"),
        _profile("sine"),
        "surface.profile = 'sine'",
        _SURFACE,
    ),
    Rule(
        _keys("surface", "rms", "correlation_length", "seed"),
        _profile("random"),
        "surface.profile = 'random'",
        _SURFACE,
    ),
    Rule(
        _keys("surface", "bump_height", "bump_width", "bump_spacing", "step_height"),
        _profile("bumps"),
        "surface.profile = 'bumps'",
        _SURFACE,
    ),
    Rule(("surface.file",), _profile("file"), "surface.profile = 'file'", _SURFACE),
    Rule(
        _keys("scan", "lines", "line_length", "dwell", "return_speed"),
        lambda c: c.scan.pattern == "raster",
        "scan.pattern = 'raster'",
        ("scan.pattern",),
    ),
    Rule(
        _keys("faults", "signal", "start"),
        lambda c: c.faults.kind != "none",
        "faults.kind other than 'none'",
        _FAULTS,
    ),
    Rule(
        ("faults.duration",),
        lambda c: c.faults.kind not in ("none", "spike"),
        "faults.kind = 'dropout', 'nan' or 'stuck' (a spike lasts one sample)",
        _FAULTS,
    ),
    Rule(
        ("faults.magnitude",), lambda c: c.faults.kind == "spike", "faults.kind = 'spike'", _FAULTS
    ),
)


def _inert_rules(config: Config) -> dict[str, Rule]:
    """``section.key`` → the (first) rule that makes it take no effect in ``config``."""
    out: dict[str, Rule] = {}
    for rule in RULES:
        if not rule.applies(config):
            for key in rule.keys:
                out.setdefault(key, rule)
    return out


def inert_keys(config: Config) -> dict[str, str]:
    """The fields that take no effect in ``config``: ``section.key`` → the switch they need."""
    return {key: rule.switch for key, rule in _inert_rules(config).items()}


def _value(config: Config, key: str) -> Any:
    section, name = key.split(".")
    return getattr(getattr(config, section), name)


def _shown(value: Any) -> str:
    """A value as the user would write it in TOML."""
    if value is None:
        value = MATCHED
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)


def check_settings(
    config: Config,
    explicit: Iterable[str],
    *,
    fixed: Collection[str] = (),
    fixed_why: str = "",
    runs: Iterable[Config] = (),
) -> None:
    """Refuse a setting the user made that cannot take effect.

    Parameters
    ----------
    config : Config
        The assembled configuration.
    explicit : iterable of str
        The ``section.key`` the user set (flags, overrides, and file keys whose
        value differs from the base's).
    fixed : collection of str
        Keys that the command sets itself (e.g. the paper study's βs); a user
        setting of one of them is refused too.
    fixed_why : str
        Why those keys are fixed, for the message.
    runs : iterable of Config
        The configurations a study or sweep actually runs on ``config``; a key
        counts if it takes effect in any of them (``scan.lines`` counts for a
        comparison whose raster scenario uses it). Empty: ``config`` is the run.

    Raises
    ------
    ParameterError
        Naming the key, its value and the switch that would make it count.
    """
    inert = _inert_rules(config)
    for run in runs:
        inert = {k: v for k, v in inert.items() if k in _inert_rules(run)}
    for key in sorted(set(explicit)):
        if key in fixed:
            raise ParameterError(
                f"{key} = {_shown(_value(config, key))} has no effect here: {fixed_why}; "
                f"allowed: leave {key} unset"
            )
        if key in inert:
            rule = inert[key]
            state = ", ".join(f"{k} = {_shown(_value(config, k))}" for k in rule.shows)
            raise ParameterError(
                f"{key} = {_shown(_value(config, key))} has no effect while {state}; allowed: "
                f"set {rule.switch} to make it count, or leave {key} unset"
            )


def effective_dict(config: Config) -> dict[str, dict[str, Any]]:
    """``config.to_dict()`` without the fields that take no effect (see :data:`RULES`).

    A section none of whose fields takes effect (``[design]`` unless
    ``controller.kind = 'rig'``) is left out.
    """
    inert = inert_keys(config)
    full = config.to_dict()
    kept = {
        section: {k: v for k, v in entries.items() if f"{section}.{k}" not in inert}
        for section, entries in full.items()
    }
    return {section: entries for section, entries in kept.items() if entries}
