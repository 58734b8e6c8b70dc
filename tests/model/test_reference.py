"""Speed reference of Eq. (10) against closed-form step responses."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from scanvib.config.params import Config
from scanvib.model.reference import reference_jerk
from scanvib.sim.simulate import simulate

#: simulate() runs compiled kernels; without numba (``make mutation``) only the kernel tests run.
needs_jit = pytest.mark.skipif(numba.config.DISABLE_JIT, reason="simulate() needs numba")


def analytic_step(t: np.ndarray, omega: float, xi: float, v: float) -> tuple[np.ndarray, ...]:
    """Step response of ω²/(s² + 2ξωs + ω²) and its derivative, any ξ > 0."""
    if np.isclose(xi, 1.0):
        e = np.exp(-omega * t)
        return v * (1 - (1 + omega * t) * e), v * omega**2 * t * e
    if xi < 1.0:
        wd = omega * np.sqrt(1 - xi**2)
        e = np.exp(-xi * omega * t)
        y = 1 - e * (np.cos(wd * t) + xi / np.sqrt(1 - xi**2) * np.sin(wd * t))
        dy = e * omega / np.sqrt(1 - xi**2) * np.sin(wd * t)
        return v * y, v * dy
    s1 = -omega * (xi - np.sqrt(xi**2 - 1))
    s2 = -omega * (xi + np.sqrt(xi**2 - 1))
    y = 1 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2)
    dy = s1 * s2 * (np.exp(s1 * t) - np.exp(s2 * t)) / (s1 - s2)
    return v * y, v * dy


@needs_jit
@pytest.mark.parametrize("xi", [0.3, 1.0, 2.5])
def test_reference_states_match_closed_form(paper: Config, xi: float) -> None:
    config = paper.with_values("reference", xi=xi, omega=7.0, speed=0.06)
    result = simulate(config.with_values("simulation", duration=2.0))
    v, a = analytic_step(result.t, 7.0, xi, 0.06)
    assert np.max(np.abs(result["ref_vel"] - v)) < 1e-10
    assert np.max(np.abs(result["ref_acc"] - a)) < 1e-9


@needs_jit
@pytest.mark.parametrize("xi", [0.3, 1.0, 2.5])
def test_reference_has_unit_dc_gain(paper: Config, xi: float) -> None:
    config = paper.with_values("reference", xi=xi, omega=7.0, speed=0.06)
    result = simulate(config.with_values("simulation", duration=20.0, save_every=100))
    assert result["ref_vel"][-1] == pytest.approx(0.06, rel=1e-9)
    assert abs(result["ref_acc"][-1]) < 1e-9


def test_reference_jerk_is_eq10_written_out() -> None:
    rng = np.random.default_rng(10)
    for v, a, omega, xi, speed in rng.uniform(0.1, 3.0, size=(20, 5)):
        expected = omega**2 * (speed - v) - 2.0 * xi * omega * a
        assert reference_jerk(v, a, omega, xi, speed) == pytest.approx(expected, rel=1e-14)
    # Each argument enters on its own: at rest on target no jerk, then one at a time.
    assert reference_jerk(0.05, 0.0, 7.0, 0.8, 0.05) == 0.0
    assert reference_jerk(0.0, 0.0, 7.0, 0.8, 0.05) == pytest.approx(49.0 * 0.05)
    assert reference_jerk(0.0, 0.1, 7.0, 0.8, 0.0) == pytest.approx(-2.0 * 0.8 * 7.0 * 0.1)


@pytest.mark.parametrize("xi", [0.3, 1.0, 2.5])
def test_reference_jerk_integrates_to_the_closed_form_step(xi: float) -> None:
    """Classical RK4 (written here) on (v_td, v̇_td)' = (v̇_td, jerk) follows the step response."""
    omega, speed, h, n = 7.0, 0.06, 1e-3, 1500

    def f(y: np.ndarray) -> np.ndarray:
        return np.array([y[1], reference_jerk(y[0], y[1], omega, xi, speed)])

    y, states = np.zeros(2), [np.zeros(2)]
    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        states.append(y)
    v, a = analytic_step(h * np.arange(n + 1), omega, xi, speed)
    got = np.array(states)
    assert np.max(np.abs(got[:, 0] - v)) < 1e-9 * speed / 0.06
    assert np.max(np.abs(got[:, 1] - a)) < 1e-8
