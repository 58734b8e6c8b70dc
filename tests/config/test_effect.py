"""The table of settings that take effect (scanvib.config.effect): honest in both directions.

A key the table calls inert must really leave the run unchanged (bit for bit),
and the configuration builder must refuse a user's setting of it, naming the
switch; where the switch is on, the same setting is accepted.
"""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from scanvib.config.effect import RULES, check_settings, effective_dict, inert_keys
from scanvib.config.params import PRESETS, SECTIONS, Config
from scanvib.config.sources import build
from scanvib.errors import ParameterError
from scanvib.model.loop import COLUMNS
from scanvib.sim.simulate import simulate

SHORT = {"duration": 0.25, "window_start": 0.05}
PLATE = str(Path(__file__).parents[1] / "data" / "plate.csv")


def _base(**sections: dict[str, Any]) -> Config:
    config = PRESETS["paper"].with_values("simulation", **SHORT)
    for section, values in sections.items():
        config = config.with_values(section, **values)
    return config


SAMPLED = {"sample_rate": 1000.0}
#: Configurations that switch the rules on and off between them.
CANDIDATES = {
    "paper": _base(),
    "passive": _base(controller={"kind": "passive"}),
    "linear": _base(plant={"linear": True}),
    "coulomb": _base(plant={"friction": "coulomb"}),
    "viscous": _base(plant={"friction": "viscous_coulomb"}),
    "reference": _base(simulation={"solver": "reference", "reference_rtol": 1e-8}),
    "sampled": _base(controller=SAMPLED),
    "passive_sampled": _base(controller={**SAMPLED, "kind": "passive"}),
    "mems": PRESETS["mems"].with_values("simulation", **SHORT),
    "mems_no_cal": PRESETS["mems"]
    .with_values("simulation", **SHORT)
    .with_values("sensors", calibrate_bias=False),
    "sensors_quiet": _base(controller=SAMPLED, sensors={"enabled": True}),
    "saturated": _base(controller=SAMPLED, actuator={"u_max": 0.3}),
    "sine": _base(controller=SAMPLED, surface={"profile": "sine"}),
    "random": _base(controller=SAMPLED, surface={"profile": "random"}),
    "bumps": _base(controller=SAMPLED, surface={"profile": "bumps"}),
    "file": _base(controller=SAMPLED, surface={"profile": "file", "file": PLATE}),
    "raster": _base(controller=SAMPLED, scan={"pattern": "raster", "line_length": 0.005}),
    "stuck": _base(controller=SAMPLED, faults={"kind": "stuck", "start": 0.1}),
    "rig": _base(controller={**SAMPLED, "kind": "rig"}),
    "spike": _base(controller=SAMPLED, faults={"kind": "spike", "start": 0.1}),
}


def _other_value(section: str, name: str, config: Config) -> Any:
    """A valid value of ``section.name`` other than the one in ``config``."""
    f = {f.name: f for f in fields(SECTIONS[section])}[name]  # type: ignore[arg-type]
    meta, value = f.metadata, getattr(getattr(config, section), name)
    kind = meta["kind"]
    if kind == "bool":
        return not value
    if kind == "choice":
        return next(c for c in meta["choices"] if c != value)
    if kind == "text":
        return PLATE if value != PLATE else "other.csv"
    if kind == "int":
        return int(value) + 3
    if kind == "optional_float":
        return 0.2 if value is None else None
    if math.isinf(value):
        return 7.5
    if meta.get("le") is not None:
        return value / 2
    if value == 0.0:
        return 0.01 if meta.get("gt") is None or meta["gt"] < 0.01 else 2 * meta["gt"]
    return value * 1.5


CASES = [
    (key, off, on)
    for rule in RULES
    for key in rule.keys
    for off in [next((n for n, c in CANDIDATES.items() if not rule.applies(c)), None)]
    for on in [next((n for n, c in CANDIDATES.items() if rule.applies(c)), None)]
]


def test_every_rule_has_a_candidate_that_switches_it() -> None:
    missing = [(key, off, on) for key, off, on in CASES if off is None or on is None]
    assert not missing


@pytest.mark.parametrize(("key", "off", "on"), CASES, ids=[c[0] for c in CASES])
def test_inert_keys_change_nothing(key: str, off: str, on: str) -> None:
    """Changing a key the table calls inert leaves the run bit-identical."""
    section, name = key.split(".")
    config = CANDIDATES[off]
    assert key in inert_keys(config)
    changed = config.with_values(section, **{name: _other_value(section, name, config)})
    a, b = simulate(config), simulate(changed)
    columns = slice(None)
    if key in ("controller.alpha", "controller.T"):
        # A passive run reports x̃̇_t, x̃̈_t through Eq. (17)'s filters (for comparison with
        # the controlled runs); α and T shape only those two diagnostic columns.
        columns = [i for i, c in enumerate(COLUMNS) if c not in ("err_vel", "err_acc")]
    np.testing.assert_array_equal(a.data[:, columns], b.data[:, columns])
    if a.fault is not None:
        np.testing.assert_array_equal(a.fault, b.fault)


@pytest.mark.parametrize(("key", "off", "on"), CASES, ids=[c[0] for c in CASES])
def test_user_setting_refused_while_off_accepted_while_on(key: str, off: str, on: str) -> None:
    section, name = key.split(".")
    for label, expect_refusal in ((off, True), (on, False)):
        config = CANDIDATES[label]
        changed = config.with_values(section, **{name: _other_value(section, name, config)})
        if expect_refusal:
            with pytest.raises(ParameterError, match=rf"^{key} = .* has no effect.*allowed: set"):
                check_settings(changed, {key})
        else:
            check_settings(changed, {key})


def test_effective_dict_drops_exactly_the_inert_keys() -> None:
    for config in CANDIDATES.values():
        eff = effective_dict(config)
        kept = {f"{s}.{k}" for s, entries in eff.items() for k in entries}
        every = {f"{s}.{k}" for s, entries in config.to_dict().items() for k in entries}
        assert kept == every - set(inert_keys(config))


def test_study_keys_are_refused_with_the_reason() -> None:
    with pytest.raises(ParameterError, match=r"controller\.beta = 7 has no effect here: because"):
        check_settings(_base(controller={"beta": 7.0}), {"controller.beta"},
                       fixed={"controller.beta"}, fixed_why="because")  # fmt: skip


def test_preset_values_are_not_user_settings() -> None:
    """The mems preset's sensor values stay when the user switches the sensors off."""
    cfg = build("mems", overrides=["sensors.enabled=false"])
    assert cfg.sensors.head_acc_bias == PRESETS["mems"].sensors.head_acc_bias
    assert "sensors.head_acc_bias" in inert_keys(cfg)
