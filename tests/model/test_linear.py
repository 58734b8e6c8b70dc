"""The linearised loop against the simulator's own right-hand side."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from scanvib.config.params import Config
from scanvib.errors import ParameterError
from scanvib.model import loop
from scanvib.model.linear import (
    CLOSED_INPUTS,
    closed_loop_model,
    controller_model,
    loop_gain_model,
    model,
    plant_model,
)
from scanvib.sim.simulate import simulate

# Map from the linear model's closed-loop states to the simulator's state vector.
CLOSED_IDX = [loop.V_T, loop.XS, loop.VS, loop.Q1, loop.Q2, loop.UC]
PLANT_IDX = [loop.V_T, loop.XS, loop.VS]

DESIGNS = [
    {},
    {"feedforward": True},
    {"alpha": 250.0, "beta": 12.0, "T": 0.03},
    {"alpha": 0.0, "beta": 1000.0, "T": 1.5},
]


def linear_config(**controller: object) -> Config:
    return Config().with_values("plant", linear=True).with_values("controller", **controller)


def rhs_vec(y: np.ndarray, p: np.ndarray) -> np.ndarray:
    dy = np.empty(loop.N_STATES)
    loop.rhs(np.asarray(y, dtype=float), p, dy)
    return dy


def jacobian(fun, y0: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """Central finite differences, one column per component of y0."""
    cols = []
    for i in range(y0.size):
        e = np.zeros(y0.size)
        e[i] = h
        cols.append((fun(y0 + e) - fun(y0 - e)) / (2.0 * h))
    return np.array(cols).T


def state_point(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(scale=0.3, size=loop.N_STATES)


@pytest.mark.parametrize("design", DESIGNS)
def test_closed_loop_matrices_equal_jacobian_of_rhs(design: dict) -> None:
    config = linear_config(**design)
    p = loop.pack(config)
    J = jacobian(lambda y: rhs_vec(y, p), state_point(1))
    m = closed_loop_model(config)
    scale = np.max(np.abs(J))
    tol = dict(rtol=1e-8, atol=1e-10 * scale)
    np.testing.assert_allclose(m.A, J[np.ix_(CLOSED_IDX, CLOSED_IDX)], **tol)
    refs = [m.input_index("ref_vel"), m.input_index("ref_acc")]
    np.testing.assert_allclose(m.B[:, refs], J[np.ix_(CLOSED_IDX, [loop.VTD, loop.ATD])], **tol)
    # x_t is not fed back: its column is zero, so dropping it loses nothing.
    assert np.all(J[CLOSED_IDX, loop.X_T] == 0.0)


def test_disturbance_column_equals_sensitivity_to_dead_zone_width() -> None:
    """With the dead zone active and g > d, f = g − d: ∂rhs/∂d = −(effect of δ)."""
    config = Config().with_values("controller", feedforward=True)
    p = loop.pack(config)
    y = state_point(2)
    y[loop.XS], y[loop.VS] = -0.01, 0.0  # g = −k_s x̃_s = 25 m/s² > d
    h = 1e-4

    def at_d(d: float) -> np.ndarray:
        q = p.copy()
        q["d"] = d
        return rhs_vec(y, q)

    dd = (at_d(p["d"] + h) - at_d(p["d"] - h)) / (2.0 * h)
    m = closed_loop_model(config)
    np.testing.assert_allclose(m.B[:, m.input_index("disturbance")], -dd[CLOSED_IDX], atol=1e-9)


@pytest.mark.parametrize("design", DESIGNS)
def test_output_rows_equal_jacobian_of_signals(design: dict) -> None:
    config = linear_config(**design)
    p = loop.pack(config)
    names = ("u", "drive_acc", None, "rel_acc", "err_vel", "err_acc")  # loop.signals order

    def sig(y: np.ndarray) -> np.ndarray:
        return np.array(loop.signals(np.asarray(y, dtype=float), p))

    J = jacobian(sig, state_point(3))
    m = closed_loop_model(config)
    refs = [m.input_index("ref_vel"), m.input_index("ref_acc")]
    for k, name in enumerate(names):
        if name is None:
            continue
        i = m.output_index(name)
        np.testing.assert_allclose(m.C[i], J[k, CLOSED_IDX], rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(m.D[i, refs], J[k, [loop.VTD, loop.ATD]], atol=1e-9)


def test_passive_is_the_plant_with_the_input_held() -> None:
    config = linear_config(kind="passive")
    p = loop.pack(config)
    J = jacobian(lambda y: rhs_vec(y, p), state_point(4))
    m = closed_loop_model(config)
    assert m.states == ("drive_vel", "rel_pos", "rel_vel")
    np.testing.assert_allclose(m.A, J[np.ix_(PLANT_IDX, PLANT_IDX)], rtol=1e-9, atol=1e-9)
    # Nothing from the estimator or the references reaches the plant; u is constant.
    assert np.all(J[np.ix_(PLANT_IDX, [loop.Q1, loop.Q2, loop.VTD, loop.ATD])] == 0.0)
    assert J[loop.UC].tolist() == [0.0] * loop.N_STATES
    plant = plant_model(config)
    np.testing.assert_allclose(plant.B[:, 0], J[PLANT_IDX, loop.UC], atol=1e-9)


@pytest.mark.parametrize(
    "plant",
    [{}, {"ks_ms": 100.0, "cs_ms": 30.0, "ct_mt": 2.0}, {"ks_ms": 9.0, "cs_ms": 0.0, "ct_mt": 0.0}],
)
def test_controller_off_poles_are_spring_damper_roots_and_drive_pole(plant: dict) -> None:
    config = Config().with_values("plant", **plant).with_values("controller", kind="passive")
    pp = config.plant
    expected = np.concatenate([np.roots([1.0, pp.cs_ms, pp.ks_ms]), [-pp.ct_mt]])
    got = closed_loop_model(config).poles()
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(expected), atol=1e-9)


def test_passive_disturbance_response_is_the_spring_damper_formula() -> None:
    config = Config().with_values("controller", kind="passive")
    w = np.logspace(-1, 3, 50)
    s = 1j * w
    expected = s**2 / (s**2 + 1.88 * s + 2518.0)  # δ → x̃̈_s with ẋ_t untouched
    got = closed_loop_model(config).frequency_response(w, "rel_acc", "disturbance")
    np.testing.assert_allclose(got, expected, rtol=1e-10)


def test_interconnection_characteristic_polynomial() -> None:
    """det(sI − A_cl) = det(sI − A_p) det(sI − A_k) (1 + L(s)) at arbitrary s."""
    config = Config().with_values("controller", alpha=80.0, beta=40.0, T=0.07)
    cl, p, k = closed_loop_model(config), plant_model(config), controller_model(config)
    lg = loop_gain_model(config)
    for s in (0.3 + 2j, -5 + 40j, 17.0 - 3j):

        def char(A: np.ndarray, s: complex = s) -> complex:
            return np.linalg.det(s * np.eye(A.shape[0]) - A)

        L = (lg.C @ np.linalg.solve(s * np.eye(lg.A.shape[0]) - lg.A, lg.B))[0, 0]
        np.testing.assert_allclose(char(cl.A), char(p.A) * char(k.A) * (1.0 + L), rtol=1e-9)


@pytest.mark.parametrize("design", [{}, {"feedforward": True, "beta": 20.0}])
def test_closed_loop_model_reproduces_a_linear_simulation(design: dict) -> None:
    """The model driven by the reference filter (Eq. 10), propagated exactly, against RK4."""
    config = linear_config(**design).with_values("simulation", duration=1.5, dt=2e-4, save_every=5)
    res = simulate(config)
    m = closed_loop_model(config)
    assert m.inputs == CLOSED_INPUTS
    n = m.A.shape[0]
    w, xi, V = config.reference.omega, config.reference.xi, config.reference.speed
    # Augmented autonomous system [x, v_td, v̇_td, 1]: v̈_td = ω²(V − v_td) − 2ξω v̇_td.
    M = np.zeros((n + 3, n + 3))
    M[:n, :n] = m.A
    M[:n, n : n + 2] = m.B[:, :2]
    M[n, n + 1] = 1.0
    M[n + 1, n : n + 3] = [-(w**2), -2.0 * xi * w, w**2 * V]
    step = expm(M * (res.t[1] - res.t[0]))
    z = np.zeros(n + 3)
    z[-1] = 1.0
    rows = []
    for _ in res.t:
        rows.append(m.C @ z[:n] + m.D[:, :2] @ z[n : n + 2])
        z = step @ z
    y = np.array(rows)
    for name in ("drive_vel", "rel_pos", "rel_acc", "u", "err_vel", "err_acc"):
        got = y[:, m.output_index(name)]
        ref = res[name]
        assert np.max(np.abs(got - ref)) <= 1e-6 * np.max(np.abs(ref)), name


def test_unknown_names_are_one_line_errors() -> None:
    m = closed_loop_model(Config())
    with pytest.raises(ParameterError, match="unknown output 'nope'"):
        m.output_index("nope")
    with pytest.raises(ParameterError, match="which = 'x'"):
        model(Config(), "x")
    with pytest.raises(ParameterError, match="passive"):
        loop_gain_model(Config().with_values("controller", kind="passive"))
