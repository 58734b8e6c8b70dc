"""Runs that fail must fail: the pre-run rules of scanvib.sim.simulate against long simulations.

Every verdict of a rule is checked against what the simulator does when the
rule is switched off (``check_loop=False``): a run the rule fails or refuses
grows without bound, a run it accepts stays bounded. The linear verdicts are
checked against :mod:`scanvib.analysis.stability` (the state-space model of
:mod:`scanvib.model.linear`, written independently of the loop's right-hand side).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from scanvib.analysis.stability import closed_loop_poles, max_real_part
from scanvib.config.params import PRESETS, Config
from scanvib.discrete.baselines import pi_design
from scanvib.discrete.sample_rate import check_sample_rate
from scanvib.discrete.sampled import design_discrete
from scanvib.errors import (
    DIVERGED,
    OK,
    RUNAWAY,
    SAMPLE_RATE,
    SAMPLED_UNSTABLE,
    STEP,
    UNSTABLE,
    ParameterError,
    RunFailedError,
    RunRefusedError,
    SimulationError,
)
from scanvib.export.c import export_c
from scanvib.model.linear import closed_loop_model
from scanvib.model.loop import pack
from scanvib.rig.scan import speed_command
from scanvib.sim.batch import simulate_many
from scanvib.sim.hybrid import run_design, simulate_sampled
from scanvib.sim.preflight import loop_poles, preflight, rk4_gain, screen_run
from scanvib.sim.simulate import simulate

PAPER = PRESETS["paper"]


def _long(config: Config, duration: float) -> Config:
    return config.with_values(
        "simulation", duration=duration, window_start=0.0, divergence_bound=1e40
    )


def _peak(result, name: str, t0: float, t1: float) -> float:  # type: ignore[no-untyped-def]
    t = result.t
    return float(np.max(np.abs(result[name][(t >= t0) & (t < t1)])))


@pytest.mark.parametrize("alpha", [1000.0, 2000.0, 5000.0])
def test_an_unstable_design_fails_at_once_and_grows_on_the_dead_zone_plant(alpha: float) -> None:
    design = PAPER.with_values("controller", alpha=alpha)
    sigma = max_real_part(design)
    assert sigma > 0.0  # unstable by the state-space analysis
    with pytest.raises(RunFailedError, match="closed loop is unstable") as info:
        simulate(design.with_values("simulation", duration=10.0))
    assert info.value.time == 0.0 and info.value.reason == UNSTABLE
    assert info.value.exit_status == 3
    # The nonlinear (dead-zone) run grows: at large amplitude the dead zone is negligible,
    # so the envelope grows by about e^{σ Δt} between two windows Δt apart.
    r = simulate(_long(design, 24.0), check_loop=False)
    early, late = _peak(r, "rel_acc", 2.0, 4.0), _peak(r, "rel_acc", 22.0, 24.0)
    assert late > early * math.exp(0.5 * sigma * 20.0)
    assert math.log(late / early) / 20.0 == pytest.approx(sigma, rel=0.1)


def _l1_gain(config: Config, output: str) -> float:
    """∫|h| + |D| of the linear closed loop from the disturbance δ to ``output`` (peak gain)."""
    m = closed_loop_model(config)
    i, j = m.output_index(output), m.input_index("disturbance")
    dt, n = 1e-4, 200_000  # 20 s: the slowest stable pole has decayed by far more than 1e-6
    step = expm(m.A * dt)
    x, total = m.B[:, j].copy(), 0.0
    for k in range(n):
        h = abs(m.C[i] @ x)
        total += h * (0.5 if k == 0 else 1.0) * dt  # trapezoid
        x = step @ x
    return total + abs(m.D[i, j])


@pytest.mark.parametrize("alpha", [20.0, 60.0, 400.0])
def test_a_stable_design_runs_and_stays_bounded_on_the_dead_zone_plant(alpha: float) -> None:
    """Bounded by the linear theory: the dead zone is the linear loop plus |δ| ≤ d on x̃̈_s."""
    design = PAPER.with_values("controller", alpha=alpha)
    assert max_real_part(design) < 0.0
    assert preflight(design) is None
    r = simulate(_long(design, 24.0))
    # Once the reference response has decayed, |x̃̈_s| ≤ (∫|h_δ→x̃̈_s| + |D|)·d.
    bound = _l1_gain(design, "rel_acc") * design.plant.d
    assert 0.0 < _peak(r, "rel_acc", 20.0, 24.0) <= bound * (1.0 + 1e-3)


def test_the_issue_example_is_a_failed_run_not_a_success() -> None:
    """``--alpha 5000 --duration 10``: 3404 m/s speed error, formerly exit 0."""
    config = PAPER.with_values("controller", alpha=5000.0).with_values("simulation", duration=10.0)
    r = simulate(config, check_loop=False)  # without the rule: a "successful" run ...
    assert np.max(np.abs(r["drive_vel"])) > 100.0  # ... of a runaway design
    with pytest.raises(SimulationError, match=r"t = 0 s.*unstable"):
        simulate(config)


@settings(max_examples=40)
@given(
    alpha=st.floats(0.0, 3000.0),
    beta=st.floats(1.0, 2000.0),
    T=st.floats(1e-3, 1.0),
    ks=st.floats(100.0, 1e5),
    cs=st.floats(0.0, 20.0),
    ff=st.booleans(),
)
def test_loop_poles_are_the_state_space_poles(alpha, beta, T, ks, cs, ff) -> None:  # type: ignore[no-untyped-def]
    config = PAPER.with_values("controller", alpha=alpha, beta=beta, T=T, feedforward=ff)
    config = config.with_values("plant", ks_ms=ks, cs_ms=cs)
    mine = np.sort_complex(loop_poles(config)[0])
    theirs = np.sort_complex(np.array([p.value for p in closed_loop_poles(config)]))
    scale = np.max(np.abs(theirs))
    assert np.max(np.abs(mine - theirs)) <= 1e-7 * scale


@settings(max_examples=60)
@given(
    alpha=st.floats(0.0, 6000.0),
    beta=st.floats(1.0, 3000.0),
    T=st.floats(1e-3, 1.0),
    dt=st.floats(1e-5, 1e-2),
    passive=st.booleans(),
)
def test_the_compiled_screen_never_contradicts_the_exact_rule(alpha, beta, T, dt, passive) -> None:  # type: ignore[no-untyped-def]
    config = PAPER.with_values(
        "controller", alpha=alpha, beta=beta, T=T, kind="passive" if passive else "paper"
    ).with_values("simulation", dt=dt, duration=max(3.0, 2 * dt))
    verdict = screen_run(pack(config), dt)
    failure = preflight(config)
    exact = OK if failure is None else failure.reason
    assert verdict == -1 or verdict == exact  # -1: left to the exact rule


def test_rk4_step_rule_is_exact_for_the_fastest_pole() -> None:
    with pytest.raises(RunRefusedError, match=r"simulation.dt = 0.008 s .*allowed: <= ") as info:
        simulate(PAPER.with_values("simulation", dt=0.008))
    assert info.value.reason == STEP and info.value.exit_status == 2
    limit = float(str(info.value).rsplit("<= ", 1)[1].split(" s")[0])
    fastest = min(p.value.real for p in closed_loop_poles(PAPER))  # a real pole, -368 1/s
    # Independently: classical RK4 on y' = λy is stable while λ·dt > -2.785 (real λ).
    assert limit == pytest.approx(2.785293563 / -fastest, rel=1e-3)
    above = _long(PAPER, 20.0).with_values("simulation", dt=limit * 1.02, divergence_bound=1e6)
    below = _long(PAPER, 20.0).with_values("simulation", dt=limit * 0.98)
    with pytest.raises(SimulationError, match="diverged"):
        simulate(above, check_loop=False)
    assert np.all(np.isfinite(simulate(below).data))
    assert rk4_gain(np.array([-2.785293563])) == pytest.approx(1.0, abs=1e-8)


def test_passive_drive_without_damping_runs_away() -> None:
    config = PAPER.with_values("controller", kind="passive", passive_input=0.1)
    config = config.with_values("plant", ct_mt=0.0)
    with pytest.raises(RunFailedError, match="without bound") as info:
        simulate(config)
    assert info.value.reason == RUNAWAY
    r = simulate(config, check_loop=False)
    b = config.plant.bt_mt
    assert r["drive_vel"][-1] == pytest.approx(b * 0.1 * r.t[-1], rel=1e-9)  # ẋ_t = (b_t/m_t)u t
    # With damping the same input settles at (b_t/c_t) u: not a failed run.
    assert preflight(config.with_values("plant", ct_mt=0.55)) is None


def test_one_sample_rate_rule_for_simulate_and_export_c(tmp_path) -> None:  # type: ignore[no-untyped-def]
    low = PAPER.with_values("controller", sample_rate=0.5)
    expected = r"controller.sample_rate = 0.5 Hz is too low for the design: .*allowed: >= 613.7 Hz"
    with pytest.raises(RunRefusedError, match=expected) as info:
        simulate(low)
    assert info.value.reason == SAMPLE_RATE
    with pytest.raises(ParameterError, match=expected):
        check_sample_rate(low)
    with pytest.raises(ParameterError, match=expected):
        export_c(PAPER, tmp_path / "c", sample_rate=0.5)
    assert not (tmp_path / "c").exists()
    w_max = max(p.natural_frequency for p in closed_loop_poles(PAPER))
    assert pytest.approx(w_max / 0.6, abs=0.05) == 613.7  # the limit is ω_max/0.6
    assert preflight(PAPER.with_values("controller", sample_rate=614.0)) is None


def test_spectral_radius_rule_agrees_with_the_hybrid_kernel() -> None:
    """α = 200: ω_max·h passes at 402 Hz, but the sampled loop is stable only above ~424 Hz."""
    base = PAPER.with_values("controller", alpha=200.0)
    with pytest.raises(RunRefusedError, match=r"sampled loop is unstable.*allowed: >= 424") as info:
        simulate(base.with_values("controller", sample_rate=420.0))
    assert info.value.reason == SAMPLE_RATE
    # On the linear plant (the spectral radius is a linear verdict): growth against decay.
    linear = base.with_values("plant", linear=True)
    unstable = _long(linear.with_values("controller", sample_rate=420.0), 20.0)
    stable = _long(linear.with_values("controller", sample_rate=430.0), 20.0)
    grows = simulate_sampled(unstable, check_loop=False)
    assert _peak(grows, "rel_acc", 18.0, 20.0) > 1e6 * _peak(grows, "rel_acc", 1.0, 3.0)
    settles = simulate(stable)
    assert _peak(settles, "rel_acc", 18.0, 20.0) < 1e-3 * _peak(settles, "rel_acc", 1.0, 3.0)


def test_a_baseline_with_an_unstable_sampled_loop_fails() -> None:
    config = PAPER.with_values("controller", sample_rate=1000.0)
    config = config.with_values("simulation", duration=2.0, divergence_bound=1e6)
    command = speed_command(config, 1000.0, 2000)
    fast = pi_design(config, bandwidth=3000.0)  # ω_c·h = 3: beyond the PI's sampled limit
    with pytest.raises(RunFailedError, match="sampled loop is unstable") as info:
        run_design(config, fast, command)
    assert info.value.reason == SAMPLED_UNSTABLE and info.value.time == 0.0
    with pytest.raises(SimulationError, match="diverged"):
        run_design(config, fast, command, check_loop=False)
    ok = run_design(config, pi_design(config), command)  # ω_c = ω of the reference
    assert np.all(np.isfinite(ok.data))


def test_batch_flags_each_failed_run_and_the_others_go_on() -> None:
    base = PAPER.with_values("simulation", duration=1.5, window_start=0.5)
    runs = [
        base,
        base.with_values("controller", alpha=5000.0),  # unstable
        base.with_values("simulation", dt=0.008),  # RK4 step too large
        base.with_values("controller", sample_rate=0.5),  # sample rate too low
        base.with_values("controller", kind="passive", passive_input=29.2).with_values(
            "simulation",
            divergence_bound=1.0,  # x_t passes 1 m: diverged during the run
        ),
        base.with_values("controller", alpha=400.0),
    ]
    batch = simulate_many(runs)
    assert list(batch.reason) == [OK, UNSTABLE, STEP, SAMPLE_RATE, DIVERGED, OK]
    assert list(batch.failed) == [False, True, True, True, True, False]
    assert batch.failure[0] == batch.failure[5] == ""
    assert batch.failure[1].startswith("unstable: ") and "Re p >= 0" in batch.failure[1]
    assert batch.failure[2].startswith("step: simulation.dt = 0.008 s")
    assert batch.failure[3].startswith("sample_rate: controller.sample_rate = 0.5 Hz")
    assert batch.failure[4].startswith("diverged")
    assert list(batch.diverged_at[1:4]) == [0.0, 0.0, 0.0]
    with pytest.raises(SimulationError) as info:
        simulate(runs[4])
    assert batch.diverged_at[4] == pytest.approx(info.value.time, rel=1e-9)
    assert np.all(np.isnan(batch.metrics[1:5]))
    for i in (0, 5):
        assert np.all(np.isfinite(batch.metrics[i][[0, 1, 2]]))
    # Each failure is the one a single run has.
    for i in (1, 2, 3):
        with pytest.raises((RunFailedError, RunRefusedError)) as single:
            simulate(runs[i])
        assert single.value.reason == batch.reason[i]


@pytest.mark.parametrize(
    ("section", "values"),
    [
        ("simulation", {"duration": 1e9}),
        ("simulation", {"dt": 1e-9}),
    ],
)
def test_sizes_are_refused_before_allocation(section: str, values: dict) -> None:  # type: ignore[type-arg]
    start = time.perf_counter()
    with pytest.raises(ParameterError, match="too large: it needs about"):
        simulate(PAPER.with_values(section, **values))
    assert time.perf_counter() - start < 1.0


def test_sensor_rates_and_batches_are_refused_before_allocation() -> None:
    mems = PRESETS["mems"]
    start = time.perf_counter()
    with pytest.raises(ParameterError, match=r"sensors\.drive_acc_rate = 1e"):
        simulate(mems.with_values("sensors", drive_acc_rate=1e9))
    with pytest.raises(ParameterError, match=r"a batch of 100000 runs"):
        simulate_many([PAPER.with_values("simulation", duration=3e4, save_every=1000)] * 100000)
    assert time.perf_counter() - start < 1.0


def test_a_raster_of_a_million_lines_builds_only_the_run() -> None:
    # 10**9 lines are refused now (the whole job must fit the time limit); 10**6 would still
    # build 4·10⁶ segments first if segments were built eagerly.
    mems = PRESETS["mems"].with_values("scan", pattern="raster", lines=10**6)
    mems = mems.with_values("simulation", duration=1.5, window_start=0.5)
    start = time.perf_counter()
    r = simulate(mems)
    assert r.t[-1] == pytest.approx(1.5)
    assert time.perf_counter() - start < 30.0  # the run itself; formerly 4·10⁹ segments first


# ---------------------------------------------------------------- no false fault alarms

NOISE = st.one_of(st.just(0.0), st.floats(1e-4, 1e-2))
LSB = st.one_of(st.just(0.0), st.floats(1e-4, 0.5))
#: Ranges from 2 m/s², 4x the run's peak drive acceleration (0.47 m/s²): a drive accelerometer
#: that clips in motion starves the loop, which runs away (a failed run, not a sensor fault);
#: readings clipped at full scale are checked in test_readings_clipped_at_rest_repeat_...
RANGE = st.one_of(st.just(math.inf), st.floats(2.0, 20.0))
RATE = st.one_of(st.just(0.0), st.sampled_from([650.0, 800.0, 1000.0, 3000.0]))


@settings(max_examples=12)
@given(
    enabled=st.booleans(),
    noise=st.tuples(NOISE, NOISE),
    lsb=st.tuples(LSB, LSB),
    full=st.tuples(RANGE, RANGE),
    bias=st.tuples(st.floats(-15.0, 15.0), st.floats(-15.0, 15.0)),
    rate=st.tuples(RATE, RATE),
    encoder=st.one_of(st.just(0.0), st.floats(1e-7, 1e-3)),
    calibrate=st.booleans(),
    seed=st.integers(0, 1000),
)
@example(  # ideal readings: the mems preset with its sensors off (14.5 % in fallback, once)
    enabled=False, noise=(0.0, 0.0), lsb=(0.0, 0.0), full=(math.inf, math.inf),
    bias=(0.0, 0.0), rate=(0.0, 0.0), encoder=0.0, calibrate=True, seed=0,
)  # fmt: skip
@example(  # quantized, noise-free, and an offset beyond the spike threshold
    enabled=True, noise=(0.0, 0.0), lsb=(0.01, 0.01), full=(math.inf, math.inf),
    bias=(12.0, -12.0), rate=(0.0, 0.0), encoder=1e-5, calibrate=True, seed=0,
)  # fmt: skip
@example(  # noisy, quantized, ranged: the MEMS parts with their offsets
    enabled=True, noise=(4e-3, 4e-3), lsb=(6e-4, 6e-4), full=(19.6, 19.6),
    bias=(0.49, -0.49), rate=(0.0, 0.0), encoder=3.8e-5, calibrate=True, seed=1,
)  # fmt: skip
@example(  # slow sensors: each reading held for 1.5 controller samples
    enabled=True, noise=(4e-3, 4e-3), lsb=(6e-4, 6e-4), full=(19.6, 19.6),
    bias=(0.5, -0.5), rate=(650.0, 700.0), encoder=0.0, calibrate=True, seed=2,
)  # fmt: skip
def test_fault_free_readings_of_any_kind_raise_no_fault(  # type: ignore[no-untyped-def]
    enabled, noise, lsb, full, bias, rate, encoder, calibrate, seed
) -> None:
    mems = PRESETS["mems"]  # spike 10 m/s², stuck after 25 repeats
    assert mems.faults.kind == "none"
    if not calibrate:
        # Uncalibrated, an offset δ in x̃̈_s moves the set speed by αT²δ (0.6 m/s per m/s²), and
        # the drive then truly accelerates at more than the 10 m/s² spike threshold, which the
        # encoder check rightly takes as implausible: keep the offsets in the MEMS ±0.05 g.
        bias = (bias[0] / 30.0, bias[1] / 30.0)
    # An accelerometer that clips at rest or in motion (|offset| + 4σ + 1 m/s², twice the run's
    # peak acceleration, beyond its range) starves the loop of that feedback and the loop may run
    # away: a setting that cannot work, not a sensor fault (clipping: the test below).
    for i, density in enumerate(noise):
        sigma = density * math.sqrt(max(rate[i], 1000.0) / 2.0) if enabled else 0.0
        assume(abs(bias[i]) + 4.0 * sigma + 1.0 < full[i])
    config = mems.with_values(
        "sensors", enabled=enabled, drive_acc_noise=noise[0], head_acc_noise=noise[1],
        drive_acc_lsb=lsb[0], head_acc_lsb=lsb[1], drive_acc_range=full[0],
        head_acc_range=full[1], drive_acc_bias=bias[0], head_acc_bias=bias[1],
        drive_acc_rate=rate[0], head_acc_rate=rate[1], encoder_resolution=encoder,
        calibrate_bias=calibrate, seed=seed,
    ).with_values("simulation", duration=1.5, window_start=0.5)  # fmt: skip
    r = simulate_sampled(config, check_loop=False)  # clipped sensors may not control well
    assert r.fault is not None and int(r.fault.sum()) == 0


def test_an_accelerometer_slower_than_the_rule_allows_is_refused() -> None:
    """At 100 Hz the held readings destabilise the 1 kHz loop: refused, not a spike storm."""
    slow = PRESETS["mems"].with_values("sensors", drive_acc_rate=100.0)
    slow = slow.with_values("simulation", duration=1.5, window_start=0.5)
    with pytest.raises(RunRefusedError, match=r"sensors.drive_acc_rate = 100 Hz is too low"):
        simulate(slow)
    free = simulate_sampled(
        slow.with_values("controller", spike_threshold=math.inf), check_loop=False
    )
    assert np.max(np.abs(free["drive_vel"])) > 10 * slow.reference.speed  # it runs away


def test_readings_clipped_at_rest_repeat_without_a_stuck_alarm() -> None:
    """A head accelerometer saturated at rest reads its full scale, sample after sample."""
    mems = PRESETS["mems"].with_values("simulation", duration=1.5, window_start=0.5)
    clipped = mems.with_values("sensors", head_acc_range=0.3, head_acc_bias=0.5)
    design = design_discrete(clipped)
    assert design.stuck == 25 and design.clip[1] == pytest.approx(0.3, abs=1e-3)
    r = simulate_sampled(clipped, check_loop=False)
    head = r.samples[:, 3]
    assert np.mean(np.abs(head) >= design.clip[1]) > 0.9  # clipped nearly all the time
    assert int(r.fault.sum()) == 0
    # Without the clip level the same readings would be taken for a stuck sensor.
    blind = dataclasses.replace(design, clip=np.full(2, math.inf))
    assert int(simulate_sampled(clipped, design=blind, check_loop=False).fault.sum()) > 0
