"""Long sampled runs under rig conditions (issue 15, point 3).

Every run here is a 30 s scan of the long-scan suite's ``flat`` scenario (the
``mems`` preset at 1 kHz, |u| ≤ 0.3, MEMS accelerometers and encoder, fault
checks on) unless a test says otherwise; the 60 s continuous stick-slip
finding is asserted in ``tests/sim/test_limit_cycle.py``. Each bound below is
derived from the configuration's own numbers (sensor densities, design
weights, the sample period), not copied from a run; the derivations are in the
docstrings.
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple

import numpy as np
import pytest

from scanvib.config.params import Config
from scanvib.discrete.sampled import CBIAS, design_discrete
from scanvib.errors import ParameterError, ScanvibError
from scanvib.sim.hybrid import case_window, hybrid_case
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.results import SimulationResult
from scanvib.sim.rig_loop import HybridOutputs, run_case
from scanvib.sim.simulate import simulate
from scanvib.studies.compare import PAPER_TUNED
from scanvib.suite import load_suite
from scanvib.tuning.design import design_config

#: Columns of ``SimulationResult.samples`` (scanvib.sim.rig_loop.SAMPLE_COLUMNS).
S_T, S_VEL, S_ACC, S_HEAD, S_CMD, S_U = range(6)
#: Sigmas of a Gaussian bound: P(|x| > 6σ) ≈ 2e-9 per sample, 6e-5 over a 30 s run.
SIGMAS = 6.0
#: Sigmas of the tracker's single final value: two-sided P ≈ 7e-6.
SIGMAS_ONE = 4.5
#: The suite's speed-ripple requirement, as a fraction of V_d.
RIPPLE_MAX = 0.02
#: Noise-free accelerometers: the sensor model without noise, offset, scale or LSB.
QUIET = {
    "drive_acc_noise": 0.0, "head_acc_noise": 0.0, "drive_acc_bias": 0.0, "head_acc_bias": 0.0,
    "drive_acc_scale": 0.0, "head_acc_scale": 0.0, "drive_acc_lsb": 0.0, "head_acc_lsb": 0.0,
}  # fmt: skip


class LongRun(NamedTuple):
    """A sampled run with one output row per controller sample, and the controller's end state.

    Attributes
    ----------
    result : SimulationResult
        Rows at t_k = k·h (row k is sample k), the per-sample readings, the fault flags.
    c_end : numpy.ndarray
        The controller state c after the last sample (scanvib.discrete.layout).
    offsets : numpy.ndarray
        The standstill calibration's offsets [drive, head] the controller subtracts, m/s².
    """

    result: SimulationResult
    c_end: np.ndarray
    offsets: np.ndarray


def long_run(config: Config) -> LongRun:
    """Run ``config`` through the hybrid kernel, keeping a row at every controller sample."""
    h = 1.0 / config.controller.sample_rate
    config = config.with_values("simulation", save_every=round(h / config.simulation.dt))
    d = design_discrete(config)
    case = hybrid_case(config, d)
    out = HybridOutputs.allocate(case.run, case_window(config, case))
    _rows, fail = run_case(case, out)
    assert fail < 0, f"diverged at sample {fail}"
    result = SimulationResult(config=config, data=out.rows, fault=out.flags, samples=out.samples)
    return LongRun(result, case.state.c.copy(), case.sensors.offsets.copy())


@pytest.fixture(scope="module")
def flat() -> Config:
    """The suite's ``flat`` scenario: the base rig, 30 s."""
    config = load_suite(only=["flat"])[0].config
    assert config.simulation.duration == 30.0 and config.controller.sample_rate == 1000.0
    return config


@pytest.fixture(scope="module")
def rig(flat: Config) -> Config:
    """``scanvib design`` on the flat scenario: the rig controller with its offset tracker."""
    return design_config(flat)


@pytest.fixture(scope="module")
def rig_run(rig: Config) -> LongRun:
    return long_run(rig)


def reference(config: Config, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v_td, v̇_td) of the rig's reference at ``t``: Eq. (10) with ω_r, ξ = 1, in closed form."""
    assert config.reference.xi == 1.0
    w, v_d = config.design.ref_omega, config.reference.speed
    return v_d * (1.0 - (1.0 + w * t) * np.exp(-w * t)), v_d * w * w * t * np.exp(-w * t)


def noise_driven_u_std(config: Config) -> float:
    """An upper estimate of the standard deviation of u − u_ff from sensor noise, input units.

    The rig law (docs/model.md, section 11) puts the accelerometers into u only
    through K_v ŵ + K_x x̂, with ŵ = s/(s+p)²·r, x̂ = 1/(s+p)²·r, p = 1/T, and r
    the measured relative acceleration, whose noise is white with the two-sided
    density S = (σ_d,drive² + σ_d,head²)/2. For H(s) = (K_v s + K_x)/(s+p)²,
    ∫|H(jω)|² dω/2π = K_v²/(4p) + K_x²/(4p³), so var = S·(K_v²/(4p) + K_x²/(4p³)).
    The encoder's rounding error (uniform, variance q²/12 per sample) reaches u
    through K_p = (2ω_c − c_t/m_t)/(b_t/m_t). The loop through the plant and
    the offset tracker's high-pass only take noise away (both act below 1/T), so
    this over-estimates the closed loop's value.
    """
    s, w, p = config.sensors, config.design, config.plant
    density = (s.drive_acc_noise**2 + s.head_acc_noise**2) / 2.0
    pole = 1.0 / w.estimator_time
    accel = density * (w.damping**2 / (4.0 * pole) + w.centring**2 / (4.0 * pole**3))
    k_p = (2.0 * w.speed_bandwidth - p.ct_mt) / p.bt_mt
    return math.sqrt(accel + k_p**2 * s.encoder_resolution**2 / 12.0)


def test_the_rig_run_keeps_u_within_the_limit_and_the_noise_bound(
    rig: Config, rig_run: LongRun
) -> None:
    """|u| ≤ u_max over all 30 s, and u − u_ff within ±6σ_u over the scan window.

    u_ff = (m_t/b_t)(v̇_td + (c_t/m_t) v_td) is the feed-forward of the law, with
    the reference in closed form; σ_u is :func:`noise_driven_u_std`. The window
    starts at 1 s, after the start transient of the PI loop and the estimator.
    """
    s = rig_run.result.samples
    t, u = s[:, S_T], s[:, S_U]
    assert t.size == 30_000
    assert np.max(np.abs(u)) <= rig.actuator.u_max
    v_td, a_td = reference(rig, t)
    u_ff = (a_td + rig.plant.ct_mt * v_td) / rig.plant.bt_mt
    sigma = noise_driven_u_std(rig)
    window = t >= rig.simulation.window_start
    deviation = (u - u_ff)[window]
    print(f"σ_u {sigma:.3e}, measured {deviation.std():.3e}, max {np.abs(deviation).max():.3e}")
    assert np.max(np.abs(deviation)) <= SIGMAS * sigma
    assert deviation.std() <= sigma  # the estimate is an upper one (docstring)


def test_no_false_fault_flags_in_30_s_but_an_injected_spike_is_flagged(
    rig: Config, rig_run: LongRun
) -> None:
    assert rig_run.result.fault is not None and rig_run.result.fault.max() == 0
    start = 15.0
    spiked = long_run(rig.with_values("faults", kind="spike", signal="head_acc", start=start))
    t, flag = spiked.result.t, spiked.result.fault
    h = 1.0 / rig.controller.sample_rate
    # The spike is one sample at 15 s; the fallback then lasts recover_samples healthy samples.
    assert flag[t < start - 0.5 * h].max() == 0
    assert flag[np.abs(t - start) < 0.5 * h].max() == 1
    recovered = start + (rig.controller.recover_samples + 2) * h
    assert flag[t > recovered].max() == 0


def test_eq_17_on_the_mems_rig_saturates_but_never_exceeds_u_max_or_flags(flat: Config) -> None:
    """The paper's design on the same rig: Eq. (17) passes the drive accelerometer to u through
    −(m_t/b_t)·2β/(s + β), so its noise alone gives u the variance
    (2β/(b_t/m_t))²·(σ_d²/2)/(2β), a standard deviation of 0.09 for the MEMS preset:
    u_max = 0.3 is within 3σ of the steady input, so the limit must act, and |u| must still
    never exceed it; the fault monitor must not mistake that noise for a fault."""
    run = long_run(flat).result
    u = run.samples[:, S_U]
    c, p, s = flat.controller, flat.plant, flat.sensors
    sigma = 2.0 * c.beta / p.bt_mt * math.sqrt(s.drive_acc_noise**2 / 2.0 / (2.0 * c.beta))
    steady = p.ct_mt / p.bt_mt * flat.reference.speed
    assert flat.actuator.u_max - steady < 3.0 * sigma
    saturated = np.abs(u) == flat.actuator.u_max
    print(f"σ_u ≥ {sigma:.3f}; saturated in {saturated.mean():.2%} of the samples")
    assert saturated.any()
    assert np.max(np.abs(u)) <= flat.actuator.u_max
    assert run.fault is not None and run.fault.max() == 0


@pytest.mark.parametrize("calibrate", [True, False], ids=["calibrated", "uncalibrated"])
def test_the_offset_tracker_converges_to_the_sensors_true_offset(
    rig: Config, rig_run: LongRun, calibrate: bool
) -> None:
    """After 30 s, b̂ equals the offset of the measured x̃̈_s within its noise.

    True offset: the head reading minus the drive reading at rest is
    δ = (b_head − o_head) − (b_drive − o_drive), with b the preset's zero-g
    offsets and o the seeded standstill calibration's estimates (0 when the
    calibration is off, so δ = b_head − b_drive = −0.98 m/s² for the MEMS preset).
    During the scan the accelerations average to zero, so the tracker's input is
    δ plus white noise of variance σ_a² = (σ_d,drive² + σ_d,head²)·f/2 per sample.
    The tracker is the first-order filter of time constant τ_b, held over h:
    b[k+1] = φ b[k] + (1 − φ) a[k], φ = e^(−h/τ_b), whose stationary variance is
    σ_b² = σ_a² (1 − φ)/(1 + φ) ≈ σ_a² h/(2τ_b). Starting from 0, its mean error
    is |δ| e^(−t/τ_b) (e^(−23.8) after 30 s). Bound: 4.5 σ_b + |δ| e^(−t/τ_b).
    """
    run = rig_run if calibrate else long_run(rig.with_values("sensors", calibrate_bias=False))
    s, c = rig.sensors, rig.controller
    assert s.calibrate_bias and c.offset_tracking > 0.0
    if not calibrate:
        assert np.all(run.offsets == 0.0)
    delta = (s.head_acc_bias - run.offsets[1]) - (s.drive_acc_bias - run.offsets[0])
    h = 1.0 / c.sample_rate
    var_a = (s.drive_acc_noise**2 + s.head_acc_noise**2) * c.sample_rate / 2.0
    phi = math.exp(-h / c.offset_tracking)
    sigma_b = math.sqrt(var_a * (1.0 - phi) / (1.0 + phi))
    duration = run.result.samples.shape[0] * h
    bound = SIGMAS_ONE * sigma_b + abs(delta) * math.exp(-duration / c.offset_tracking)
    b_hat = float(run.c_end[CBIAS])
    print(f"b̂ = {b_hat:.5f}, δ = {delta:.5f}, σ_b = {sigma_b:.2e}")
    assert abs(b_hat - delta) <= bound
    if not calibrate:  # here the test separates convergence from staying at 0
        assert abs(delta) > 50.0 * bound


def test_encoder_readings_are_whole_counts_within_half_a_count(
    rig: Config, rig_run: LongRun
) -> None:
    """Every encoder reading of the 30 s run is k·q, and within q/2 of the true speed.

    The reading at t_k is the velocity rounded to the resolution q, so it is an
    integer multiple of q and its error is at most q/2. (Its RMS is not the
    open-loop q/√12: inside the loop the speed dwells near count boundaries;
    measured 1.08 q/√12.)
    """
    q = rig.sensors.encoder_resolution
    assert q == pytest.approx(5e-3 / 2**17 * 1000.0, rel=1e-12)  # 17 bits, 5 mm lead, 1 kHz
    result = rig_run.result
    readings = result.samples[:, S_VEL]
    n = readings.size
    assert np.allclose(result.t[:n], result.samples[:, S_T], atol=1e-12)
    counts = readings / q
    assert np.max(np.abs(counts - np.round(counts))) <= 1e-9 * np.max(np.abs(counts))
    assert np.max(np.abs(readings - result["drive_vel"][:n])) <= q / 2.0 * (1.0 + 1e-9)
    assert np.unique(np.round(counts)).size > 100  # the speed really moves across counts


def test_an_encoder_below_the_spike_reach_is_never_flagged(rig: Config) -> None:
    """A count step below spike_threshold·h (the velocity check of docs/model.md, section 8)
    is no spike: a 5 s run with counts of half that reach raises no fault flag."""
    c = rig.controller
    config = rig.with_values("sensors", encoder_resolution=0.5 * c.spike_threshold / c.sample_rate)
    run = long_run(config.with_values("simulation", duration=5.0))
    assert int(run.result.fault.sum()) == 0


@pytest.mark.parametrize("factor", [1.0, 2.0])
def test_an_encoder_count_at_or_above_the_spike_reach_is_refused(
    rig: Config, factor: float
) -> None:
    """Each count step of such an encoder would read as a spike, and the run would sit in the
    fault fallback (18 % of samples at twice the reach, before the refusal): the configuration
    is refused, naming the field, its value and the reach."""
    c = rig.controller
    reach = c.spike_threshold / c.sample_rate
    with pytest.raises(ParameterError) as info:
        rig.with_values("sensors", encoder_resolution=factor * reach)
    text = str(info.value)
    assert text.startswith(f"sensors.encoder_resolution = {factor * reach:g} m/s")
    assert f"allowed: < spike_threshold / sample_rate = {reach:g} m/s" in text
    assert "\n" not in text


def test_2_khz_accelerometers_give_the_1_khz_run_exactly(rig: Config) -> None:
    """The controller reads the latest sample at t_k; at 2 kHz that sample falls at t_k itself
    (j = 2k), so without noise the 30 s runs are identical (the sensor clock does not drift)."""
    quiet = rig.with_values("sensors", **QUIET)
    matched = long_run(quiet).result
    fast = long_run(quiet.with_values("sensors", drive_acc_rate=2000.0, head_acc_rate=2000.0))
    assert np.array_equal(fast.result.samples, matched.samples)
    assert np.array_equal(fast.result.data, matched.data)


def test_500_hz_accelerometers_are_held_over_two_controller_samples(rig: Config) -> None:
    """At 500 Hz the reading at odd k is the one of k − 1; at even k it is the acceleration
    at t_k. The head accelerometer reads ẍ_s = f, which does not depend on u; the drive one
    reads ẍ_t under the input held before t_k: the row's ẍ_t (under u[k]) minus
    (b_t/m_t)(u[k] − u[k−1]). The run departs from the 1 kHz one by an amount that grows
    with the hold (250 Hz departs more)."""
    quiet = rig.with_values("sensors", **QUIET)
    slow = long_run(quiet.with_values("sensors", drive_acc_rate=500.0, head_acc_rate=500.0))
    s, rows = slow.result.samples, slow.result.data
    n = s.shape[0]
    assert np.array_equal(s[1::2, S_ACC : S_HEAD + 1], s[0 : n - 1 : 2, S_ACC : S_HEAD + 1])
    acc, rel = rows[:n, 3], rows[:n, 6]  # drive_acc, rel_acc
    u = s[:, S_U]
    u_before = np.concatenate([[0.0], u[:-1]])
    even = slice(0, n, 2)
    assert np.allclose(s[even, S_HEAD], acc[even] + rel[even], rtol=0.0, atol=1e-12)
    drive = acc[even] - rig.plant.bt_mt * (u[even] - u_before[even])
    assert np.allclose(s[even, S_ACC], drive, rtol=0.0, atol=1e-12)
    matched = long_run(quiet).result["drive_vel"]
    slower = long_run(quiet.with_values("sensors", drive_acc_rate=250.0, head_acc_rate=250.0))
    gap_500 = np.max(np.abs(slow.result["drive_vel"] - matched))
    gap_250 = np.max(np.abs(slower.result["drive_vel"] - matched))
    assert 0.0 < gap_500 < gap_250 < 1e-3 * rig.reference.speed


def fastest_pole(config: Config) -> float:
    """max |λ| of the continuous linear loop of Eq. (17) (docs/model.md, sections 2-6), rad/s.

    States [ẋ_t, x̃_s, x̃̇_s, q₁, q₂, u_c] with the reference at rest; written here
    from the doc, independently of scanvib.analysis.
    """
    p, c = config.plant, config.controller
    ct, bt, ks, cs = p.ct_mt, p.bt_mt, p.ks_ms, p.cs_ms
    a, b, T = c.alpha, c.beta, c.T
    acc = np.array([-ct, 0, 0, 0, 0, bt])  # ẍ_t
    g = np.array([0, -ks, -cs, 0, 0, 0])  # the strip's pull (linear plant: f = g)
    rel = g - acc  # x̃̈_s
    err_vel = np.array([1.0, 0, 0, 0, -a * T, 0])
    err_acc = acc - a * np.array([0, 0, 0, 1.0, -1.0, 0])
    du = -b * np.eye(6)[5] - (b * b * err_vel + 2 * b * err_acc) / bt
    A = np.vstack([acc, np.eye(6)[2], rel, rel - np.eye(6)[3] / T,
                   (np.eye(6)[3] - np.eye(6)[4]) / T, du])  # fmt: skip
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def test_accelerometers_too_slow_for_eq_17_are_refused(flat: Config) -> None:
    """An accelerometer slower than the controller must pass ω_max·h ≤ 0.6 at its own rate
    (docs/model.md, section 8): for the paper's loop, f ≥ ω_max/0.6 = 613.7 Hz."""
    w_max = fastest_pole(flat)
    assert w_max == pytest.approx(368.2, abs=0.05)  # the doc's figure
    f_min = w_max / 0.6
    with pytest.raises(ScanvibError) as refused:
        simulate(flat.with_values("sensors", drive_acc_rate=500.0))
    message = str(refused.value)
    assert "\n" not in message and message.startswith("sensors.drive_acc_rate = 500 Hz")
    allowed = float(re.search(r"allowed: >= ([0-9.]+) Hz", message).group(1))  # type: ignore[union-attr]
    assert allowed == pytest.approx(f_min, abs=0.05)
    short = flat.with_values("simulation", duration=2.0)
    simulate(short.with_values("sensors", drive_acc_rate=math.ceil(f_min)))  # just above: runs


@pytest.fixture(scope="module")
def tuned(flat: Config, rig_run: LongRun) -> dict[str, SimulationResult]:
    return {
        "rig_design": rig_run.result,
        "paper_tuned": long_run(flat.with_values("controller", **PAPER_TUNED)).result,
    }


@pytest.mark.parametrize("name", ["rig_design", "paper_tuned"])
def test_tuned_designs_hold_the_30_s_suite_scan(
    flat: Config, tuned: dict[str, SimulationResult], name: str
) -> None:
    """No limit cycle (the project's detector), speed ripple (the standard deviation of
    ẋ_t − v_td over the scan window) ≤ 2 % of V_d, and |u| ≤ u_max throughout."""
    result = tuned[name]
    metrics = compute_metrics(result)
    window = result.t >= flat.simulation.window_start
    error = (result["drive_vel"] - result["ref_vel"])[window]
    ripple = float(error.std()) / flat.reference.speed
    print(f"{name}: ripple {ripple:.4f} V_d, u max {np.max(np.abs(result.samples[:, S_U])):.3f}")
    assert metrics["limit_cycle"] == 0.0
    assert ripple <= RIPPLE_MAX
    assert np.max(np.abs(result.samples[:, S_U])) <= flat.actuator.u_max
    assert np.max(np.abs(result["u"])) <= flat.actuator.u_max
