"""The export's test run for a finite u_max (issue 23: what the mutation run of room
``export`` found untested): scaled up to reach u_max, or refused with one message.

The expected numbers come from the rule the module documents: the states of the loop
scale with the speed command, so the run is scaled by 2 u_max / peak|u| of the plain
vector run, and a u_max is reachable while 0.5 peak bound / max|state| >= u_max.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from scanvib.config.params import PRESETS, Config
from scanvib.errors import ParameterError
from scanvib.export.c import make_vectors, vector_scenario
from scanvib.sim.simulate import simulate

STATES = ("drive_pos", "drive_vel", "rel_pos", "rel_vel")


@pytest.fixture(scope="module")
def config() -> Config:
    return (
        PRESETS["mems"]
        .with_values("simulation", duration=0.5, window_start=0.2)
        .with_values("controller", sample_rate=1000.0)
    )


@pytest.fixture(scope="module")
def plain(config: Config) -> tuple[float, float]:
    """Peak |u| and largest |plant state| of the unscaled vector run."""
    result = simulate(vector_scenario(config))
    u = np.asarray(result.samples)[:, -1]
    return float(np.max(np.abs(u))), max(float(np.max(np.abs(result[n]))) for n in STATES)


def test_a_u_max_the_run_does_not_reach_scales_its_speed(
    config: Config, plain: tuple[float, float]
) -> None:
    peak, _ = plain
    u_max = 3.0 * peak
    v = make_vectors(config.with_values("actuator", u_max=u_max))
    speed = config.reference.speed * 2.0 * u_max / peak
    assert v.notes == (f"the test run commands {speed:.4g} m/s to reach u_max = {u_max:g}",)
    assert v.scenario.reference.speed == pytest.approx(speed, rel=1e-12)
    assert v.config.actuator.u_max == u_max and v.config.reference.speed == config.reference.speed
    u = v.data[:, 5]
    assert np.all(np.abs(u) <= u_max) and v.summary["saturated"] > 0
    assert v.summary["saturated"] == int(np.count_nonzero(np.abs(u) == u_max))
    assert v.summary["peak_abs_u"] == u_max


def test_a_u_max_past_the_bound_is_refused_naming_it(
    config: Config, plain: tuple[float, float]
) -> None:
    peak, states = plain
    u_max, bound = 1e8, config.simulation.divergence_bound
    speed = config.reference.speed * 2.0 * u_max / peak
    reach = 0.5 * peak * bound / states
    assert reach < u_max  # the case: the scaled run would leave the bound
    with pytest.raises(ParameterError) as info:
        make_vectors(config.with_values("actuator", u_max=u_max))
    assert str(info.value) == (
        f"actuator.u_max = 1e+08 cannot be reached by the export's test run: its speed "
        f"command would have to be {speed:.3g} m/s, at which it would leave the bound; "
        f"allowed: actuator.u_max <= about {reach:.2g} (the test run scaled up stays within "
        "simulation.divergence_bound), or inf (the export then picks half the test run's "
        "peak |u|)"
    )


def test_a_scaled_run_that_diverges_is_refused_as_unreachable(
    config: Config, plain: tuple[float, float]
) -> None:
    peak, states = plain
    u_max = 1e7
    assert u_max <= 0.5 * peak * config.simulation.divergence_bound / states  # within reach
    with pytest.raises(ParameterError) as info:
        make_vectors(config.with_values("actuator", u_max=u_max))
    message = str(info.value)
    speed = config.reference.speed * 2.0 * u_max / peak
    assert re.fullmatch(
        rf"actuator\.u_max = 1e\+07 cannot be reached by the export's test run: its speed "
        rf"command would have to be {re.escape(f'{speed:.3g}')} m/s, at which it diverges "
        r"\(simulation diverged at t = [^)]+\([^)]+\)\); allowed: actuator\.u_max <= about "
        r"\S+ \(the test run scaled up stays within simulation\.divergence_bound\), or inf "
        r"\(the export then picks half the test run's peak \|u\|\)",
        message,
    ), message
    assert info.value.__suppress_context__  # one error, not a chain


def test_a_passive_design_is_not_scaled() -> None:
    """A passive controller's u is its fixed input: no speed makes it reach u_max."""
    config = (
        PRESETS["mems"]
        .with_values("simulation", duration=0.3, window_start=0.1)
        .with_values("controller", kind="passive", sample_rate=1000.0)
    )
    v = make_vectors(config.with_values("actuator", u_max=50.0))
    assert v.notes == ()
    assert v.scenario.reference.speed == config.reference.speed


def test_an_infinite_u_max_is_half_the_peak_to_two_digits(
    config: Config, plain: tuple[float, float]
) -> None:
    peak, _ = plain
    assert config.actuator.u_max == np.inf
    v = make_vectors(config)
    u_max = float(f"{0.5 * peak:.2g}")
    assert v.config.actuator.u_max == u_max == v.scenario.actuator.u_max
    assert v.notes == (
        f"actuator.u_max was inf: exported with u_max = {u_max:g}, half the test run's peak "
        f"|u| {peak:.3g} (set it: --set actuator.u_max=U)",
    )
    u = v.data[:, 5]
    assert np.max(np.abs(u)) == u_max and v.summary["saturated"] > 0
    assert np.array_equal(v.data[:, 7], np.abs(u) == u_max)
