"""Speed reference of Eq. (10) against closed-form step responses."""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.config.params import Config
from scanvib.sim.simulate import simulate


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


@pytest.mark.parametrize("xi", [0.3, 1.0, 2.5])
def test_reference_states_match_closed_form(paper: Config, xi: float) -> None:
    config = paper.with_values("reference", xi=xi, omega=7.0, speed=0.06)
    result = simulate(config.with_values("simulation", duration=2.0))
    v, a = analytic_step(result.t, 7.0, xi, 0.06)
    assert np.max(np.abs(result["ref_vel"] - v)) < 1e-10
    assert np.max(np.abs(result["ref_acc"] - a)) < 1e-9


@pytest.mark.parametrize("xi", [0.3, 1.0, 2.5])
def test_reference_has_unit_dc_gain(paper: Config, xi: float) -> None:
    config = paper.with_values("reference", xi=xi, omega=7.0, speed=0.06)
    result = simulate(config.with_values("simulation", duration=20.0, save_every=100))
    assert result["ref_vel"][-1] == pytest.approx(0.06, rel=1e-9)
    assert abs(result["ref_acc"][-1]) < 1e-9
