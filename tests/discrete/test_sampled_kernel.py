"""The sampled design's rates, rows and discretisation (discrete/sampled.py), written out.

Every expectation is the paper's equations (10), (11), (12), (17) and the
feed-forward typed out here, or a matrix exponential computed another way;
none needs numba (``make mutation`` runs them as plain Python).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm

from scanvib.config.params import PRESETS, Config
from scanvib.discrete.rig_design import rig_matrices
from scanvib.discrete.sampled import (
    CATD,
    CBIAS,
    CQ1,
    CQ2,
    CU,
    CVTD,
    M_ACC,
    M_CMD,
    M_HEAD,
    M_VEL,
    N_CTRL,
    N_MEAS,
    DiscreteDesign,
    continuous_matrices,
    controller_rates,
    design,
    design_discrete,
    fallback_row,
    feedthrough_row,
    limits,
    output_row,
    sample_period,
    substeps,
    zoh,
)
from scanvib.errors import ParameterError


def odd_config(**controller: object) -> Config:
    """Distinct values everywhere, so that a swapped parameter shows."""
    c = PRESETS["mems"].with_values("plant", bt_mt=0.71, ct_mt=0.33)
    c = c.with_values("reference", omega=13.0, xi=0.8, speed=0.04)
    return c.with_values("controller", alpha=55.0, beta=120.0, T=0.07, **controller)


def rates_written_out(c: np.ndarray, m: np.ndarray, config: Config, tau_b: float) -> np.ndarray:
    """ċ of Eqs. (10), (11), (12), (17) and the offset tracker, typed out from the paper."""
    ctrl, ref, bt_mt = config.controller, config.reference, config.plant.bt_mt
    alpha, beta, T = ctrl.alpha, ctrl.beta, ctrl.T
    q1, q2, u, v_td, a_td, b = c
    measured = m[M_HEAD] - m[M_ACC]
    rel = measured - b
    err_vel = m[M_VEL] - alpha * T * q2 - v_td
    err_acc = m[M_ACC] - alpha * (q1 - q2) - a_td
    out = np.empty(N_CTRL)
    out[CQ1] = rel - q1 / T
    out[CQ2] = (q1 - q2) / T
    out[CU] = 0.0 if ctrl.kind == "passive" else (
        -beta * u - (beta**2 * err_vel + 2 * beta * err_acc) / bt_mt
    )  # fmt: skip
    out[CVTD] = a_td
    out[CATD] = ref.omega**2 * (m[M_CMD] - v_td) - 2 * ref.xi * ref.omega * a_td
    out[CBIAS] = (measured - b) / tau_b if tau_b > 0 else 0.0
    return out


@pytest.mark.parametrize("kind", ["paper", "passive"])
@pytest.mark.parametrize("tau_b", [0.0, 0.5, 2.5])
def test_controller_rates_are_the_equations(kind: str, tau_b: float) -> None:
    config = odd_config(kind=kind)
    ctrl, ref = config.controller, config.reference
    r = np.random.default_rng(1)
    for _ in range(10):
        c, m = r.normal(size=N_CTRL), r.normal(size=N_MEAS)
        out = np.full(N_CTRL, np.nan)
        controller_rates(c, m, ctrl.alpha, ctrl.beta, ctrl.T, config.plant.bt_mt, ref.omega,
                         ref.xi, kind == "passive", tau_b, out)  # fmt: skip
        np.testing.assert_allclose(out, rates_written_out(c, m, config, tau_b), rtol=1e-12)


@pytest.mark.parametrize("kind", ["paper", "passive"])
def test_continuous_matrices_give_the_rates(kind: str) -> None:
    config = odd_config(kind=kind, offset_tracking=1.5)
    A, B = continuous_matrices(config)
    assert A.shape == (N_CTRL, N_CTRL) and B.shape == (N_CTRL, N_MEAS)
    r = np.random.default_rng(2)
    for _ in range(5):
        c, m = r.normal(size=N_CTRL), r.normal(size=N_MEAS)
        np.testing.assert_allclose(A @ c + B @ m, rates_written_out(c, m, config, 1.5),
                                   rtol=1e-12, atol=1e-12)  # fmt: skip


def test_the_output_rows_are_u_c_and_the_feedforward() -> None:
    bt, ct = 0.71, 0.33
    e = np.eye(N_CTRL)
    ff = ct / bt * e[CVTD] + 1.0 / bt * e[CATD]  # u_ff = (v̇_td + (c_t/m_t) v_td)/(b_t/m_t)
    np.testing.assert_allclose(output_row(odd_config()), e[CU], rtol=0, atol=0)
    np.testing.assert_allclose(output_row(odd_config(feedforward=True)), e[CU] + ff, rtol=1e-15)
    passive = odd_config(kind="passive", feedforward=True)
    assert output_row(passive).tolist() == [0.0] * N_CTRL
    np.testing.assert_allclose(fallback_row(odd_config()), ff, rtol=1e-15)
    assert fallback_row(passive).tolist() == e[CU].tolist()
    assert feedthrough_row(odd_config()).tolist() == [0.0] * N_MEAS
    through = feedthrough_row(passive.with_values("controller", passive_input=0.02))
    assert through.tolist() == [0.0, 0.0, 0.0, 0.02 / 0.04]  # u = (u_passive/V_d)·V_cmd


def test_zoh_is_the_matrix_exponential_and_its_integral() -> None:
    r = np.random.default_rng(4)
    A, B, h = r.normal(size=(4, 4)), r.normal(size=(4, 2)), 0.3
    Ad, Bd = zoh(A, B, h)
    assert Ad.flags.c_contiguous and Bd.flags.c_contiguous
    assert Ad.shape == (4, 4) and Bd.shape == (4, 2)
    np.testing.assert_allclose(Ad, expm(A * h), rtol=1e-12, atol=1e-14)
    integral, _ = quad_vec(lambda tau: expm(A * tau), 0.0, h, epsabs=1e-14, epsrel=1e-13)
    np.testing.assert_allclose(Bd, integral @ B, rtol=1e-10, atol=1e-13)
    # A scalar decay x' = -a x + u: Bd = (1 - e^{-ah})/a.
    Ad, Bd = zoh(np.array([[-2.0]]), np.array([[1.0]]), 0.1)
    assert Ad[0, 0] == pytest.approx(math.exp(-0.2), rel=1e-14)
    assert Bd[0, 0] == pytest.approx((1 - math.exp(-0.2)) / 2.0, rel=1e-13)


@pytest.mark.parametrize("kind", ["paper", "passive"])
def test_design_discretises_the_rows_and_keeps_the_limits(kind: str) -> None:
    config = odd_config(kind=kind, feedforward=True, passive_input=0.02)
    clip = np.array([3.0, 4.0])
    d = design(config, 500.0, u_max=0.3, rate_max=20.0, anti_windup=False, spike=7.0,
               stuck=4, recover=6, clip=clip)  # fmt: skip
    A, B = continuous_matrices(config)
    Ad, Bd = expm(A / 500.0), None
    np.testing.assert_allclose(d.Ad, Ad, rtol=1e-12, atol=1e-14)
    Bd, _ = quad_vec(lambda tau: expm(A * tau) @ B, 0.0, 1 / 500.0, epsabs=1e-15, epsrel=1e-12)
    np.testing.assert_allclose(d.Bd, Bd, rtol=1e-9, atol=1e-12)
    assert d.period == 1 / 500.0
    assert d.Cu.tolist() == output_row(config).tolist()
    assert d.Du.tolist() == feedthrough_row(config).tolist()
    assert d.Fu.tolist() == fallback_row(config).tolist()
    assert (d.u_max, d.rate_max, d.anti_windup, d.spike) == (0.3, 20.0, False, 7.0)
    assert (d.stuck, d.recover, d.clip.tolist()) == (4, 6, [3.0, 4.0])
    assert d.initial_u == (0.02 if kind == "passive" else 0.0)
    assert d.monitor == (kind != "passive")
    plain = design(config, 500.0)
    assert (plain.u_max, plain.rate_max, plain.spike) == (np.inf, np.inf, np.inf)
    assert plain.anti_windup and plain.stuck == 0 and plain.recover == 10
    assert plain.clip.tolist() == [np.inf, np.inf]


def test_the_record_carries_every_field_with_its_type() -> None:
    d = design(odd_config(), 250.0, u_max=0.3, rate_max=20.0, spike=7.0, stuck=4, recover=6)
    rec = d.record()
    for name in ("Ad", "Bd", "Cu", "Du", "Fu", "clip"):
        value = getattr(rec, name)
        assert value.dtype == np.float64 and value.flags.c_contiguous, name
        assert value.tolist() == getattr(d, name).tolist(), name
    assert (rec.h, rec.u_max, rec.rate_max, rec.spike, rec.initial_u) == (
        0.004, 0.3, 20.0, 7.0, 0.0,
    )  # fmt: skip
    assert (rec.stuck, rec.recover, rec.anti_windup, rec.monitor) == (4, 6, True, True)
    assert type(rec.stuck) is int and type(rec.h) is float and type(rec.monitor) is bool
    integer = DiscreteDesign(Ad=np.eye(N_CTRL, dtype=int), Bd=np.zeros((N_CTRL, N_MEAS), int),
                             Cu=np.zeros(N_CTRL, int), period=0.5)  # fmt: skip
    assert all(getattr(integer.record(), k).dtype == np.float64 for k in ("Ad", "Bd", "Cu"))
    assert design(odd_config(), 250.0, clip=[3, 4]).clip.dtype == np.float64
    fortran = design(odd_config(), 250.0)
    fortran = type(fortran)(**{**fortran.__dict__, "Ad": np.asfortranarray(fortran.Ad)})
    assert fortran.record().Ad.flags.c_contiguous


@pytest.mark.parametrize("rate", [0.0, -5.0, math.inf, math.nan])
def test_sample_period_refuses_a_rate_that_is_not_positive_and_finite(rate: float) -> None:
    with pytest.raises(ParameterError, match=r"controller\.sample_rate = .* allowed: > 0 Hz"):
        sample_period(rate)


def test_sample_period_and_substeps() -> None:
    assert sample_period(1000.0) == 1e-3 and sample_period(0.5) == 2.0
    assert substeps(1e-3, 1e-4) == 10  # 1e-3/1e-4 rounds above 10: no extra sub-step
    assert substeps(1e-3, 3e-4) == 4
    assert substeps(1e-3, 1e-3) == 1 and substeps(1e-4, 1e-3) == 1
    assert substeps(1e-3, 1e-3 / 7) == 7


def test_limits_and_design_discrete_read_the_configuration() -> None:
    config = PRESETS["mems"].with_values("actuator", u_max=0.4, rate_max=25.0, anti_windup=False)
    config = config.with_values("controller", spike_threshold=8.0, recover_samples=4)
    lim = limits(config)
    assert (lim["u_max"], lim["rate_max"], lim["anti_windup"]) == (0.4, 25.0, False)
    assert (lim["spike"], lim["recover"]) == (8.0, 4)
    assert lim["stuck"] == config.controller.stuck_samples > 0  # MEMS sensors can stick
    assert lim["clip"].shape == (2,) and np.all(lim["clip"] > 0)
    d = design_discrete(config)
    assert d.period == 1 / config.controller.sample_rate
    assert (d.u_max, d.rate_max, d.anti_windup, d.spike, d.recover) == (0.4, 25.0, False, 8.0, 4)
    assert d.stuck == lim["stuck"] and d.clip.tolist() == lim["clip"].tolist()
    np.testing.assert_allclose(
        d.Ad, expm(continuous_matrices(config)[0] * d.period), rtol=1e-12, atol=1e-14
    )


def test_a_rig_design_discretises_the_rig_matrices() -> None:
    config = PRESETS["mems"].with_values("controller", kind="rig")
    A, _, Cu, Du = rig_matrices(config)
    d = design(config, 1000.0)
    np.testing.assert_allclose(d.Ad, expm(A * 1e-3), rtol=1e-12, atol=1e-14)
    assert d.Cu.tolist() == Cu.tolist() and d.Du.tolist() == Du.tolist()
    assert d.monitor and d.initial_u == 0.0
