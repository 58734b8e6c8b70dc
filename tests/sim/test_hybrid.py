"""The hybrid simulation under rig conditions: faults, offsets, friction, surfaces."""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.config.params import PRESETS, Config
from scanvib.sim.hybrid import simulate_sampled
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.simulate import simulate


@pytest.fixture
def mems() -> Config:
    return PRESETS["mems"]


@pytest.mark.parametrize("kind", ["dropout", "nan", "stuck", "spike"])
@pytest.mark.parametrize("signal", ["drive_acc", "head_acc", "drive_vel"])
def test_sensor_faults_never_reach_the_motor(mems: Config, kind: str, signal: str) -> None:
    config = mems.with_values("faults", kind=kind, signal=signal, start=1.5, duration=0.1)
    r = simulate_sampled(config)
    assert np.all(np.isfinite(r["u"])) and np.all(np.isfinite(r["drive_vel"]))
    assert np.max(np.abs(r["drive_vel"])) < 2 * mems.reference.speed
    t, flag = r.t, r.fault
    assert flag[t < 1.5].max() == 0  # no false alarm before the fault
    assert flag[t > 1.75].max() == 0  # control resumes after it
    encoder_stuck = kind == "stuck" and signal == "drive_vel"
    if not encoder_stuck:  # a repeated encoder count is normal, so it is not flagged
        # A stuck reading is flagged once it has repeated stuck_samples times: the frozen
        # value is read at samples k0, k0+1, ..., so the flag rises at sample k0 + n.
        h = 1.0 / mems.controller.sample_rate
        n = mems.controller.stuck_samples if kind == "stuck" else 0
        first = (t >= 1.5) & (t < 1.5 + (n + 2) * h)
        assert flag[first].max() == 1
        if kind == "stuck":  # and not before it has repeated n times
            assert flag[(t >= 1.5) & (t < 1.5 + (n - 1) * h)].max() == 0
        assert flag[(t >= 1.5) & (t < 1.6)].max() == 1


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
    r = simulate(paper.with_values("plant", friction="coulomb"))
    head_vel = r["drive_vel"] + r["rel_vel"]
    stuck = np.abs(head_vel) < paper.plant.stick_velocity
    assert 0.0 < np.mean(stuck) < 1.0 and np.all(np.isfinite(r.data))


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
