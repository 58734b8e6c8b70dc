"""Poles, G_s, Routh-Hurwitz, margins and frequency responses against independent maths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from scanvib.analysis.stability import (
    Pole,
    a_z,
    closed_loop_poles,
    disturbance_response,
    dominant_pole,
    error_dynamics,
    estimator_response,
    gs_coefficients,
    gs_poles,
    gs_response,
    gs_routh,
    is_hurwitz,
    is_stable,
    loop_gain,
    routh_hurwitz_quartic,
    stability_margins,
)
from scanvib.config.params import Config
from scanvib.model.linear import closed_loop_model, loop_gain_model

PAPER = Config()
#: A stable design with a finite gain margin (one phase crossover near 9.8 rad/s).
FINITE_GM = Config().with_values("controller", alpha=500.0, T=0.1, beta=160.0)


def loop_gain_formula(config: Config, s: np.ndarray) -> np.ndarray:
    """L(s) written out by hand from Eqs. (1), (5), (11), (12), (17).

    U = −(m_t/b_t) β(β + 2s)/(s + β) · X̃̇_t with X̃̇_t = V_t − αT² s² X̃_s/(Ts+1)²,
    V_t = b_t/(s + c_t) U_in and X̃_s = −s V_t/(s² + c_s s + k_s); L = −U/U_in.
    """
    p, c = config.plant, config.controller
    V = p.bt_mt / (s + p.ct_mt)
    X = -s * V / (s**2 + p.cs_ms * s + p.ks_ms)
    err_vel = V - c.alpha * c.T**2 * s**2 * X / (c.T * s + 1.0) ** 2
    return c.beta * (c.beta + 2.0 * s) / (p.bt_mt * (s + c.beta)) * err_vel


# ---------------------------------------------------------------- poles


def test_pole_damping_and_natural_frequency() -> None:
    p = Pole.of(-3.0 + 4.0j)
    assert p.natural_frequency == pytest.approx(5.0)
    assert p.damping == pytest.approx(0.6)
    assert Pole.of(2.0).damping == pytest.approx(-1.0)
    assert math.isnan(Pole.of(0.0).damping)


def test_dominant_pole_is_the_largest_real_part() -> None:
    poles = closed_loop_poles(PAPER)
    dom = dominant_pole(poles)
    ev = np.linalg.eigvals(closed_loop_model(PAPER).A)
    assert dom.value.real == pytest.approx(np.max(ev.real), rel=1e-12)
    assert dom.value.imag >= 0.0
    assert is_stable(PAPER)


def test_closed_loop_poles_are_the_zeros_of_one_plus_loop_gain() -> None:
    for p in closed_loop_poles(FINITE_GM):
        s = np.array([p.value])
        L = loop_gain_formula(FINITE_GM, s)[0]
        # 1 + L has poles only at open-loop poles; at a closed-loop pole it vanishes.
        assert abs(1.0 + L) <= 1e-8 * max(1.0, abs(L))


# ---------------------------------------------------------------- G_s


@pytest.mark.parametrize("controller", [{}, {"alpha": 5.0, "T": 0.5}, {"alpha": 300.0, "T": 0.01}])
def test_gs_coefficients_equal_the_expanded_denominator(controller: dict) -> None:
    """T²(s⁴ + A₄s³ + …) = (s² + c_s s + k_s)(Ts + 1)² + αT²s³ (Appendix A)."""
    config = Config().with_values("controller", **controller)
    p, c = config.plant, config.controller
    den = np.polyadd(
        np.polymul([1.0, p.cs_ms, p.ks_ms], np.polymul([c.T, 1.0], [c.T, 1.0])),
        [c.alpha * c.T**2, 0.0, 0.0, 0.0],
    )
    a = gs_coefficients(config)
    np.testing.assert_allclose(den / c.T**2, [1.0, a["A4"], a["A3"], a["A2"], a["A1"]], rtol=1e-13)


def test_gs_response_is_the_transfer_from_disturbance_to_relative_position() -> None:
    """X̃_s = −G_s Γ[x̃̈_t + v̇_td]; with x̃̈_t ≡ 0 the plant sees ẍ_t = α w + v̇_td.

    Solve s²X + c_s s X + k_s X = −(α (Ts/(Ts+1))² s X + v̇_td) for X/v̇_td.
    """
    p, c = PAPER.plant, PAPER.controller
    w = np.logspace(-1, 3, 40)
    s = 1j * w
    filt = (c.T * s / (c.T * s + 1.0)) ** 2
    direct = -1.0 / (s**2 + p.cs_ms * s + p.ks_ms + c.alpha * filt * s)
    np.testing.assert_allclose(-gs_response(PAPER, w), direct, rtol=1e-10)


def test_a_z_is_the_companion_matrix_of_the_quartic() -> None:
    Az = a_z(PAPER)
    a = gs_coefficients(PAPER)
    assert np.all(Az[[0, 1, 2], [1, 2, 3]] == 1.0)
    np.testing.assert_allclose(np.poly(Az), [1.0, a["A4"], a["A3"], a["A2"], a["A1"]], rtol=1e-9)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(Az)), np.sort_complex(gs_poles(PAPER)), rtol=1e-9
    )
    assert is_hurwitz(Az) and gs_routh(PAPER).holds


def test_positive_coefficients_are_not_enough() -> None:
    """A fast estimator with α = 60: every A_i > 0, yet G_s is unstable."""
    config = Config().with_values("controller", T=0.005, alpha=60.0)
    a = gs_coefficients(config)
    verdict = gs_routh(config)
    assert all(v > 0 for v in a.values())
    assert not verdict.holds
    assert verdict.conditions["(A4*A3 - A2)*A2 - A4^2*A1 > 0"] < 0
    assert np.max(gs_poles(config).real) > 0
    assert not is_hurwitz(a_z(config))


_mag = st.floats(min_value=-3.0, max_value=3.0)
_sign = st.sampled_from([1.0, 1.0, 1.0, -1.0])


@settings(max_examples=300, deadline=None)
@given(_mag, _mag, _mag, _mag, _sign, _sign, _sign, _sign)
def test_routh_verdict_agrees_with_numpy_roots(e1, e2, e3, e4, s1, s2, s3, s4) -> None:
    A1, A2, A3, A4 = s1 * 10**e1, s2 * 10**e2, s3 * 10**e3, s4 * 10**e4
    roots = np.roots([1.0, A4, A3, A2, A1])
    scale = np.max(np.abs(roots))
    # Skip quartics with a root on (or numerically at) the imaginary axis.
    assume(np.min(np.abs(roots.real)) > 1e-6 * scale)
    assert routh_hurwitz_quartic(A1, A2, A3, A4).holds == bool(np.all(roots.real < 0))


def test_routh_conditions_are_exact_at_the_boundary() -> None:
    # s⁴ + 2s³ + 3s² + 2s + 1 = (s² + s + 1)²: stable. (s² + 1)(s² + 2s + 2): marginal.
    assert routh_hurwitz_quartic(1.0, 2.0, 3.0, 2.0).holds
    marginal = routh_hurwitz_quartic(2.0, 2.0, 3.0, 2.0)  # (s²+1)(s²+2s+2)
    assert marginal.conditions["(A4*A3 - A2)*A2 - A4^2*A1 > 0"] == 0.0
    assert not marginal.holds


def test_error_dynamics_b_beta_is_the_fast_part() -> None:
    A_beta, B_beta = error_dynamics(PAPER)
    np.testing.assert_array_equal(B_beta, [[0.0, 1.0], [-1.0, -3.0]])
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvals(B_beta).real), [(-3 - math.sqrt(5)) / 2, (-3 + math.sqrt(5)) / 2]
    )
    assert A_beta[1, 1] == pytest.approx(PAPER.controller.alpha - PAPER.plant.ct_mt)


# ---------------------------------------------------------------- frequency responses


def test_loop_gain_equals_the_hand_written_transfer_function() -> None:
    w = np.logspace(-2, 4, 60)
    np.testing.assert_allclose(loop_gain(PAPER, w), loop_gain_formula(PAPER, 1j * w), rtol=1e-9)


def test_estimator_response_is_the_band_limited_differentiator() -> None:
    T = PAPER.controller.T
    w = np.logspace(-2, 4, 50)
    s = 1j * w
    est, ideal = estimator_response(PAPER, w)
    np.testing.assert_allclose(est, s * (T * s / (T * s + 1.0)) ** 2, rtol=1e-10)
    np.testing.assert_allclose(ideal, s)
    # Well above 1/T it tracks the ideal differentiator; at 1/T it is 6 dB low.
    assert abs(est[-1] / ideal[-1]) == pytest.approx(1.0, abs=1e-4)
    e, i = estimator_response(PAPER, np.array([1.0 / T]))
    assert abs(e[0] / i[0]) == pytest.approx(0.5)


def test_control_removes_the_resonance_peak_of_the_disturbance_response() -> None:
    w = np.array([math.sqrt(PAPER.plant.ks_ms)])
    passive, closed = disturbance_response(PAPER, w)
    p = PAPER.plant
    s = 1j * w[0]
    assert passive[0] == pytest.approx(s**2 / (s**2 + p.cs_ms * s + p.ks_ms), rel=1e-10)
    assert abs(passive[0]) > 20.0 and abs(closed[0]) < 1.0


# ---------------------------------------------------------------- margins


def test_paper_margins_against_the_hand_written_loop_gain() -> None:
    m = stability_margins(PAPER)
    L = loop_gain_formula(PAPER, np.array([1j * m.gain_crossover]))[0]
    assert abs(L) == pytest.approx(1.0, abs=1e-10)
    assert m.phase_margin == pytest.approx(180.0 + math.degrees(np.angle(L)), abs=1e-8)
    # The phase never reaches −180°: Im L changes sign only where Re L > 0.
    w = np.logspace(-2, 5, 20000)
    Lw = loop_gain_formula(PAPER, 1j * w)
    crossing = np.nonzero(np.sign(Lw.imag[:-1]) != np.sign(Lw.imag[1:]))[0]
    assert np.all(Lw.real[crossing] > 0.0)
    assert m.gain_margin == math.inf and math.isnan(m.phase_crossover)
    assert m.modulus_margin == pytest.approx(np.min(np.abs(1.0 + Lw)), rel=1e-3)


def test_finite_gain_margin_is_where_scaling_the_loop_destabilises_it() -> None:
    m = stability_margins(FINITE_GM)
    L = loop_gain_formula(FINITE_GM, np.array([1j * m.phase_crossover]))[0]
    assert abs(L.imag) <= 1e-9 * abs(L) and L.real < 0.0
    assert m.gain_margin == pytest.approx(1.0 / abs(L), rel=1e-9)
    lg = loop_gain_model(FINITE_GM)

    def max_re(k: float) -> float:
        # Closing the broken loop with an extra gain k: u_in = −k·(loop return).
        return float(np.max(np.linalg.eigvals(lg.A - k * lg.B @ lg.C).real))

    assert max_re(1.0) == pytest.approx(
        float(np.max(closed_loop_model(FINITE_GM).poles().real)), rel=1e-9
    )
    assert max_re(m.gain_margin * 0.999) < 0.0 < max_re(m.gain_margin * 1.001)
    Lc = loop_gain_formula(FINITE_GM, np.array([1j * m.gain_crossover]))[0]
    assert abs(Lc) == pytest.approx(1.0, abs=1e-10)


#: An unstable design whose only phase crossover lies inside one step of the default grid: a
#: lightly damped head mode (c_s/m_s = 0.02 1/s) turns the phase of L through −180° and back
#: within 0.02 rad/s, while the grid steps 0.18 rad/s there.
NARROW = (
    Config()
    .with_values("plant", bt_mt=3.6, ct_mt=0.84, ks_ms=1980.0, cs_ms=0.02)
    .with_values("controller", alpha=1342.0, T=1.5e-4, beta=130.0)
)


def test_a_phase_crossover_between_grid_points_is_found() -> None:
    w = np.logspace(-2, 5, 4001)  # the default search grid
    Lw = loop_gain_formula(NARROW, 1j * w)
    # On the grid, Im L never changes sign where Re L < 0: a grid search sees no crossover.
    flips = np.nonzero(np.sign(Lw.imag[:-1]) != np.sign(Lw.imag[1:]))[0]
    assert not np.any(Lw.real[flips] < 0.0)
    m = stability_margins(NARROW)
    assert len(m.all_phase_crossovers) == 1
    L = loop_gain_formula(NARROW, np.array([1j * m.phase_crossover]))[0]
    assert abs(L.imag) <= 1e-9 * abs(L) and L.real < 0.0
    assert m.gain_margin == pytest.approx(1.0 / abs(L), rel=1e-9)
    # The margin is real: scaled by it, the broken loop closes on the imaginary axis, and the
    # design itself (gain 1 > GM) is unstable, which the poles confirm.
    lg = loop_gain_model(NARROW)

    def max_re(k: float) -> float:
        return float(np.max(np.linalg.eigvals(lg.A - k * lg.B @ lg.C).real))

    assert max_re(m.gain_margin * 0.999) < 0.0 < max_re(m.gain_margin * 1.001)
    assert m.gain_margin < 1.0 and not is_stable(NARROW)


def test_modulus_margin_is_the_minimum_between_grid_points() -> None:
    m = stability_margins(FINITE_GM)
    w = np.logspace(-2, 5, 4001)
    grid = np.abs(1.0 + loop_gain_formula(FINITE_GM, 1j * w))
    assert m.modulus_margin <= grid.min()
    # A dense search around the reported frequency finds no smaller distance from −1.
    near = np.linspace(0.99, 1.01, 200001) * m.modulus_frequency
    dense = np.abs(1.0 + loop_gain_formula(FINITE_GM, 1j * near))
    assert m.modulus_margin == pytest.approx(dense.min(), rel=1e-9)
    assert m.modulus_margin < grid.min() * (1.0 - 1e-3)  # the grid alone misses it by > 0.1 %
