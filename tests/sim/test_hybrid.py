"""The hybrid simulation under rig conditions: faults, offsets, friction, surfaces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scanvib.config.params import PRESETS, Config
from scanvib.sim.hybrid import simulate_sampled
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.results import SimulationResult
from scanvib.sim.simulate import simulate


@pytest.fixture
def mems() -> Config:
    return PRESETS["mems"]


@pytest.fixture(scope="module")
def mems_free() -> SimulationResult:
    """The fault-free run of preset mems."""
    return simulate_sampled(PRESETS["mems"])


def effective_stuck_samples(config: Config) -> int:
    """The stuck threshold of docs/model.md section 8 for noisy, quantised accelerometers.

    Two readings of one acceleration with noise σ = σ_d·√(f/2) and step q ≪ σ coincide
    with probability p ≈ q/(2√π·σ); n repeats then happen by chance about f·pⁿ⁻¹ times a
    second, so alarming at most 10⁻³ times an hour needs n ≥ k_min, and the threshold is
    max(stuck_samples, k_min) (the sensors sample at the controller's rate here).
    """
    s, f = config.sensors, config.controller.sample_rate
    sigma = s.head_acc_noise * math.sqrt(f / 2.0)
    p = s.head_acc_lsb / (2.0 * math.sqrt(math.pi) * sigma)
    k_min = 1 + math.ceil(math.log(1e-3 / (3600.0 * f)) / math.log(p))
    return max(config.controller.stuck_samples, k_min)


def expected_flags(config: Config, n: int, encoder_jump: float) -> np.ndarray:
    """The fallback flag per sample from the documented detector (docs/model.md, section 8).

    Bad samples, from the injected pattern (``FaultParams``): dropout, every other sample
    NaN from the first (k0, k0+2, …); nan, all of [k0, k1); spike, k0 only; a stuck
    accelerometer repeats its reading of k0, so sample k0+j is its j-th repeat, bad from
    j = n_stuck on; a stuck encoder is never flagged for repeating, only for the jump at
    its release if that exceeds what an acceleration of spike_threshold carries in one
    sample. The flag rises at the first bad sample and falls after recover_samples
    healthy samples in a row.
    """
    f, c = config.faults, config.controller
    k0 = round(f.start * c.sample_rate)
    k1 = k0 + round(f.duration * c.sample_rate)
    bad = np.zeros(n, dtype=bool)
    if f.kind == "dropout":
        bad[k0:k1:2] = True
    elif f.kind == "nan":
        bad[k0:k1] = True
    elif f.kind == "spike":
        bad[k0] = True
    elif f.signal != "drive_vel":
        bad[k0 + effective_stuck_samples(config) : k1] = True
    else:
        bad[k1] = encoder_jump > c.spike_threshold / c.sample_rate
    flags = np.zeros(n, dtype=bool)
    fault, ok = False, 0
    for k in range(n):
        ok = 0 if bad[k] else ok + 1
        fault = bool(bad[k]) or (fault and ok < c.recover_samples)
        flags[k] = fault
    return flags


@pytest.mark.parametrize("kind", ["dropout", "nan", "stuck", "spike"])
@pytest.mark.parametrize("signal", ["drive_acc", "head_acc", "drive_vel"])
def test_sensor_faults_never_reach_the_motor(
    mems: Config, mems_free: SimulationResult, kind: str, signal: str
) -> None:
    config = mems.with_values("faults", kind=kind, signal=signal, start=1.5, duration=0.1)
    r = simulate_sampled(config)
    assert np.all(np.isfinite(r["u"])) and np.all(np.isfinite(r["drive_vel"]))
    before = r.t < 1.5  # the fault cannot act before it starts
    assert np.array_equal(r.data[before], mems_free.data[before])
    # The flag at every sample equals the documented detector's, e.g. a stuck accelerometer
    # is flagged exactly at sample k0 + 25 (t = 1.525 s) and not one sample earlier.
    vel = r.samples[:, 1]  # the encoder readings, as the controller got them
    k0, k1 = 1500, 1600
    expected = expected_flags(config, r.samples.shape[0], abs(vel[k1] - vel[k1 - 1]))
    n_sub = round(1e-3 / mems.simulation.dt)
    assert np.array_equal(r.fault[:-1:n_sub].astype(bool), expected)
    assert expected.any() == (kind != "stuck" or signal != "drive_vel")
    if kind == "stuck" and signal != "drive_vel":
        assert np.flatnonzero(expected)[0] == k0 + mems.controller.stuck_samples
    # While the fallback holds u = (m_t/b_t)(v̇_td + (c_t/m_t)v_td), Eq. (1) gives
    # d/dt(ẋ_t - v_td) = -(c_t/m_t)(ẋ_t - v_td): the speed error decays from its value at
    # detection, whatever the failed sensor reads. Tolerance: the settled reference still
    # moves by V_d(1 + ωt)e^(-ωt) < 1e-7 m/s after 1.5 s.
    on = r.fault.astype(bool)
    if on.any():
        e = r["drive_vel"] - r["ref_vel"]
        i0 = np.flatnonzero(on)[0]
        held = slice(i0, np.flatnonzero(on)[-1] + 1)
        decay = e[i0] * np.exp(-mems.plant.ct_mt * (r.t[held] - r.t[i0]))
        assert np.max(np.abs(e[held] - decay)) < 1e-7
        assert abs(e[i0]) > 1e-3  # the check is not made on a vanishing error


def test_fallback_holds_the_velocity_matched_input(mems: Config) -> None:
    config = mems.with_values("faults", kind="nan", signal="head_acc", start=2.0, duration=0.3)
    r = simulate_sampled(config)
    inside = (r.t > 2.05) & (r.t < 2.29)
    p = mems.plant
    # The reference has settled by 2 s, so the fallback is (c_t/b_t)·v_td.
    expected = p.ct_mt / p.bt_mt * r["ref_vel"][inside] + r["ref_acc"][inside] / p.bt_mt
    assert np.allclose(r["u"][inside], expected, rtol=1e-9, atol=1e-12)
    assert np.all(r.fault[inside] == 1)


@pytest.mark.parametrize(("drive_bias", "head_bias"), [(0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)])
def test_offsets_are_calibrated_out(paper: Config, drive_bias: float, head_bias: float) -> None:
    """With ±0.5 m/s² offsets, calibration keeps the final speed within 1% of V_d.

    Noise-free sensors isolate the offset handling; without calibration the
    offset δ in x̃̈_s shifts the speed by the estimator's DC gain αT²δ.
    """
    config = paper.with_values("controller", sample_rate=1000.0)
    config = config.with_values(
        "sensors", enabled=True, drive_acc_bias=drive_bias, head_acc_bias=head_bias
    )
    speed = config.reference.speed
    on = compute_metrics(simulate_sampled(config))
    assert abs(on["speed_error_final"]) < 0.01 * speed
    # Without calibration, on the linear plant the steady state is analytic: the
    # offset δ_s = head - drive of x̃̈_s enters x̃̇_t through αT², the drive
    # offset δ_d enters x̃̈_t; with u = (c_t/b_t)v, Eq. (17) at rest gives
    # v (β + c_t/m_t) = β (V_d + αT²δ_s) - 2δ_d.
    linear = config.with_values("plant", linear=True).with_values("sensors", calibrate_bias=False)
    off = compute_metrics(simulate_sampled(linear.with_values("simulation", duration=6.0)))
    c, a = config.controller, config.plant.ct_mt
    v = (c.beta * (speed + c.alpha * c.T**2 * (head_bias - drive_bias)) - 2 * drive_bias) / (
        c.beta + a
    )
    assert off["speed_error_final"] == pytest.approx(v - speed, rel=1e-3, abs=1e-6)


@pytest.mark.parametrize("law", ["deadzone", "coulomb", "viscous_coulomb"])
def test_friction_laws_reduce_to_the_linear_model(paper: Config, law: str) -> None:
    frictionless = paper.with_values(
        "plant", friction=law, d=0.0, friction_static=0.0, friction_coulomb=0.0,
        friction_viscous=0.0,
    )  # fmt: skip
    linear = simulate(paper.with_values("plant", linear=True))
    r = simulate(frictionless)
    assert np.max(np.abs(r["rel_pos"] - linear["rel_pos"])) == 0.0


def test_coulomb_friction_sticks_and_slips(paper: Config) -> None:
    """Karnopp's law (docs/model.md, section 2): the head rests until the strip's pull
    reaches the break-away level f_s, then slides against the kinetic level f_k."""
    p = paper.plant
    r = simulate(paper.with_values("plant", friction="coulomb"))
    head_vel = r["drive_vel"] + r["rel_vel"]
    head_pos = r["drive_pos"] + r["rel_pos"]
    head_acc = r["drive_acc"] + r["rel_acc"]
    # While the head rests, x̃_s = -x_t and the pull is g = (c_s/m_s)ẋ_t + (k_s/m_s)x_t:
    # from the drive alone, the pull first exceeds f_s at row `breakaway`.
    pull_at_rest = p.cs_ms * r["drive_vel"] + p.ks_ms * r["drive_pos"]
    breakaway = int(np.argmax(pull_at_rest > p.friction_static))
    assert 0.05 < r.t[breakaway] < 0.5
    rest = slice(0, breakaway)  # sticking: no motion relative to the plate
    assert np.max(np.abs(head_vel[rest])) < 1e-12 and np.max(np.abs(head_pos[rest])) < 1e-12
    assert np.all(head_acc[rest] == 0.0)
    assert head_acc[breakaway] > 0.0  # it moves as soon as the pull exceeds f_s
    # Sliding (|ẋ_s| ≥ v_stick): the friction, pull minus head acceleration, is f_k·sign(ẋ_s).
    g = -p.cs_ms * r["rel_vel"] - p.ks_ms * r["rel_pos"]
    slip = np.abs(head_vel) >= p.stick_velocity
    friction = g[slip] - head_acc[slip]
    assert np.mean(slip) > 0.9
    np.testing.assert_allclose(friction, p.friction_coulomb * np.sign(head_vel[slip]), atol=1e-9)


def test_sine_surface_gives_the_analytic_head_response(paper: Config) -> None:
    """The passive head on the linear plant follows |H(jω)|·N·A·κ at ω = κ·V_d.

    Eq. (5) with δ = a_d = -(N/m_s)·A·κ·cos(κ·x_s), κ = 2π/λ (docs/model.md, section 8):
    at constant drive speed the steady x̃_s is Re(-N·A·κ·H(jω)·e^(jκx_t)) with
    H(s) = 1/(s² + (c_s/m_s)s + k_s/m_s). A stiff drive (c_t/m_t = b_t/m_t = 55 1/s)
    reaches V_d within 0.1 s; the strip's start-up transient decays as e^(-0.94 t) (a few
    % of the response at 8 s, at 50 rad/s, which the 4 s fit at ω = 63 rad/s rejects);
    κ·x̃_s ≈ 0.02 makes the feedback of x̃_s into the phase of a_d a second-order effect
    (1e-4). The plate's table (λ/64 grid, central-difference slope, linear interpolation)
    scales the sine by at most (2π/64)²/3 + (2π/64)²/8 = 0.45%: tolerance 1%.
    """
    amp, lam = 2e-6, 5e-3
    config = paper.with_values("controller", sample_rate=1000.0, kind="passive")
    config = config.with_values("plant", linear=True, ct_mt=55.0, bt_mt=55.0)
    config = config.with_values("surface", profile="sine", amplitude=amp, wavelength=lam)
    r = simulate_sampled(config.with_values("simulation", duration=12.0, window_start=0.0))
    p, kappa = config.plant, 2 * np.pi / lam
    w = kappa * config.reference.speed
    H = 1.0 / (p.ks_ms - w**2 + 1j * p.cs_ms * w)
    expected = -config.surface.normal_load * amp * kappa * H  # complex amplitude of x̃_s
    tail = r.t >= 8.0
    phase = kappa * r["drive_pos"][tail]
    basis = np.column_stack([np.cos(phase), np.sin(phase), np.ones(phase.size)])
    for column, scale in (("rel_pos", 1.0), ("rel_acc", -(w**2))):
        (c, s, _), *_ = np.linalg.lstsq(basis, r[column][tail], rcond=None)
        measured = complex(c, -s)  # y = Re(measured·e^(jκx_t))
        assert abs(measured / (scale * expected) - 1.0) < 0.01, (column, measured)


@pytest.mark.parametrize("profile", ["sine", "random", "bumps"])
def test_surfaces_excite_the_passive_head(paper: Config, profile: str) -> None:
    config = paper.with_values("controller", sample_rate=1000.0, kind="passive")
    flat = compute_metrics(simulate_sampled(config))
    rough = config.with_values("surface", profile=profile, bump_spacing=0.02)
    a = compute_metrics(simulate_sampled(rough))
    b = compute_metrics(simulate_sampled(rough))
    assert a == b  # deterministic under the seed
    assert a["vib_rms"] > flat["vib_rms"]


def test_raster_job_returns_to_the_start(paper: Config) -> None:
    config = paper.with_values("controller", sample_rate=1000.0)
    config = config.with_values("scan", pattern="raster", lines=2, line_length=0.05, dwell=0.5)
    config = config.with_values("simulation", duration=6.0)
    r = simulate_sampled(config)
    end_of_pass = np.argmin(np.abs(r.t - 1.5))
    # Requirement of a raster: each pass ends within 2% of the line length, and
    # the job comes back to within 1 mm of where it started.
    assert r["drive_pos"][end_of_pass] == pytest.approx(0.05, rel=0.02)
    assert abs(r["drive_pos"][np.argmin(np.abs(r.t - 3.0))]) < 1e-3
    assert abs(r["drive_pos"][-1]) < 1e-3
    assert np.min(r["drive_vel"]) == pytest.approx(-0.05, rel=0.05)


def test_recorded_samples_replay_exactly_through_the_controller_object(mems: Config) -> None:
    """One implementation: the Controller object reproduces the simulator's inputs bit for bit."""
    from scanvib.discrete.controller import Controller
    from scanvib.discrete.sampled import design_discrete
    from scanvib.rig import sensors

    config = mems.with_values("surface", profile="random").with_values("actuator", u_max=0.6)
    config = config.with_values("faults", kind="spike", signal="head_acc", start=1.2)
    r = simulate_sampled(config)
    ctrl = Controller(design_discrete(config))
    c = config.controller
    ctrl.offsets[:] = sensors.build(config.sensors, c.sample_rate, 3.0).offsets
    flagged = 0
    for t, vel, acc, head, command, u in r.samples:
        assert ctrl.step(vel, acc, head, command) == u, t
        flagged += ctrl.fault
    assert flagged > 0 and np.max(np.abs(r.samples[:, 5])) == pytest.approx(0.6)


def test_the_kernel_keeps_every_nth_substep_row_and_the_last(mems: Config) -> None:
    short = mems.with_values("simulation", duration=0.5, window_start=0.2)
    short = short.with_values("faults", kind="spike", signal="head_acc", start=0.1)
    every = simulate_sampled(short)
    sparse = simulate_sampled(short.with_values("simulation", save_every=7))
    n = every.data.shape[0]  # all sub-step rows and the final one
    assert n == 500 * 10 + 1
    keep = sorted(set(range(0, n, 7)) | {n - 1})
    assert sparse.data.tobytes() == every.data[keep].tobytes()
    assert sparse.fault.tobytes() == every.fault[keep].tobytes() and every.fault.any()
    assert sparse.samples.tobytes() == every.samples.tobytes()
