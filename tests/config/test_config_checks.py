"""The cross-field checks of a configuration, at their boundaries (issue 23).

Mutation testing of the config room found these checks untested at their edges:
a fault that starts exactly when the run ends, an encoder count exactly at the
spike threshold, each key that needs a sampled controller on its own. Each case
builds the configuration from a preset with one change and checks the verdict
and the one line that names the key, its value and what is allowed.
"""

from __future__ import annotations

import pytest

from scanvib.config.params import PRESETS, Config
from scanvib.errors import ParameterError

SAMPLED = "needs a sampled controller; allowed: controller.sample_rate > 0 (e.g. 1000)"


def refusal(config: Config, section: str, **values: object) -> str:
    with pytest.raises(ParameterError) as caught:
        config.with_values(section, **values)
    return str(caught.value)


@pytest.mark.parametrize(
    ("section", "key", "value"),
    [
        ("sensors", "enabled", True),
        ("surface", "profile", "sine"),
        ("scan", "pattern", "raster"),
        ("faults", "kind", "nan"),
        ("actuator", "u_max", 0.3),
        ("actuator", "rate_max", 50.0),
    ],
)
def test_each_rig_key_alone_needs_a_sampled_controller(
    section: str, key: str, value: object
) -> None:
    paper = PRESETS["paper"]
    assert paper.controller.sample_rate == 0.0  # continuous
    text = refusal(paper, section, **{key: value})
    assert text == f"{section}.{key} = {value!r} {SAMPLED}"
    # The same key on the sampled preset is accepted.
    sampled = paper.with_values("controller", sample_rate=1000.0)
    assert getattr(getattr(sampled.with_values(section, **{key: value}), section), key) == value


def test_the_rig_design_needs_a_sampled_controller() -> None:
    assert refusal(PRESETS["paper"], "controller", kind="rig") == (
        "controller.kind = 'rig' is a sampled design and needs a sampled controller; "
        "allowed: controller.sample_rate > 0 (e.g. 1000)"
    )


def test_a_fault_must_start_before_the_run_ends() -> None:
    mems = PRESETS["mems"].with_values("simulation", duration=2.0)
    ok = mems.with_values("faults", kind="nan", start=1.999)
    assert ok.faults.start == 1.999
    assert refusal(mems, "faults", kind="nan", start=2.0) == (
        "faults.start = 2 s is out of range: the run ends at simulation.duration = 2 s, so "
        "the fault would never act; allowed: faults.start < 2 s"
    )
    assert mems.with_values("faults", kind="none", start=5.0).faults.start == 5.0  # no fault


def test_the_encoder_must_be_finer_than_a_spike() -> None:
    mems = PRESETS["mems"]
    reach = mems.controller.spike_threshold / mems.controller.sample_rate  # 10 / 1000 m/s
    assert reach == 0.01
    fine = mems.with_values("sensors", encoder_resolution=0.0099)
    assert fine.sensors.encoder_resolution == 0.0099
    assert refusal(mems, "sensors", encoder_resolution=0.01) == (
        "sensors.encoder_resolution = 0.01 m/s is too coarse for the fault monitor: one count "
        "step is a spike at controller.spike_threshold = 10 m/s^2 and controller.sample_rate "
        "= 1000 Hz; allowed: < spike_threshold / sample_rate = 0.01 m/s"
    )
    off = mems.with_values("sensors", enabled=False)  # ideal sensors: no encoder counts
    assert off.with_values("sensors", encoder_resolution=0.05).sensors.encoder_resolution == 0.05


def test_the_step_may_equal_the_run_and_the_window_must_start_inside() -> None:
    paper = PRESETS["paper"]
    assert paper.with_values("simulation", dt=0.5, duration=0.5, window_start=0.0).simulation.dt
    assert refusal(paper, "simulation", dt=0.6, duration=0.5, window_start=0.0) == (
        "simulation.dt = 0.6 is out of range; allowed: <= simulation.duration = 0.5"
    )
    assert refusal(paper, "simulation", duration=1.0, window_start=1.0) == (
        "simulation.duration = 1 s leaves no scan window: the metrics window starts at "
        "simulation.window_start = 1 s; allowed: simulation.duration > 1 s, or a "
        "simulation.window_start below 1 s"
    )
    assert paper.with_values("simulation", duration=1.0, window_start=0.999).simulation
