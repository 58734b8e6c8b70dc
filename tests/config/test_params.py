"""Parameter dataclasses: validation, immutability and derived values."""

from __future__ import annotations

import dataclasses
import math

import pytest

from scanvib.config.params import (
    PRESETS,
    Config,
    ControllerParams,
    PlantParams,
    ReferenceParams,
    SimulationParams,
)
from scanvib.errors import ParameterError, ScanvibError


def test_paper_preset_is_table_2_and_section_4(paper: Config) -> None:
    p, c, r = paper.plant, paper.controller, paper.reference
    assert (p.bt_mt, p.ct_mt, p.ks_ms, p.cs_ms, p.d) == (0.55, 0.55, 2518.0, 1.88, 0.9)
    assert (c.alpha, c.beta, c.T) == (60.0, 160.0, 0.1)
    assert (r.omega, r.xi, r.speed) == (11.0, 1.0, 0.05)
    assert paper.simulation.duration == 3.0
    assert c.feedforward is False and c.kind == "paper"


def test_parameters_are_frozen(paper: Config) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper.controller.beta = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("cls", "field", "value"),
    [
        (ControllerParams, "beta", 0.0),
        (ControllerParams, "beta", -3.0),
        (ControllerParams, "T", 0.0),
        (ControllerParams, "alpha", -1.0),
        (ReferenceParams, "omega", 0.0),
        (ReferenceParams, "xi", -0.1),
        (ReferenceParams, "speed", math.nan),
        (PlantParams, "ks_ms", math.inf),
        (PlantParams, "d", -0.1),
        (SimulationParams, "dt", 0.0),
    ],
)
def test_out_of_range_values_are_refused(cls: type, field: str, value: float) -> None:
    with pytest.raises(ParameterError) as info:
        cls(**{field: value})
    message = str(info.value)
    assert f"{cls.SECTION}.{field}" in message and "allowed" in message
    assert "\n" not in message


def test_error_hierarchy_is_rooted_in_value_error() -> None:
    assert issubclass(ParameterError, ScanvibError) and issubclass(ScanvibError, ValueError)


def test_strings_are_parsed_and_garbage_refused() -> None:
    assert ControllerParams(beta="12.5").beta == 12.5  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="not a number"):
        ControllerParams(beta="abc")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="allowed: paper, passive"):
        ControllerParams(kind="pid")
    with pytest.raises(ParameterError, match="true or false"):
        PlantParams(linear=3)  # type: ignore[arg-type]


def test_step_longer_than_duration_is_refused() -> None:
    with pytest.raises(ParameterError, match=r"simulation\.dt"):
        SimulationParams(duration=1.0, dt=2.0)
    with pytest.raises(ParameterError, match=r"simulation\.window_start"):
        SimulationParams(duration=1.0, window_start=1.0)
    with pytest.raises(ParameterError, match=r"save_every"):
        SimulationParams(save_every=2.5)  # type: ignore[arg-type]


def test_passive_input_default_is_velocity_matched(paper: Config) -> None:
    p = paper.plant
    assert paper.passive_input == pytest.approx(p.ct_mt / p.bt_mt * paper.reference.speed)
    literal = paper.with_values("controller", passive_input=29.2)
    assert literal.passive_input == 29.2
    assert paper.to_dict()["controller"]["passive_input"] == "matched"


def test_n_steps_rounds_duration_over_dt() -> None:
    assert SimulationParams(duration=3.0, dt=5e-4).n_steps == 6000
    assert SimulationParams(duration=1.0, dt=0.3, window_start=0.0).n_steps == 3


def test_presets_validate() -> None:
    for config in PRESETS.values():
        assert Config(**{k: getattr(config, k) for k in config.to_dict()}) == config


def test_integer_fields_keep_large_values_exactly() -> None:
    """An integer above 2**53 is not rounded through a float (the noise seed takes 64 bits)."""
    from scanvib.config.params import PRESETS
    from scanvib.config.sources import apply

    top = 2**63 - 1
    assert PRESETS["mems"].with_values("sensors", seed=top).sensors.seed == top
    assert apply(PRESETS["mems"], {"sensors": {"seed": str(top)}}).sensors.seed == top
    with pytest.raises(ParameterError, match=r"sensors\.seed = 9223372036854775808 .* <= 9223"):
        PRESETS["mems"].with_values("sensors", seed=top + 1)
    with pytest.raises(ParameterError, match=r"sensors\.seed = 2\.5 is out of range"):
        PRESETS["mems"].with_values("sensors", seed=2.5)
