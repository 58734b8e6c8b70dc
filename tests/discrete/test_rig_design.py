"""The rig controller's matrices against its law, and its loop against python-control."""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scanvib.config.params import PRESETS, Config
from scanvib.discrete.layout import CATD, CBIAS, CQ1, CQ2, CU, CVTD, M_ACC, M_CMD, M_HEAD, M_VEL
from scanvib.discrete.rig_design import closed_loop_poles, loop_matrix, rig_matrices
from scanvib.discrete.sampled import design_discrete, zoh

RIG = PRESETS["mems"].with_values("controller", kind="rig", offset_tracking=1.3)


def _law(config: Config, c: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, float]:
    """ċ and u written out from the law in the module docstring, term by term."""
    p, w, xi = config.plant, config.design, config.reference.xi
    tau_b, T = config.controller.offset_tracking, w.estimator_time
    q1, q2, ui, vtd, atd, b = c
    vel, acc, head, cmd = m
    a = head - acc
    seen = a - b if tau_b > 0 else a
    kp = (2 * w.speed_bandwidth - p.ct_mt) / p.bt_mt
    ki = w.speed_bandwidth**2 / p.bt_mt
    rates = np.array([
        seen - q1 / T,
        (q1 - q2) / T,
        ki * (vtd - vel),
        atd,
        w.ref_omega**2 * (cmd - vtd) - 2 * xi * w.ref_omega * atd,
        (a - b) / tau_b if tau_b > 0 else 0.0,
    ])  # fmt: skip
    u = ((atd + p.ct_mt * vtd) / p.bt_mt + kp * (vtd - vel) + ui
         + w.damping * (q1 - q2) + w.centring * T * q2)  # fmt: skip
    return rates, u


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-10, 10), min_size=6, max_size=6),
    st.lists(st.floats(-10, 10), min_size=4, max_size=4),
    st.one_of(st.just(0.0), st.floats(0.01, 5.0)),
)
def test_matrices_are_the_law(c: list[float], m: list[float], tau_b: float) -> None:
    config = RIG.with_values("controller", offset_tracking=tau_b)
    A, B, Cu, Du = rig_matrices(config)
    cv, mv = np.array(c), np.array(m)
    rates, u = _law(config, cv, mv)
    size = 1.0 + np.abs(A) @ np.abs(cv) + np.abs(B) @ np.abs(mv)  # rounding scale per row
    assert np.all(np.abs(A @ cv + B @ mv - rates) <= 1e-12 * size)
    assert Cu @ cv + Du @ mv == pytest.approx(u, rel=1e-12, abs=1e-9)


def test_slots_keep_the_layout() -> None:
    # The reference filter reads only the command; the PI integrator sits in u_c.
    A, B, _, _ = rig_matrices(RIG)
    assert set(np.flatnonzero(B[CATD])) == {M_CMD} and not B[CVTD].any()
    assert set(np.flatnonzero(B[CU])) == {M_VEL}
    assert set(np.flatnonzero(B[CQ1])) == {M_ACC, M_HEAD} == set(np.flatnonzero(B[CBIAS]))
    assert not A[CQ2, [CU, CVTD, CATD, CBIAS]].any()


def test_design_discrete_is_the_zoh_of_the_matrices() -> None:
    A, B, Cu, Du = rig_matrices(RIG)
    d = design_discrete(RIG)
    Ad, Bd = zoh(A, B, 1e-3)
    assert np.array_equal(d.Ad, Ad) and np.array_equal(d.Bd, Bd)
    assert np.array_equal(d.Cu, Cu) and np.array_equal(d.Du, Du)
    assert d.period == 1e-3 and d.u_max == RIG.actuator.u_max and d.monitor


def _python_control_loop(config: Config, spring: bool) -> np.ndarray:
    """The same loop closed by python-control: plant → readings → controller → u (positive)."""
    p = config.plant
    ks, cs = (p.ks_ms, p.cs_ms) if spring else (0.0, 0.0)
    bt, ct = p.bt_mt, p.ct_mt
    # states [ẋ_t, x̃_s, x̃̇_s]; ẍ_t = −ct ẋ_t + bt u; x̃̈_s = −ks x̃_s − cs x̃̇_s − ẍ_t
    Ap = np.array([[-ct, 0, 0], [0, 0, 1], [ct, -ks, -cs]])
    Bp = np.array([[bt], [0], [-bt]])
    drive_acc = np.array([-ct, 0, 0]), bt
    rel_acc = np.array([ct, -ks, -cs]), -bt
    Cp = np.array([[1, 0, 0], drive_acc[0], drive_acc[0] + rel_acc[0], [0, 0, 0]])
    Dp = np.array([[0], [drive_acc[1]], [drive_acc[1] + rel_acc[1]], [0]])
    plant = control.ss(Ap, Bp, Cp, Dp)
    A, B, Cu, Du = rig_matrices(config)
    ctrl = control.ss(A, B, Cu[None, :], Du[None, :])
    loop = control.feedback(plant, ctrl, sign=+1)
    return np.sort_complex(np.linalg.eigvals(loop.A))


@pytest.mark.parametrize("spring", [True, False])
def test_loop_matrix_matches_python_control(spring: bool) -> None:
    ours = np.sort_complex(np.linalg.eigvals(loop_matrix(RIG, rig_matrices(RIG), spring=spring)))
    theirs = _python_control_loop(RIG, spring)
    # python-control keeps the held states; ours drops none here (the tracker is on).
    assert ours.size == theirs.size
    assert np.allclose(ours, theirs, rtol=1e-9, atol=1e-9)


def test_free_head_has_exactly_the_two_marginal_modes_of_a_band_passed_estimate() -> None:
    # Inside the band the estimate (Ts/(Ts+1))² x̃̇_s cannot see a constant drift or offset:
    # two poles at 0, every other one stable.
    poles = closed_loop_poles(RIG, spring=False)
    zero = np.abs(poles) < 1e-6
    assert zero.sum() == 2 and poles[~zero].real.max() < 0
