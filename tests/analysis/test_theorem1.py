"""Theorem 1: the derived error system, the Lyapunov solutions and the conditions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from scanvib.analysis.stability import is_stable
from scanvib.analysis.theorem1 import (
    error_system,
    solve_lyapunov,
    theorem1,
)
from scanvib.cli.parsing import parse_beta_range, parse_weight
from scanvib.config.params import Config
from scanvib.errors import ParameterError
from scanvib.model import loop
from scanvib.model.linear import closed_loop_model
from scanvib.model.reference import reference_jerk

PAPER = Config()
DESIGNS = [
    {},
    {"beta": 5.0},
    {"alpha": 300.0, "T": 0.05, "beta": 40.0},
    {"alpha": 0.0, "T": 0.4, "beta": 2.0},
]


def relative_residual(P: np.ndarray, M: np.ndarray, Q: np.ndarray) -> float:
    return float(np.linalg.norm(P @ M + M.T @ P + Q) / np.linalg.norm(Q))


@pytest.mark.parametrize("design", DESIGNS)
def test_error_system_has_exactly_the_closed_loop_poles(design: dict) -> None:
    """Same characteristic polynomial (robust also for the double pole −1/T at α = 0)."""
    config = Config().with_values("controller", **design)
    joint = np.poly(error_system(config).joint_matrix())
    loop_poly = np.poly(closed_loop_model(config).A)
    np.testing.assert_allclose(joint, loop_poly, rtol=1e-9)


def test_scaled_error_dynamics_are_a_beta_plus_beta_b_beta() -> None:
    """diag(1, 1/β) A_closed diag(1, β) = A_β + β B_β (Eqs. 18-21)."""
    for beta in (3.0, 160.0, 2000.0):
        sys = error_system(PAPER.with_values("controller", beta=beta))
        S = np.diag([1.0, 1.0 / beta])
        np.testing.assert_allclose(
            S @ sys.A_closed @ np.linalg.inv(S), sys.A_beta + beta * sys.B_beta, rtol=1e-12
        )
        # Eq. (21): B_z x = β B_z x_β, since B_z reads only x̃̈_t.
        np.testing.assert_allclose(sys.B_z @ np.linalg.inv(S), beta * sys.B_z)


@pytest.mark.parametrize("design", [{}, {"alpha": 300.0, "T": 0.05, "beta": 40.0}])
def test_error_system_trajectories_equal_those_of_the_loop(design: dict) -> None:
    """x and z computed from the loop's own states (plus a filter on x̃_s) vs Eqs. (18), (16).

    z₁ = T² x̃_s/(Ts+1)² is realised with two extra first-order filters a, b
    (ȧ = (x̃_s − a)/T, ḃ = (a − b)/T, z₁ = T² b) and z₂..z₄ are its derivatives.
    """
    config = Config().with_values("plant", linear=True).with_values("controller", **design)
    p = loop.pack(config)
    T = config.controller.T
    r = config.reference

    def loop_rhs(_t: float, y: np.ndarray) -> np.ndarray:
        dy = np.empty(loop.N_STATES)
        loop.rhs(y[: loop.N_STATES], p, dy)
        a, b = y[loop.N_STATES :]
        return np.concatenate([dy, [(y[loop.XS] - a) / T, (a - b) / T]])

    t = np.linspace(0.0, 1.5, 301)
    # z₁ ~ 1e-7 m·s² meets C entries ~ αA₁ ~ 1e7: control the error relatively only.
    kw = dict(method="DOP853", rtol=1e-12, atol=1e-30, t_eval=t)
    sol = solve_ivp(loop_rhs, (0.0, t[-1]), np.zeros(loop.N_STATES + 2), **kw)
    ys = sol.y
    x_loop = np.array([loop.signals(ys[: loop.N_STATES, k].copy(), p)[4:6] for k in range(t.size)])
    xs, vs, a, b = ys[loop.XS], ys[loop.VS], ys[-2], ys[-1]
    z_loop = np.column_stack(
        [
            T**2 * b,
            T * (a - b),
            xs - 2.0 * a + b,
            vs - 2.0 * (xs - a) / T + (a - b) / T,
        ]
    )

    sys = error_system(config)

    def err_rhs(_t: float, s: np.ndarray) -> np.ndarray:
        x, z, v_td, a_td = s[:2], s[2:6], s[6], s[7]
        V = np.array([v_td, a_td, reference_jerk(v_td, a_td, r.omega, r.xi, r.speed)])
        return np.concatenate(
            [
                sys.A_closed @ x + sys.C @ z + sys.D @ V,  # Eq. (18)
                sys.A_z @ z + sys.B_z @ x + sys.D_z @ V,  # Eq. (16)
                [a_td, V[2]],
            ]
        )

    err = solve_ivp(err_rhs, (0.0, t[-1]), np.zeros(8), **kw).y
    for k in range(2):
        ref = x_loop[:, k]
        assert np.max(np.abs(err[k] - ref)) <= 1e-7 * np.max(np.abs(ref))
    for k in range(4):
        ref = z_loop[:, k]
        assert np.max(np.abs(err[2 + k] - ref)) <= 1e-7 * np.max(np.abs(ref))
    # The identities z₃ = T q₂ and z₄ = q₁ − q₂ of the module docstring.
    np.testing.assert_allclose(z_loop[:, 2], T * ys[loop.Q2], atol=1e-9 * np.max(np.abs(xs)))


@pytest.mark.parametrize("design", [{}, {"T": 0.05, "alpha": 20.0}, {"T": 1.0, "alpha": 0.0}])
def test_lyapunov_residuals_below_1e_9_relative(design: dict) -> None:
    config = Config().with_values("controller", **design)
    rng = np.random.default_rng(7)
    R = rng.normal(size=(4, 4))
    for Q_z in (None, R @ R.T + 0.5 * np.eye(4)):
        res = theorem1(config, Q_z=Q_z, n_search=3)
        sys = error_system(config)
        Qz = np.eye(4) if Q_z is None else Q_z
        assert relative_residual(res.P_x, sys.B_beta, np.eye(2)) < 1e-9
        assert relative_residual(res.P_z, sys.A_z, Qz) < 1e-9
        assert res.residuals["P_z"] < 1e-9
        assert np.allclose(res.P_z, res.P_z.T) and np.min(np.linalg.eigvalsh(res.P_z)) > 0


def test_p_x_for_identity_weight_is_the_hand_solution() -> None:
    """P B_β + B_βᵀ P = −I by hand: p₂ = 1/2, p₃ = 1/3, p₁ = 3p₂ + p₃ = 11/6."""
    P, res = solve_lyapunov(np.array([[0.0, 1.0], [-1.0, -3.0]]), np.eye(2))
    np.testing.assert_allclose(P, [[11 / 6, 1 / 2], [1 / 2, 1 / 3]], rtol=1e-14)
    assert res < 1e-15


def test_paper_design_constants_and_verdict() -> None:
    res = theorem1(PAPER)
    k = res.constants
    sys = error_system(PAPER)
    P = np.array([[11 / 6, 1 / 2], [1 / 2, 1 / 3]])
    lam = np.linalg.eigvalsh(P)[-1]
    assert k["rho1"] == pytest.approx(2.0 * lam**2, rel=1e-12)
    assert k["rho11"] == pytest.approx(2.0 * np.linalg.norm(P @ sys.A_beta, 2), rel=1e-12)
    assert k["rho5"] == pytest.approx(1.0) and k["rho8"] == pytest.approx(1.0)
    c = PAPER.controller
    A1 = PAPER.plant.ks_ms / c.T**2
    # ‖CᵀC‖ = |C row|² ≥ (αA₁)²
    assert k["rho2"] >= (c.alpha * A1) ** 2
    assert k["rho2"] == pytest.approx(float(np.sum(sys.C**2)), rel=1e-12)
    assert k["rho12"] == pytest.approx(
        1.0 - k["rho11"] / c.beta - 2.0 * k["rho1"] / c.beta**2 - k["rho5"], rel=1e-12
    )
    # P_z from the Kronecker form (Aᵀ ⊗ I + I ⊗ Aᵀ) vec P = −vec I, independent of SciPy.
    Az = sys.A_z
    K = np.kron(Az.T, np.eye(4)) + np.kron(np.eye(4), Az.T)
    P_z = np.linalg.solve(K, -np.eye(4).ravel()).reshape(4, 4)
    rho6 = 2.0 * np.linalg.eigvalsh(0.5 * (P_z + P_z.T))[-1] ** 2
    assert k["rho6"] == pytest.approx(rho6, rel=1e-6)
    assert k["rho13"] == pytest.approx(1.0 - float(np.sum(sys.C**2)) - rho6, rel=1e-9)
    # With identity weights λmin(Q_β) = ρ̄5 = 1, so ρ̄12 < 0 for every β.
    assert k["rho12"] < 0 and k["rho13"] < 0
    assert not res.holds and res.minimal_beta is None
    # … while the exact verdict says the design is stable: the conditions are only sufficient.
    assert is_stable(PAPER)


def test_minimal_beta_matches_the_closed_form_root() -> None:
    """α = 0 removes C, so ρ̄13 can hold; ρ̄12(β) = 0 is then a quadratic in 1/β."""
    config = Config().with_values("controller", alpha=0.0, T=0.2)
    Q_beta, Q_z = 4.0 * np.eye(2), 1e-12 * np.eye(4)
    res = theorem1(config, Q_beta=Q_beta, Q_z=Q_z, beta_range=(0.1, 1e4))
    k = res.constants
    assert k["rho2"] == 0.0 and k["rho13"] > 0
    # 2ρ̄1 y² + ρ̄11 y − (λ − ρ̄5) = 0 with y = 1/β.
    lam = 4.0
    y = (-k["rho11"] + math.sqrt(k["rho11"] ** 2 + 8.0 * k["rho1"] * (lam - k["rho5"]))) / (
        4.0 * k["rho1"]
    )
    assert res.minimal_beta == pytest.approx(1.0 / y, rel=1e-8)
    above = theorem1(config.with_values("controller", beta=1.01 / y), Q_beta=Q_beta, Q_z=Q_z)
    below = theorem1(config.with_values("controller", beta=0.99 / y), Q_beta=Q_beta, Q_z=Q_z)
    assert above.holds and not below.holds
    # Sufficient: where the conditions hold, the loop is stable.
    assert is_stable(config.with_values("controller", beta=1.01 / y))


def test_best_over_scale_is_the_maximum_over_q() -> None:
    res = theorem1(PAPER)
    values = []
    for q in np.geomspace(1e-3, 1e4, 800):
        values.append(theorem1(PAPER, Q_beta=q * np.eye(2), n_search=2).constants["rho12"])
    assert max(values) <= res.best_over_scale["rho12"] * (1 + 1e-9)
    assert max(values) == pytest.approx(res.best_over_scale["rho12"], rel=1e-3)


@pytest.mark.parametrize(
    "Q",
    [np.array([[1.0, 2.0], [0.0, 1.0]]), -np.eye(2), np.eye(3), np.array([[np.nan, 0], [0, 1]])],
)
def test_invalid_weights_are_rejected(Q: np.ndarray) -> None:
    with pytest.raises(ParameterError, match="Q_beta"):
        theorem1(PAPER, Q_beta=Q)


@pytest.mark.parametrize("text", ["5:1", "0:3", "a:b", "1", "nan:3", "1:inf"])
def test_invalid_beta_ranges_are_rejected(text: str) -> None:
    with pytest.raises(ParameterError, match="beta range"):
        parse_beta_range(text)


def test_weight_parsing() -> None:
    np.testing.assert_array_equal(parse_weight("2", 2, "Q_beta"), 2 * np.eye(2))
    np.testing.assert_array_equal(parse_weight("1,2,3,4", 4, "Q_z"), np.diag([1, 2, 3, 4.0]))
    with pytest.raises(ParameterError, match="Q_z"):
        parse_weight("1,2", 4, "Q_z")


@pytest.mark.parametrize(
    ("q_beta", "q_z", "message"),
    [
        ("1e300", None, "Q_beta has eigenvalues 1e\\+300"),
        (None, "1e-300", "Q_z has eigenvalues 1e-300"),
        ("1,1e101", None, "allowed: from 1e-100 to 1e\\+100"),
    ],
)
def test_weights_whose_lyapunov_square_is_not_a_number_are_refused(
    q_beta: str | None, q_z: str | None, message: str
) -> None:
    """Q_z = 1e-300 made ρ6 = 0 and Theorem 1 divide by it (a ZeroDivisionError)."""
    with pytest.raises(ParameterError, match=message):
        theorem1(
            PAPER,
            Q_beta=parse_weight(q_beta, 2, "Q_beta") if q_beta else None,
            Q_z=parse_weight(q_z, 4, "Q_z") if q_z else None,
        )


@pytest.mark.parametrize("text", ["1e-300:1e300", "1e-7:10", "1:1e10"])
def test_beta_search_outside_its_limits_is_refused(text: str) -> None:
    with pytest.raises(ParameterError, match="allowed: 1e-06 <= start < stop <= 1e\\+09"):
        parse_beta_range(text)


def test_extreme_allowed_weights_and_range_give_finite_answers() -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = theorem1(PAPER, Q_beta=1e-100, Q_z=1e100, beta_range=parse_beta_range("1e-6:1e9"))
    assert all(np.isfinite(v) or v == math.inf for v in res.best_over_scale.values())
