"""Which settings take effect, and the words of a refusal, rule by rule (issue 23).

Mutation testing of the config room left alive: a sampled controller below 1 Hz
taken for a continuous one, a passive design's monitor keys accepted, a stuck
threshold of one sample refused, ``true``/``false`` and ``'matched'`` misspelt
in a refusal, and a study's runs ignored. Each test sets one key on a
configuration and checks that it is accepted, or refused with the line that
names the key, its value, the switches that hold it back and how to make it count.
"""

from __future__ import annotations

import pytest

from scanvib.config.effect import check_settings
from scanvib.config.params import PRESETS
from scanvib.errors import ParameterError

PAPER, MEMS = PRESETS["paper"], PRESETS["mems"]


def refusal(config: object, *keys: str, **kwargs: object) -> str:
    with pytest.raises(ParameterError) as caught:
        check_settings(config, keys, **kwargs)  # type: ignore[arg-type]
    return str(caught.value)


def no_effect(key: str, value: str, state: str, switch: str) -> str:
    return (
        f"{key} = {value} has no effect while {state}; allowed: set {switch} to make it "
        f"count, or leave {key} unset"
    )


def test_values_are_shown_as_toml_writes_them() -> None:
    assert refusal(PAPER, "controller.passive_input") == no_effect(
        "controller.passive_input", "'matched'", "controller.kind = 'paper'",
        "controller.kind = 'passive'",
    )  # fmt: skip
    passive = PAPER.with_values("controller", kind="passive")
    for value, shown in ((True, "true"), (False, "false")):
        config = passive.with_values("controller", feedforward=value)
        assert refusal(config, "controller.feedforward") == no_effect(
            "controller.feedforward", shown, "controller.kind = 'passive'",
            "controller.kind = 'paper'",
        )  # fmt: skip


def test_every_switch_is_shown() -> None:
    off = MEMS.with_values("sensors", enabled=False)
    assert refusal(off, "sensors.calibration_time") == no_effect(
        "sensors.calibration_time", "0.5", "sensors.enabled = false, sensors.calibrate_bias = true",
        "sensors.enabled = true and sensors.calibrate_bias = true",
    )  # fmt: skip


MONITOR = "controller.sample_rate > 0 with controller.kind = 'paper'"


def test_the_monitor_keys_count_for_a_sampled_controller_that_reads_sensors() -> None:
    check_settings(MEMS, ["controller.delay"])
    check_settings(MEMS.with_values("controller", sample_rate=0.5), ["controller.delay"])
    passive = MEMS.with_values("controller", kind="passive")
    assert refusal(passive, "controller.delay") == no_effect(
        "controller.delay", "false", "controller.sample_rate = 1000, controller.kind = 'passive'",
        MONITOR,
    )  # fmt: skip
    assert refusal(PAPER, "controller.delay") == no_effect(
        "controller.delay", "false", "controller.sample_rate = 0, controller.kind = 'paper'",
        MONITOR,
    )  # fmt: skip


def test_the_solver_counts_below_one_hertz_only_if_continuous() -> None:
    check_settings(PAPER, ["simulation.solver"])
    slow = PAPER.with_values("controller", sample_rate=0.5)
    assert refusal(slow, "simulation.solver") == no_effect(
        "simulation.solver", "'rk4'", "controller.sample_rate = 0.5", "controller.sample_rate = 0"
    )


def test_the_stuck_check_counts_where_it_can_tell_a_stuck_sensor() -> None:
    exact = MEMS.with_values("sensors", drive_acc_lsb=0.0, head_acc_lsb=0.0)
    check_settings(exact.with_values("controller", stuck_samples=1), ["controller.stuck_samples"])
    check_settings(MEMS.with_values("controller", stuck_samples=0), ["controller.stuck_samples"])
    coarse = MEMS.with_values("sensors", drive_acc_lsb=10.0, head_acc_lsb=10.0)  # quiet readings
    text = refusal(coarse, "controller.stuck_samples")
    assert text.startswith(
        "controller.stuck_samples = 25 has no effect while controller.sample_rate = 1000, "
        "controller.kind = 'paper', sensors.enabled = true; allowed: set "
        "controller.sample_rate > 0, sensors.enabled = true and accelerometer noise well above"
    )


def test_a_key_counts_if_it_takes_effect_in_any_run_of_the_study() -> None:
    passive = PAPER.with_values("controller", kind="passive")
    check_settings(PAPER, ["controller.passive_input"], runs=[PAPER, passive])
    assert refusal(PAPER, "controller.passive_input", runs=[PAPER]).startswith(
        "controller.passive_input = 'matched' has no effect while controller.kind = 'paper'"
    )


def test_a_key_the_command_sets_is_refused_with_the_reason() -> None:
    why = "the paper study sets it for each of its runs"
    assert refusal(PAPER, "controller.beta", fixed={"controller.beta"}, fixed_why=why) == (
        f"controller.beta = 160 has no effect here: {why}; allowed: leave controller.beta unset"
    )
    check_settings(PAPER, ["controller.alpha"], fixed={"controller.beta"}, fixed_why=why)


def test_the_first_key_in_order_is_named() -> None:
    text = refusal(PAPER, "controller.passive_input", "controller.delay")
    assert text.startswith("controller.delay = false")  # sorted: delay before passive_input


@pytest.mark.parametrize(
    ("linear", "friction", "key", "counts"),
    [
        (False, "deadzone", "plant.d", True),
        (False, "coulomb", "plant.d", False),
        (True, "deadzone", "plant.d", False),
        (False, "coulomb", "plant.friction_static", True),
        (False, "viscous_coulomb", "plant.friction_static", True),
        (False, "deadzone", "plant.friction_static", False),
        (False, "viscous_coulomb", "plant.friction_viscous", True),
        (False, "coulomb", "plant.friction_viscous", False),
    ],
)
def test_friction_keys_count_for_their_law(
    linear: bool, friction: str, key: str, counts: bool
) -> None:
    config = PAPER.with_values("plant", linear=linear, friction=friction)
    if counts:
        check_settings(config, [key])
    else:
        assert refusal(config, key).startswith(f"{key} = ")


@pytest.mark.parametrize(
    ("profile", "key", "counts"),
    [
        ("sine", "surface.amplitude", True),
        ("random", "surface.amplitude", False),
        ("random", "surface.rms", True),
        ("bumps", "surface.rms", False),
        ("bumps", "surface.bump_height", True),
        ("sine", "surface.normal_load", True),
        ("none", "surface.normal_load", False),
    ],
)
def test_surface_keys_count_for_their_profile(profile: str, key: str, counts: bool) -> None:
    config = MEMS.with_values("surface", profile=profile)
    if counts:
        check_settings(config, [key])
    else:
        assert refusal(config, key).startswith(f"{key} = ")
