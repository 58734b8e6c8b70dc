"""The controller laws of Eqs. (9)-(12) and (17) (model/controller.py), written out."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from scanvib.model.controller import (
    control_rate,
    error_signals,
    estimator_rates,
    feedforward,
    velocity_estimate,
)

#: Distinct positive values, so that a swapped or dropped argument changes the result.
rng = np.random.default_rng(2024)
SAMPLES = rng.uniform(0.2, 3.0, size=(25, 8))


def test_estimator_rates_are_the_two_first_order_states() -> None:
    for q1, q2, rel_acc, T, *_ in SAMPLES:
        dq1, dq2 = estimator_rates(q1, q2, rel_acc, T)
        assert dq1 == pytest.approx(rel_acc - q1 / T, rel=1e-14)
        assert dq2 == pytest.approx((q1 - q2) / T, rel=1e-14)


def test_the_estimator_is_the_band_pass_of_eq11() -> None:
    """q₁ - q₂ of a ramp x̃̈_s = a·t (x̃̇_s = a t²/2) against the transfer function, solved by SciPy.

    W(s)/X̃̈_s(s) = T² s / (Ts + 1)²: for a constant x̃̈_s = a from rest, the
    inverse Laplace transform is w(t) = a t e^{-t/T}, and ∫w = T q₂.
    """
    T, a = 0.1, 2.0

    def rhs(_t: float, q: np.ndarray) -> list[float]:
        return list(estimator_rates(q[0], q[1], a, T))

    t = np.linspace(0.0, 1.0, 41)
    sol = solve_ivp(rhs, (0.0, 1.0), [0.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-13)
    w = np.array([velocity_estimate(q1, q2) for q1, q2 in sol.y.T])
    np.testing.assert_allclose(w, a * t * np.exp(-t / T), rtol=0, atol=1e-9)
    integral = a * T * (T - (T + t) * np.exp(-t / T))  # ∫₀ᵗ a s e^{-s/T} ds
    np.testing.assert_allclose(T * sol.y[1], integral, rtol=0, atol=1e-10)


def test_velocity_estimate_is_q1_minus_q2() -> None:
    for q1, q2, *_ in SAMPLES:
        assert velocity_estimate(q1, q2) == q1 - q2
    assert velocity_estimate(0.3, 0.5) == pytest.approx(-0.2)


def test_error_signals_are_eqs_9_and_12() -> None:
    for drive_vel, drive_acc, q1, q2, v_td, a_td, alpha, T in SAMPLES:
        alpha *= 30.0
        err_vel, err_acc = error_signals(drive_vel, drive_acc, q1, q2, v_td, a_td, alpha, T)
        assert err_acc == pytest.approx(drive_acc - alpha * (q1 - q2) - a_td, rel=1e-12, abs=1e-12)
        assert err_vel == pytest.approx(drive_vel - alpha * T * q2 - v_td, rel=1e-12, abs=1e-12)


def test_error_signals_of_a_drive_on_its_reference_are_the_estimator_terms() -> None:
    # Drive exactly on the reference: only the head's estimated motion remains.
    err_vel, err_acc = error_signals(0.05, 0.2, 0.3, 0.1, 0.05, 0.2, 60.0, 0.1)
    assert err_acc == pytest.approx(-60.0 * (0.3 - 0.1))
    assert err_vel == pytest.approx(-60.0 * 0.1 * 0.1)


def test_control_rate_is_eq17() -> None:
    for u, err_vel, err_acc, beta, bt_mt, *_ in SAMPLES:
        beta *= 50.0
        expected = -beta * u - (beta**2 * err_vel + 2.0 * beta * err_acc) / bt_mt
        assert control_rate(u, err_vel, err_acc, beta, bt_mt) == pytest.approx(expected, rel=1e-12)
    # One term at a time.
    assert control_rate(0.5, 0.0, 0.0, 160.0, 0.55) == pytest.approx(-80.0)
    assert control_rate(0.0, 1e-3, 0.0, 160.0, 0.55) == pytest.approx(-(160.0**2) * 1e-3 / 0.55)
    assert control_rate(0.0, 0.0, 0.11, 160.0, 0.55) == pytest.approx(-2 * 160.0 * 0.11 / 0.55)


def test_feedforward_makes_eq1_follow_the_reference() -> None:
    for v_td, a_td, bt_mt, ct_mt, *_ in SAMPLES:
        u = feedforward(v_td, a_td, bt_mt, ct_mt)
        assert u == pytest.approx((a_td + ct_mt * v_td) / bt_mt, rel=1e-14)
        # Eq. (1) at ẋ_t = v_td under u_ff accelerates the drive by exactly v̇_td.
        assert -ct_mt * v_td + bt_mt * u == pytest.approx(a_td, rel=1e-12)
