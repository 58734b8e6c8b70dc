"""The one Runge-Kutta step: its tableau, its order, and its rounding against the textbook form."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numba
import numpy as np
import pytest
from numba import njit
from scipy.linalg import expm

from scanvib.config.params import PRESETS
from scanvib.model.loop import N_STATES, initial_state, pack, rhs
from scanvib.sim.preflight import rk4_gain
from scanvib.sim.runge_kutta import RK4, ButcherTableau, rk_step, scratch, stability_polynomial

#: The step as plain Python: ``py_func`` of the compiled kernel, or the function itself
#: when numba is off (``NUMBA_DISABLE_JIT=1``, ``make mutation``).
rk_step_py = getattr(rk_step, "py_func", rk_step)
#: Steps of the textbook comparison: fewer as plain Python (the same rounding per step).
TEXTBOOK_STEPS = 300 if numba.config.DISABLE_JIT else 20_000


def kernel_record(p: np.void) -> Any:
    """The record as the kernels read it: numba's record, or for plain Python an attribute view."""
    if not numba.config.DISABLE_JIT:
        return p
    return SimpleNamespace(**{name: p[name].item() for name in p.dtype.names})


def test_rk4_tableau_meets_the_order_conditions() -> None:
    A, b, c = RK4.A, RK4.b / RK4.b_den, RK4.c
    assert np.all(np.triu(A) == 0.0)  # explicit
    np.testing.assert_allclose(A.sum(axis=1), c, rtol=0, atol=1e-15)
    # The eight conditions of order 4 (Butcher), exact in rationals.
    conditions = {
        "b·1": (b.sum(), 1.0),
        "b·c": (b @ c, 1 / 2),
        "b·c²": (b @ c**2, 1 / 3),
        "b·Ac": (b @ A @ c, 1 / 6),
        "b·c³": (b @ c**3, 1 / 4),
        "b·(c∘Ac)": (b @ (c * (A @ c)), 1 / 8),
        "b·Ac²": (b @ A @ c**2, 1 / 12),
        "b·A²c": (b @ A @ A @ c, 1 / 24),
    }
    for name, (value, exact) in conditions.items():
        assert value == pytest.approx(exact, rel=1e-15), name


def test_stability_polynomial_is_the_gain_the_preflight_uses() -> None:
    coef = stability_polynomial(RK4)
    np.testing.assert_allclose(coef, [1.0, 1.0, 1 / 2, 1 / 6, 1 / 24], rtol=1e-15)
    z = np.array([-0.3, -2.0 + 1.5j, -2.785, 0.1j, 1.0 + 1.0j])
    np.testing.assert_allclose(np.abs(np.polyval(coef[::-1], z)), rk4_gain(z), rtol=1e-14)


@njit
def _linear(y: np.ndarray, A: np.ndarray, dy: np.ndarray) -> None:
    for i in range(y.size):
        acc = 0.0
        for j in range(y.size):
            acc += A[i, j] * y[j]
        dy[i] = acc


@njit
def _steps(y: np.ndarray, A: np.ndarray, h: float, n: int) -> bool:
    work = scratch(RK4, y.size)
    ok = True
    for _ in range(n):
        ok = rk_step(_linear, y, A, h, RK4, work, np.inf, y.size) and ok
    return ok


def test_one_step_on_a_linear_system_is_the_stability_polynomial_of_h_a() -> None:
    rng = np.random.default_rng(4)
    A = rng.normal(size=(5, 5))
    y0 = rng.normal(size=5)
    h = 0.05
    y = y0.copy()
    assert _steps(y, A, h, 1)
    hA, R, term = h * A, np.eye(5), np.eye(5)
    for k in range(1, 5):
        term = term @ hA / k
        R = R + term
    np.testing.assert_allclose(y, R @ y0, rtol=1e-13, atol=1e-15)


def test_global_error_falls_with_the_fourth_power_of_the_step() -> None:
    A = np.array([[0.0, 1.0], [-2518.0, -1.88]])  # the strip's mode
    y0 = np.array([1e-3, 0.0])
    exact = expm(A * 0.2) @ y0
    errors = []
    for n in (400, 800, 1600):
        y = y0.copy()
        _steps(y, A, 0.2 / n, n)
        errors.append(np.max(np.abs(y - exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.9) & (orders < 4.1)), orders


@njit
def _textbook(y: np.ndarray, p, dt: float, n: int) -> None:  # type: ignore[no-untyped-def]
    """Classical RK4 written out as in any textbook (and as scanvib had it before)."""
    k1, k2, k3, k4, tmp = np.empty(N_STATES), np.empty(N_STATES), np.empty(N_STATES), \
        np.empty(N_STATES), np.empty(N_STATES)  # fmt: skip
    for _ in range(n):
        rhs(y, p, k1)
        for m in range(N_STATES):
            tmp[m] = y[m] + 0.5 * dt * k1[m]
        rhs(tmp, p, k2)
        for m in range(N_STATES):
            tmp[m] = y[m] + 0.5 * dt * k2[m]
        rhs(tmp, p, k3)
        for m in range(N_STATES):
            tmp[m] = y[m] + dt * k3[m]
        rhs(tmp, p, k4)
        for m in range(N_STATES):
            y[m] += dt / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m])


@njit
def _generic(y: np.ndarray, p, dt: float, n: int) -> None:  # type: ignore[no-untyped-def]
    work = scratch(RK4, N_STATES)
    for _ in range(n):
        rk_step(rhs, y, p, dt, RK4, work, np.inf, N_STATES)


@pytest.mark.parametrize(
    "config",
    [
        PRESETS["paper"],
        PRESETS["paper"].with_values("controller", beta=5.0),
        PRESETS["paper"].with_values("controller", kind="passive"),
        PRESETS["paper"].with_values("plant", friction="viscous_coulomb", friction_viscous=2.0),
    ],
    ids=["beta160", "beta5", "passive", "viscous"],
)
def test_generic_step_rounds_exactly_like_the_textbook_rk4(config) -> None:  # type: ignore[no-untyped-def]
    a, b = initial_state(pack(config)), initial_state(pack(config))
    p = kernel_record(pack(config))
    _textbook(a, p, 1e-4, TEXTBOOK_STEPS)
    _generic(b, p, 1e-4, TEXTBOOK_STEPS)
    assert a.tobytes() == b.tobytes()


def test_another_tableau_is_just_data() -> None:
    """Heun's method (order 2) through the same step: its error falls with h²."""
    heun = ButcherTableau(
        A=np.array([[0.0, 0.0], [1.0, 0.0]]), b=np.array([1.0, 1.0]), c=np.array([0.0, 1.0]),
        b_den=2.0,
    )  # fmt: skip

    def decay(y: np.ndarray, rate: float, dy: np.ndarray) -> None:
        dy[0] = -rate * y[0]

    errors = []
    for n in (50, 100, 200):
        y, work = np.ones(1), np.zeros((3, 1))
        for _ in range(n):
            rk_step_py(decay, y, 3.0, 1.0 / n, heun, work, np.inf, 1)
        errors.append(abs(y[0] - np.exp(-3.0)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 1.9) & (orders < 2.1)), orders
    np.testing.assert_allclose(stability_polynomial(heun), [1.0, 1.0, 0.5])


def test_scratch_has_one_row_per_stage_and_one_for_the_stage_state() -> None:
    assert scratch(RK4, 9).shape == (5, 9)
    heun = ButcherTableau(np.array([[0.0, 0.0], [1.0, 0.0]]), np.ones(2), np.array([0.0, 1.0]), 2.0)
    assert scratch(heun, 3).shape == (3, 3) and not scratch(heun, 3).any()


def test_the_step_evaluates_f_once_per_stage_and_reuses_a_ready_k1() -> None:
    calls: list[float] = []

    def decay(y: np.ndarray, rate: float, dy: np.ndarray) -> None:
        calls.append(float(y[0]))
        dy[0] = -rate * y[0]

    work = scratch(RK4, 1)
    y = np.ones(1)
    assert rk_step_py(decay, y, 2.0, 0.1, RK4, work, np.inf, 1) is True
    assert calls == [1.0, 0.9, 0.91, 0.818]  # y + h·a_i·k at each stage, by hand
    calls.clear()
    work[0, 0] = -2.0 * 1.0  # f(y) at y = 1, as a caller would have it
    y = np.ones(1)
    rk_step_py(decay, y, 2.0, 0.1, RK4, work, np.inf, 1, k1_ready=True)
    assert len(calls) == 3 and calls[0] == 0.9
    assert y[0] == pytest.approx(np.polyval(stability_polynomial(RK4)[::-1], -0.2), rel=1e-15)


def test_the_step_reports_states_past_the_bound_or_nan() -> None:
    def constant(y: np.ndarray, slope: float, dy: np.ndarray) -> None:
        dy[:] = slope

    work = scratch(RK4, 2)
    y = np.array([0.0, 0.5])
    assert rk_step_py(constant, y, 1.0, 0.5, RK4, work, 1.0, 2) is True  # |y| = 1: at the bound
    assert y.tolist() == [0.5, 1.0]
    ok = rk_step_py(constant, y, 1.0, 0.5, RK4, work, 1.0, 2)
    assert ok is False and y.tolist() == [1.0, 1.5]  # every state still advanced
    y = np.array([0.0, 0.0])
    assert rk_step_py(constant, y, np.nan, 0.5, RK4, work, np.inf, 2) is False
