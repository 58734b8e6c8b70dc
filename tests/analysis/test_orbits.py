"""The orbit search's integrators reproduce the simulator; its seed is the steady scan."""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.analysis.orbits import (
    continuous_chunk,
    search_orbit,
    seed_state,
)
from scanvib.config.params import PRESETS
from scanvib.model.loop import COLUMNS, N_STATES, initial_state, pack, rhs
from scanvib.sim.simulate import simulate

PAPER = PRESETS["paper"]


def _from_rest_trace(config, seconds: float) -> tuple[np.ndarray, float]:
    """(e, g, x̃_s) per step of the search's own integrator from the simulator's start."""
    from scanvib.analysis import orbits

    y = initial_state(pack(config)).copy()
    step, dt = orbits._stepper(config, y)  # the search's stepper (same module under test)
    trace = np.empty((round(seconds / dt), 3))
    assert step(trace)
    return trace, dt


@pytest.mark.parametrize("rate", [0.0, 1000.0])
def test_the_search_integrates_the_simulators_loop(rate: float) -> None:
    """From rest, the search's integrator and ``simulate`` give the same e and x̃_s."""
    config = PAPER.with_values("controller", sample_rate=rate).with_values(
        "simulation", duration=2.0, window_start=1.0
    )
    trace, dt = _from_rest_trace(config, 2.0)
    data = simulate(config).data
    col = {name: i for i, name in enumerate(COLUMNS)}
    n = trace.shape[0]
    t = data[1 : n + 1, col["t"]]
    np.testing.assert_allclose(t, dt * np.arange(1, n + 1), atol=1e-9)
    e_sim = data[1 : n + 1, col["drive_vel"]] - data[1 : n + 1, col["ref_vel"]]
    if rate == 0.0:  # the continuous rows hold v_td at the row; sampled rows the held one
        np.testing.assert_allclose(trace[:, 0], e_sim, atol=1e-12)
    np.testing.assert_allclose(trace[:, 2], data[1 : n + 1, col["rel_pos"]], atol=1e-12)
    ks, cs = config.plant.ks_ms, config.plant.cs_ms
    g = -ks * data[1 : n + 1, col["rel_pos"]] - cs * data[1 : n + 1, col["rel_vel"]]
    np.testing.assert_allclose(trace[:, 1], g, atol=1e-9)


@pytest.mark.parametrize("kind", ["paper", "passive"])
def test_the_seed_without_deviation_is_an_equilibrium_of_the_loop(kind: str) -> None:
    config = PAPER.with_values("controller", kind=kind)
    y = seed_state(config, np.zeros(6 if kind == "paper" else 3))
    dy = np.empty(N_STATES)
    rhs(y, pack(config), dy)
    np.testing.assert_allclose(dy[1:], 0.0, atol=1e-12)  # all but x_t, which moves at ẋ_t
    # Eq. (17) without integral action: (c_t/m_t)(V_d + e) = −β e.
    ct, beta, vd = config.plant.ct_mt, config.controller.beta, config.reference.speed
    expected = vd if kind == "passive" else vd * beta / (beta + ct)
    assert y[1] == pytest.approx(expected, rel=1e-12)


def test_a_kicked_passive_head_keeps_no_cycle_in_the_speed_error() -> None:
    """Without feedback the drive never feels the head: e stays 0 whatever the strip does."""
    passive = PAPER.with_values("controller", kind="passive")
    trace = np.empty((20_000, 3))
    y = seed_state(passive)
    assert continuous_chunk(y, pack(passive), 1e-4, trace)
    assert np.ptp(trace[:, 0]) < 1e-12 and np.ptp(trace[:, 1]) > passive.plant.d
    r = search_orbit(passive, seed_state(passive), max_duration=8.0, floor=2.5e-4)
    assert not r.sustained and not r.diverged


def test_a_diverging_orbit_is_no_cycle() -> None:
    """An RK4 step far too long for the strip mode blows up: reported, not a cycle."""
    config = PAPER.with_values("simulation", dt=0.05, duration=10.0)
    r = search_orbit(config, seed_state(config), max_duration=8.0)
    assert r.diverged and not r.sustained
