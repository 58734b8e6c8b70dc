"""The dead zone's describing function and the loop's response seen by it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scanvib.analysis.describing import deadzone_gain, describing_function, loop_response
from scanvib.config.params import PRESETS
from scanvib.errors import ParameterError

PAPER = PRESETS["paper"]
KHZ = 1000.0


def _dead_zone(g: np.ndarray, d: float) -> np.ndarray:
    return np.where(g > d, g - d, np.where(g < -d, g + d, 0.0))


@pytest.mark.parametrize("ratio", [0.5, 1.0, 1.01, 1.3, 2.0, 10.0])
def test_deadzone_gain_is_the_first_harmonic_of_the_dead_zone(ratio: float) -> None:
    d = 0.9
    a = ratio * d
    theta = np.linspace(0.0, 2.0 * np.pi, 200_001)[:-1]
    fourier = 2.0 * np.mean(_dead_zone(a * np.cos(theta), d) * np.cos(theta)) / a
    assert deadzone_gain(a, d) == pytest.approx(fourier, abs=1e-6)


def test_the_passive_loop_seen_by_the_dead_zone_is_the_strip_alone() -> None:
    """Passive: δ → g is −(c_s s + k_s)/(s² + c_s s + k_s) (the drive does not feel the head)."""
    passive = PAPER.with_values("controller", kind="passive")
    w = np.array([0.3, 5.0, 50.0, 400.0])
    s = 1j * w
    ks, cs = PAPER.plant.ks_ms, PAPER.plant.cs_ms
    expected = -(cs * s + ks) / (s**2 + cs * s + ks)
    np.testing.assert_allclose(loop_response(passive, w)["g"], expected, rtol=1e-10)
    assert describing_function(passive) == []


def test_the_sampled_response_tends_to_the_continuous_one() -> None:
    """ZOH sampling shifts the response by O(ωh): 10× faster sampling, 10× smaller shift."""
    w = np.array([1.0, 9.0, 60.0])
    cont = loop_response(PAPER, w)["g"]
    shift = [
        np.max(np.abs(loop_response(PAPER.with_values("controller", sample_rate=f), w)["g"] - cont))
        for f in (1e3, 1e4)
    ]
    assert shift[1] < 0.2 * shift[0] and shift[1] < 2e-3 * np.max(np.abs(cont))
    # A static push on the head is held by the strip: L(0) = −1 in both loops.
    for c in (PAPER, PAPER.with_values("controller", sample_rate=KHZ)):
        assert loop_response(c, np.array([1e-4]))["g"][0] == pytest.approx(-1.0, abs=1e-4)


@pytest.mark.parametrize("rate", [0.0, KHZ])
def test_describing_function_solves_the_harmonic_balance(rate: float) -> None:
    config = PAPER.with_values("controller", sample_rate=rate)
    (s,) = describing_function(config)
    w = np.array([2.0 * math.pi * s.frequency_hz])
    L = loop_response(config, w)["g"][0]
    G = L / (1.0 + L)  # the linear part from f to g
    assert abs(G * deadzone_gain(s.g_amplitude, config.plant.d) - 1.0) < 1e-6
    assert s.stable  # the Nyquist curve crosses upwards: amplitudes above A decay


def test_describing_function_needs_the_dead_zone() -> None:
    for config in (
        PAPER.with_values("plant", linear=True),
        PAPER.with_values("plant", friction="coulomb"),
    ):
        with pytest.raises(ParameterError, match=r"plant\.friction"):
            describing_function(config)


def test_the_sampled_response_is_the_hybrid_loops_steady_state() -> None:
    """Time domain: the linear plant under the sampled controller (the simulator's plant
    rates and controller step), driven by a plate pushing δ = a·cos(2πx_s/λ) while the
    head scans at ẋ_t ≈ V_d. The fitted g/δ at ω = 2πẋ_t/λ (10 Hz, ωh = 0.06) matches the
    ZOH phasor formula, and not the continuous loop, which is 2.9% off."""
    import dataclasses

    from scanvib.analysis.orbits import sampled_chunk, seed_state
    from scanvib.discrete.controller import new_state
    from scanvib.discrete.sampled import CATD, CQ1, CQ2, CU, CVTD, design_discrete, substeps
    from scanvib.model.loop import ATD, Q1, Q2, UC, V_T, VTD, pack
    from scanvib.rig.surface import SurfaceTable

    config = PAPER.with_values("controller", sample_rate=KHZ)
    linear = config.with_values("plant", linear=True)  # f = g + δ: δ is the plate's push
    lam, amp, step = 5e-3, 1e-3, 2e-6  # m, m/s², m (amp small: x̃_s barely shifts the phase)
    x = np.arange(-0.01, 0.5, step)
    plate = SurfaceTable(float(x[0]), step, amp * np.cos(2 * np.pi * x / lam), np.zeros(x.size))
    y = seed_state(linear, np.zeros(6))
    design = dataclasses.replace(design_discrete(linear), monitor=False)
    state = new_state(design)
    state.c[[CQ1, CQ2, CU, CVTD, CATD]] = y[[Q1, Q2, UC, VTD, ATD]]
    n_sub = substeps(design.period, linear.simulation.dt)
    dt = design.period / n_sub
    trace = np.empty((round(6.0 / dt), 3))
    hold = np.array([y[UC], y[UC]])
    assert sampled_chunk(y[:4].copy(), state, design.record(), pack(linear), plate, hold, n_sub,
                         False, config.reference.speed, trace)  # fmt: skip
    t = dt * np.arange(1, trace.shape[0] + 1)
    x_s = np.cumsum(trace[:, 0] + config.reference.speed) * dt + trace[:, 2]
    delta = amp * np.cos(2 * np.pi * x_s / lam)
    w = 2 * np.pi * y[V_T] / lam
    late = t > 3.0  # the slowest closed-loop pole, −7 1/s, has decayed
    basis = np.column_stack([np.cos(w * t[late]), np.sin(w * t[late]), np.ones(late.sum())])
    cg = np.linalg.lstsq(basis, trace[late, 1], rcond=None)[0]
    cd = np.linalg.lstsq(basis, delta[late], rcond=None)[0]
    measured = complex(cg[0], -cg[1]) / complex(cd[0], -cd[1])
    sampled = loop_response(config, np.array([w]))["g"][0]
    continuous = loop_response(PAPER, np.array([w]))["g"][0]
    assert abs(measured - sampled) < 2e-3 * abs(sampled)
    assert abs(measured - sampled) < 0.1 * abs(measured - continuous)
