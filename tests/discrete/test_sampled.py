"""The sampled controller: discretisation, the Controller object, convergence, limits."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from scanvib.config.params import PRESETS, Config
from scanvib.discrete.controller import Controller
from scanvib.discrete.sampled import (
    CU,
    N_CTRL,
    N_MEAS,
    DiscreteDesign,
    continuous_matrices,
    design,
    design_discrete,
    zoh,
)
from scanvib.sim.hybrid import simulate_sampled
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.simulate import simulate


def hand_matrices(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """Controller + reference matrices written out by hand from docs/model.md (section 8).

    State [q₁, q₂, u, v_td, v̇_td, b̂]; inputs [ẋ_t, ẍ_t, ẍ_s, V_cmd] with the
    relative acceleration x̃̈_s = ẍ_s - ẍ_t formed from the two accelerometers.
    """
    c, r, b = config.controller, config.reference, config.plant.bt_mt
    al, be, T, w, xi = c.alpha, c.beta, c.T, r.omega, r.xi
    A = np.zeros((6, 6))
    B = np.zeros((6, 4))
    A[0, 0], A[0, 5] = -1 / T, -1.0  # q̇₁ = (ẍ_s - ẍ_t - b̂) - q₁/T
    B[0, 2], B[0, 1] = 1.0, -1.0
    if c.offset_tracking > 0:  # ḃ = (ẍ_s - ẍ_t - b̂)/τ_b
        tau = c.offset_tracking
        A[5, 5], B[5, 2], B[5, 1] = -1 / tau, 1 / tau, -1 / tau
    A[1, 0], A[1, 1] = 1 / T, -1 / T  # q̇₂ = (q₁ - q₂)/T
    # u̇ = -βu - (β² x̃̇_t + 2β x̃̈_t)/(b_t/m_t), with
    # x̃̇_t = ẋ_t - αT q₂ - v_td and x̃̈_t = ẍ_t - α(q₁ - q₂) - v̇_td
    A[2, 0] = 2 * be * al / b
    A[2, 1] = (be**2 * al * T - 2 * be * al) / b
    A[2, 2] = -be
    A[2, 3] = be**2 / b
    A[2, 4] = 2 * be / b
    B[2, 0], B[2, 1] = -(be**2) / b, -2 * be / b
    A[3, 4] = 1.0
    A[4, 3], A[4, 4], B[4, 3] = -(w**2), -2 * xi * w, w**2
    return A, B


def test_matrices_match_the_equations(paper: Config) -> None:
    other = paper.with_values("controller", alpha=12.0, beta=7.0, T=0.03, offset_tracking=0.7)
    for config in (paper, other):
        A, B = continuous_matrices(config)
        A_hand, B_hand = hand_matrices(config)
        assert np.allclose(A, A_hand, rtol=1e-13, atol=1e-9)
        assert np.allclose(B, B_hand, rtol=1e-13, atol=1e-9)


def test_zoh_discretisation_is_exact_for_held_inputs(paper: Config) -> None:
    h = 1e-3
    d = design(paper, 1.0 / h)
    A, B = hand_matrices(paper)
    assert np.allclose(d.Ad, expm(A * h), rtol=1e-12, atol=1e-12)
    # A held input m over one period: c(h) = ∫₀ʰ e^{Aτ} dτ B m, by quadrature.
    tau = np.linspace(0.0, h, 2001)
    integral = np.trapezoid(np.array([expm(A * s) for s in tau]), tau, axis=0)
    assert np.allclose(d.Bd, integral @ B, rtol=1e-6, atol=1e-12)


def test_controller_object_reset_and_step(paper: Config) -> None:
    ctrl = Controller(design(paper, 1000.0))
    first = [ctrl.step(0.01 * k, 0.1, -0.05, 0.05) for k in range(50)]
    state = ctrl.state.copy()
    ctrl.reset()
    assert np.all(ctrl.state == 0.0) and ctrl.u == 0.0
    again = [ctrl.step(0.01 * k, 0.1, -0.05, 0.05) for k in range(50)]
    assert first == again and np.array_equal(ctrl.state, state)
    passive = Controller(design(paper.with_values("controller", kind="passive"), 1000.0))
    assert passive.step(0.0, 1.0, 1.0, 0.05) == pytest.approx(paper.passive_input)
    assert passive.state[CU] == pytest.approx(paper.passive_input)


def test_simulator_and_controller_object_compute_the_same_inputs(paper: Config) -> None:
    """Replaying the simulator's measurements through Controller gives its u exactly."""
    config = paper.with_values("controller", sample_rate=1000.0)
    config = config.with_values("simulation", duration=0.5, window_start=0.0)
    result = simulate_sampled(config)
    n_sub = round(1e-3 / config.simulation.dt)
    p = config.plant
    ctrl = Controller(design(config, 1000.0))
    u_prev = 0.0
    for k in range(500):
        row = k * n_sub  # the first sub-step of sample k, at t_k
        vel, xs, vs = result["drive_vel"][row], result["rel_pos"][row], result["rel_vel"][row]
        acc = -p.ct_mt * vel + p.bt_mt * u_prev  # accelerometer, input held from t_k-1
        g = -p.cs_ms * vs - p.ks_ms * xs
        f = np.sign(g) * max(abs(g) - p.d, 0.0)
        u = ctrl.step(vel, acc, f, config.reference.speed)  # head accelerometer reads f
        assert u == result["u"][row], k
        u_prev = u


def test_sampled_loop_converges_to_continuous_with_order_one(paper: Config) -> None:
    config = paper.with_values("plant", linear=True)
    cont = simulate(config)
    errors = []
    for fs in (1000.0, 2000.0, 4000.0):
        r = simulate_sampled(config.with_values("controller", sample_rate=fs))
        xs = np.interp(cont.t, r.t, r["rel_pos"])
        errors.append(np.max(np.abs(xs - cont["rel_pos"])) / np.max(np.abs(cont["rel_pos"])))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 0.9) & (orders < 1.1)), orders
    assert errors[-1] < 5e-3


#: Vibration metrics that are smooth in the sample rate on the dead-zone plant. Left out:
#: ``limit_cycle`` (a 0/1 verdict) and ``settling_time`` (the first sample after which the
#: speed stays in a ±2% band: it jumps by whole samples, quantised by the band crossing).
SMOOTH_VIBRATION = ("vib_rms", "vib_peak", "vib_rms_tail", "rel_pos_pp_detrended")


def test_sampled_vibration_metrics_converge_on_the_dead_zone_plant(paper: Config) -> None:
    """The zero-order hold's error is O(h) (docs/model.md, section 8): order ≥ 0.8 per halving.

    The continuous loop barely vibrates (vib_rms 1e-5 m/s²) and the hold adds its own
    O(h) vibration (1.3 × that at 8 kHz), so the rates go down to 64 kHz, where the gap
    is 16% of the metric: a reference off by more than about 6% breaks the order there.
    """
    cont = compute_metrics(simulate(paper))
    rates = (8000.0, 16000.0, 32000.0, 64000.0)
    runs = [compute_metrics(simulate_sampled(paper.with_values("controller", sample_rate=fs)))
            for fs in rates]  # fmt: skip
    for key in (*SMOOTH_VIBRATION, "speed_error_final"):
        gaps = np.array([abs(m[key] - cont[key]) for m in runs])
        orders = np.log2(gaps[:-1] / gaps[1:])
        assert np.all(orders >= 0.8), (key, gaps, orders)


def test_saturation_stays_bounded_and_anti_windup_matters(paper: Config) -> None:
    base = paper.with_values("controller", sample_rate=1000.0, beta=5.0)
    runs = {}
    for aw in (True, False):
        runs[aw] = simulate_sampled(base.with_values("actuator", u_max=0.15, anti_windup=aw))
    for r in runs.values():
        assert np.max(np.abs(r["u"])) <= 0.15
        assert np.all(np.isfinite(r.data)) and np.max(np.abs(r["drive_vel"])) < 0.1
    saturated = {aw: np.mean(np.abs(r["u"]) >= 0.15 - 1e-12) for aw, r in runs.items()}
    # Windup: the unprotected state keeps the input saturated well over twice as long.
    assert saturated[False] > 2 * saturated[True]


def test_rate_limit_and_delay(paper: Config) -> None:
    config = paper.with_values("controller", sample_rate=1000.0)
    r = simulate_sampled(config.with_values("actuator", rate_max=20.0))
    du = np.diff(r["u"])
    assert np.max(np.abs(du)) <= 20.0 * 1e-3 + 1e-12
    short = {"duration": 0.2, "window_start": 0.0}
    late = simulate_sampled(config.with_values("controller", delay=True).with_values(
        "simulation", **short))  # fmt: skip
    # With the delay, sample k applies what sample k-1 computed. Replay the readings of the
    # run through Controller: the accelerometers see the input held over the previous
    # interval, i.e. the output of sample k-2.
    n_sub = round(1e-3 / config.simulation.dt)
    p = config.plant
    ctrl = Controller(design(config, 1000.0))
    applied_prev, computed_prev = 0.0, 0.0  # the initial input, before sample 0
    outputs = []
    for k in range(200):
        row = k * n_sub
        vel, xs, vs = late["drive_vel"][row], late["rel_pos"][row], late["rel_vel"][row]
        acc = -p.ct_mt * vel + p.bt_mt * applied_prev
        g = -p.cs_ms * vs - p.ks_ms * xs
        f = np.sign(g) * max(abs(g) - p.d, 0.0)
        u = ctrl.step(vel, acc, f, config.reference.speed)
        # held over the whole interval [t_k, t_k+1): every sub-step row of sample k
        assert np.all(late["u"][row : row + n_sub] == computed_prev), k
        applied_prev, computed_prev = computed_prev, u
        outputs.append(u)
    assert np.ptp(outputs) > 0.1  # the controller's output does move over the run


def test_a_nan_command_never_reaches_the_motor(paper: Config) -> None:
    ctrl = Controller(design(paper, 1000.0))
    for _ in range(20):
        ctrl.step(0.0, 0.0, 0.0, 0.05)
    u = ctrl.step(0.0, 0.0, 0.0, float("nan"))
    assert np.isfinite(u) and ctrl.fault and np.all(np.isfinite(ctrl.state))
    for _ in range(20):
        u = ctrl.step(0.0, 0.0, 0.0, 0.05)
    assert np.isfinite(u) and not ctrl.fault


def test_passive_reads_no_sensor_and_follows_the_command(paper: Config) -> None:
    config = paper.with_values("controller", kind="passive", passive_input=29.2)
    ctrl = Controller(design(config, 1000.0))
    assert ctrl.step(float("nan"), 5.0, float("inf"), 0.05) == pytest.approx(29.2)
    assert not ctrl.fault
    assert ctrl.step(0.0, 0.0, 0.0, -0.025) == pytest.approx(-14.6)


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1.0 / 613.7, 0.02])
def test_zoh_is_scipys_cont2discrete_to_the_bit(paper: Config, h: float) -> None:
    from scipy.signal import cont2discrete

    for config in (paper, paper.with_values("controller", offset_tracking=0.4, feedforward=True)):
        A, B = continuous_matrices(config)
        Ad, Bd = zoh(A, B, h)
        ref = cont2discrete((A, B, np.eye(A.shape[0]), np.zeros(B.shape)), h, method="zoh")
        assert Ad.tobytes() == np.ascontiguousarray(ref[0]).tobytes()
        assert Bd.tobytes() == np.ascontiguousarray(ref[1]).tobytes()


def test_discrete_design_shapes_and_its_record() -> None:
    d = design_discrete(PRESETS["mems"])
    assert d.Ad.shape == (N_CTRL, N_CTRL) == (6, 6) and d.Bd.shape == (N_CTRL, N_MEAS) == (6, 4)
    rec = d.record()
    assert rec.h == d.period and rec.stuck == d.stuck and rec.monitor is True
    for name in ("Ad", "Bd", "Cu", "Du", "Fu", "clip"):
        assert np.array_equal(getattr(rec, name), getattr(d, name)), name
    # Any array-like design becomes the same record types (one compiled step for all).
    odd = DiscreteDesign(
        Ad=np.asfortranarray(d.Ad), Bd=d.Bd.tolist(), Cu=d.Cu.astype(np.float32),
        period=d.period, clip=[5, 5], stuck=np.int32(4),
    )  # fmt: skip
    a, b = d.record(), odd.record()
    for x, y in zip(a, b, strict=True):
        assert type(x) is type(y)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype == np.float64 and x.shape == y.shape
            assert x.flags.c_contiguous and y.flags.c_contiguous
