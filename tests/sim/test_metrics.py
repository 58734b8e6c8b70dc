"""Metrics on synthetic signals with known values, against independent NumPy references."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numba import njit

from scanvib.config.params import Config
from scanvib.model.loop import COLUMNS
from scanvib.sim.metrics import (
    HULL_CAPACITY,
    METRIC_NAMES,
    N_ACC,
    N_METRICS,
    SETTLING_BAND,
    MetricWindow,
    compute_metrics,
    detrended_peak_to_peak,
    hull_sizes,
    make_window,
    metric_window,
    metrics_add,
    metrics_dict,
    metrics_finish,
    metrics_of_rows,
    metrics_reserve,
    metrics_start,
    new_hull,
    rms,
    settling_time,
)
from scanvib.sim.simulate import SimulationResult

POS = COLUMNS.index("rel_pos")
PTP = METRIC_NAMES.index("rel_pos_pp_detrended")

#: Pure-Python kernels (``NUMBA_DISABLE_JIT=1``, ``make mutation``) would take minutes here.
slow_without_jit = pytest.mark.skipif(numba.config.DISABLE_JIT, reason="minutes without numba")


def synthetic(config: Config, **columns: np.ndarray) -> SimulationResult:
    t = columns["t"]
    data = np.zeros((t.size, len(COLUMNS)))
    for name, values in columns.items():
        data[:, COLUMNS.index(name)] = values
    return SimulationResult(config=config, data=data)


def reference_ptp(t: np.ndarray, x: np.ndarray) -> float:
    """Two-pass centred least squares in extended precision, all residuals ranked."""
    tl, xl = t.astype(np.longdouble), x.astype(np.longdouble)
    dt, dx = tl - tl.mean(), xl - xl.mean()
    s_tt = np.sum(dt * dt)
    slope = np.sum(dt * dx) / s_tt if s_tt > 0 else 0.0
    r = dx - slope * dt
    return float(r.max() - r.min())


@njit
def stream(t: np.ndarray, x: np.ndarray, win: MetricWindow) -> tuple[float, int, int, int, int]:
    """Rows built one at a time (no trajectory): (ptp, n_upper, n_lower, cap_upper, cap_lower)."""
    acc = np.empty(N_ACC)
    row = np.zeros(len(COLUMNS))
    out = np.empty(N_METRICS)
    hull = new_hull()
    metrics_start(acc)
    for i in range(t.size):
        row[0] = t[i]
        row[POS] = x[i]
        hull = metrics_reserve(acc, hull)
        metrics_add(acc, row, win, hull)
    metrics_finish(acc, win, hull, out)
    n_up, n_lo = hull_sizes(acc)
    return out[PTP], n_up, n_lo, hull.upper.shape[0], hull.lower.shape[0]


def test_metrics_of_known_signals(paper: Config) -> None:
    t = np.linspace(0.0, 3.0, 30001)
    amp, freq = 0.7, 8.0  # whole periods inside the window [1, 3] s
    tau, v = 0.2, paper.reference.speed
    drive_vel = v * (1 - np.exp(-t / tau))
    result = synthetic(
        paper,
        t=t,
        rel_acc=amp * np.sin(2 * np.pi * freq * t),
        # cos(2πf t) is orthogonal to (t - 2) and to 1 on [1, 3] s, so the
        # least-squares line of this signal is exactly the trend 1e-3 t.
        rel_pos=1e-3 * t + 2e-5 * np.cos(2 * np.pi * freq * t),
        drive_vel=drive_vel,
        ref_vel=drive_vel + 0.01 * np.exp(-t),
        u=np.full_like(t, 2.0),
    )
    m = compute_metrics(result)
    assert set(m) == set(METRIC_NAMES)
    assert m["vib_rms"] == pytest.approx(amp / np.sqrt(2), rel=1e-4)
    # Sampled every 1e-4 s, the sine's crest is missed by at most half a sample:
    # 1 - cos(π f Δt) = 3.2e-6 of the amplitude.
    assert m["vib_peak"] == pytest.approx(amp, rel=1 - np.cos(np.pi * freq * 1e-4))
    # The linear trend is removed; what remains is the cosine, peak-to-peak 4e-5 m.
    assert m["rel_pos_pp_detrended"] == pytest.approx(4e-5, rel=1e-6)
    assert m["speed_error_final"] == pytest.approx(-v * np.exp(-3.0 / tau), rel=1e-9)
    assert m["speed_error_max"] == pytest.approx(0.01, rel=1e-9)
    assert m["settling_time"] == pytest.approx(tau * np.log(1 / 0.02), abs=1e-4)
    assert m["u_max"] == 2.0
    assert m["u_energy"] == pytest.approx(4.0 * 3.0, rel=1e-12)
    # Mean squares against the integral means. A sample mean of g over n uniform
    # samples of [a, b] differs from the integral mean by < 2 max|g| / n (ends and
    # the grid's offset from a, each at most one sample's weight).
    a, b, w = 1.0 + 2.0 / 3.0 * 2.0, 3.0, 4 * np.pi * freq
    n_tail = int(np.sum(t >= a))
    tail_ms = amp**2 * (0.5 - (np.sin(w * b) - np.sin(w * a)) / (2 * w * (b - a)))
    assert abs(m["vib_rms_tail"] ** 2 - tail_ms) < 2 * amp**2 / n_tail  # type: ignore[operator]
    err_ms = 1e-4 * (np.exp(-2.0) - np.exp(-6.0)) / (2 * 2.0)
    assert abs(m["speed_error_rms"] ** 2 - err_ms) < 2 * 1e-4 * np.exp(-2.0) / 20001  # type: ignore[operator]


def test_settling_time_edge_cases() -> None:
    t = np.linspace(0, 1, 11)
    assert settling_time(t, np.ones(11), 1.0, 0.02) == 0.0
    v = np.ones(11)
    v[-1] = 0.5
    assert settling_time(t, v, 1.0, 0.02) is None
    v = np.ones(11)
    v[3] = 1.1  # leaves the band once, then stays inside
    assert settling_time(t, v, 1.0, 0.02) == pytest.approx(0.4)


# ---------------------------------------------------------------- detrended peak-to-peak


@given(
    n=st.integers(3, 3000),
    t0=st.floats(0.0, 600.0),
    dt=st.floats(1e-5, 1e-2),
    amp=st.floats(1e-8, 1e-2),
    cycles=st.floats(0.1, 200.0),
    trend=st.floats(-100.0, 100.0),  # the trend's rise over the window, in amplitudes
    offset=st.floats(-1e-2, 1e-2),
    noise=st.floats(0.0, 2.0),  # noise standard deviation, in amplitudes
    seed=st.integers(0, 2**32 - 1),
)
def test_detrended_ptp_equals_a_two_pass_reference(
    n: int, t0: float, dt: float, amp: float, cycles: float, trend: float, offset: float,
    noise: float, seed: int,
) -> None:  # fmt: skip
    t = t0 + dt * np.arange(n)
    span = t[-1] - t[0]
    rng = np.random.default_rng(seed)
    x = (
        offset
        + trend * amp * (t - t0) / span
        + amp * np.sin(2 * np.pi * cycles * (t - t0) / span + rng.uniform(0, 2 * np.pi))
        + noise * amp * rng.standard_normal(n)
    )
    ref = reference_ptp(t, x)
    # Each residual is a difference of numbers as large as the range of x, so it
    # carries ~eps·range(x) of rounding in any float64 method: that floor (45 eps)
    # matters only when trend and data hide a much smaller peak-to-peak (e.g. n = 3).
    floor = 1e-14 * np.ptp(x)
    assert detrended_peak_to_peak(t, x) == pytest.approx(ref, rel=1e-12, abs=floor)
    # The streaming path, one row at a time, is the same computation.
    got = stream(t, x, metric_window(t0, t[-1], 1.0))[0]
    assert got == pytest.approx(ref, rel=1e-12, abs=floor)


@pytest.mark.parametrize("sign", [1.0, -1.0])  # concave: every point on the upper hull; convex
def test_detrended_ptp_of_a_concave_signal_grows_the_hull(sign: float) -> None:
    n = 2000
    t = np.linspace(1.0, 2.0, n)
    x = sign * np.sqrt(t)
    ptp, n_up, n_lo, cap_up, cap_lo = stream(t, x, metric_window(0.0, 2.0, 1.0))
    assert ptp == pytest.approx(reference_ptp(t, x), rel=1e-12)
    assert detrended_peak_to_peak(t, x) == pytest.approx(reference_ptp(t, x), rel=1e-12)
    full, chord = (n_up, n_lo) if sign > 0 else (n_lo, n_up)
    assert full == n and chord == 2  # strictly concave: all points; the other side: the ends
    assert (cap_up if sign > 0 else cap_lo) == 2048  # 64 doubled five times
    assert (cap_lo if sign > 0 else cap_up) == HULL_CAPACITY


def test_detrended_ptp_degenerate_inputs() -> None:
    # Two points: the line goes through both.
    t2, x2 = np.array([3.0, 3.5]), np.array([1e-3, -2e-3])
    assert abs(detrended_peak_to_peak(t2, x2)) <= 1e-12 * 3e-3
    t = np.linspace(10.0, 11.0, 101)
    assert detrended_peak_to_peak(t, np.full(t.size, 0.3)) == 0.0  # constant: exactly 0
    collinear = 0.25 - 7.0 * t
    assert abs(detrended_peak_to_peak(t, collinear)) <= 1e-12 * np.ptp(collinear)
    assert detrended_peak_to_peak(t[:1], t[:1]) == 0.0
    assert detrended_peak_to_peak(t[:0], t[:0]) == 0.0
    # Samples in any order (sorted first), repeated times included.
    rng = np.random.default_rng(7)
    tr = np.round(rng.uniform(0.0, 1.0, 500), 2)
    xr = np.sin(9.0 * tr) + rng.standard_normal(500)
    assert detrended_peak_to_peak(tr, xr) == pytest.approx(reference_ptp(tr, xr), rel=1e-12)
    xr[3] = math.nan
    assert math.isnan(detrended_peak_to_peak(tr, xr))


def decaying_scan(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """x̃_s of a scan window: a decaying 8 Hz oscillation, a slow drift and noise."""
    t = 1.0 + 1e-4 * np.arange(n)
    rng = np.random.default_rng(seed)
    x = 2e-5 * np.exp(-(t - 1.0) / 2.0) * np.sin(2 * np.pi * 8.0 * t) + 1e-6 * t
    return t, x + 1e-7 * rng.standard_normal(n)


@slow_without_jit
def test_hull_of_a_long_decaying_oscillation_stays_small() -> None:
    t, x = decaying_scan(1_000_000, seed=1)
    ptp, n_up, n_lo, cap_up, cap_lo = stream(t, x, metric_window(1.0, t[-1], 1.0))
    print(f"1e6 samples: hull sizes upper {n_up}, lower {n_lo}; capacities {cap_up}, {cap_lo}")
    assert n_up < 200 and n_lo < 200
    assert ptp == pytest.approx(reference_ptp(t, x), rel=1e-12)


@slow_without_jit
def test_metrics_of_5e6_rows_need_no_trajectory_scratch() -> None:
    # The old buffer held all 5e6 window points; the hull's capacity is the only
    # storage that can grow with n.
    t, x = decaying_scan(5_000_000, seed=2)
    ptp, n_up, n_lo, cap_up, cap_lo = stream(t, x, metric_window(1.0, t[-1], 1.0))
    print(f"5e6 samples: hull sizes upper {n_up}, lower {n_lo}; capacities {cap_up}, {cap_lo}")
    assert cap_up <= 1024 and cap_lo <= 1024
    assert math.isfinite(ptp) and ptp > 0.0


# ---------------------------------------------------------------- window metrics, streaming


@given(
    start=st.floats(0.0, 1e3),
    length=st.floats(0.0, 1e3),
    speed=st.floats(-1.0, 1.0),
)
def test_metric_window_and_its_kernel_twin_give_the_same_bits(
    start: float, length: float, speed: float
) -> None:
    win = metric_window(start, start + length, speed)
    assert make_window(start, start + length, speed) == win
    assert win.start <= win.tail_start <= start + length
    assert win.tail_start == pytest.approx(start + 2.0 * length / 3.0, rel=1e-15, abs=1e-300)


def noisy_rows(paper: Config, n: int, seed: int) -> SimulationResult:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 3.0, n))
    return synthetic(
        paper,
        t=t,
        rel_acc=rng.standard_normal(n),
        rel_pos=1e-4 * np.sqrt(t),  # concave: the hull grows
        drive_vel=rng.standard_normal(n),
        ref_vel=rng.standard_normal(n),
        u=rng.standard_normal(n),
    )


@pytest.mark.parametrize("fraction", [0.0, 1.0 / 3.0, 1.0])  # 1: the window is the last row
def test_window_metrics_equal_numpy_masks(paper: Config, fraction: float) -> None:
    result = noisy_rows(paper, 5000, seed=3)
    window_start = fraction * result.t[-1]
    config = paper.with_values("simulation", window_start=window_start)
    m = compute_metrics(SimulationResult(config=config, data=result.data))
    t = result.t
    tail = t >= window_start + (t[-1] - window_start) * 2.0 / 3.0
    window = t >= window_start
    acc, err = result["rel_acc"], result["drive_vel"] - result["ref_vel"]
    expect_tail = math.sqrt(np.mean(acc[tail] ** 2)) if tail.any() else math.nan
    expect_err = math.sqrt(np.mean(err[window] ** 2)) if window.any() else math.nan
    assert m["vib_rms_tail"] == pytest.approx(expect_tail, rel=1e-12, nan_ok=True)
    assert m["speed_error_rms"] == pytest.approx(expect_err, rel=1e-12, nan_ok=True)
    assert m["vib_rms"] == pytest.approx(math.sqrt(np.mean(acc[window] ** 2)), rel=1e-12)
    ptp = reference_ptp(t[window], result["rel_pos"][window]) if window.sum() > 1 else 0.0
    assert m["rel_pos_pp_detrended"] == pytest.approx(ptp, rel=1e-12)


def test_empty_window_and_tail_give_nan(paper: Config) -> None:
    result = noisy_rows(paper, 50, seed=4)
    out = metrics_of_rows(result.data, metric_window(5.0, 3.0, 0.1))  # window after the run
    m = dict(zip(METRIC_NAMES, out, strict=True))
    assert all(math.isnan(m[k]) for k in ("vib_rms", "vib_peak", "vib_rms_tail"))
    assert math.isnan(m["speed_error_rms"]) and m["rel_pos_pp_detrended"] == 0.0


def test_streaming_rows_one_by_one_equals_compute_metrics_bit_for_bit(paper: Config) -> None:
    result = noisy_rows(paper, 3000, seed=5)
    window_start, speed = 1.0, paper.reference.speed
    win = metric_window(window_start, result.t[-1], speed)
    acc, out, hull = np.empty(N_ACC), np.empty(N_METRICS), new_hull()
    metrics_start(acc)
    for row in result.data:
        hull = metrics_reserve(acc, hull)
        metrics_add(acc, row, win, hull)
    metrics_finish(acc, win, hull, out)
    assert hull.upper.shape[0] > HULL_CAPACITY  # the doubling happened mid-stream
    expected = compute_metrics(result)  # paper's window_start is 1 s
    assert paper.simulation.window_start == window_start
    got = np.array([math.nan if expected[k] is None else expected[k] for k in METRIC_NAMES])
    np.testing.assert_array_equal(out, got)
    np.testing.assert_array_equal(out, metrics_of_rows(result.data, win))


def test_adding_without_reserving_gives_nan_not_a_buffer_overrun(paper: Config) -> None:
    result = noisy_rows(paper, 300, seed=6)
    win = metric_window(0.0, 3.0, 1.0)
    acc, out, hull = np.empty(N_ACC), np.empty(N_METRICS), new_hull()
    metrics_start(acc)
    for row in result.data:
        metrics_add(acc, row, win, hull)  # no metrics_reserve: the concave side overflows
    metrics_finish(acc, win, hull, out)
    assert hull_sizes(acc)[0] <= HULL_CAPACITY
    assert math.isnan(out[PTP])


@slow_without_jit  # simulate() itself needs the compiled kernels
def test_finish_time_is_the_first_sample_past_the_line_or_at_rest_for_good() -> None:
    # An independent NumPy reading of the definition, on a step and on a raster job.
    from scanvib.config.params import PRESETS
    from scanvib.sim.simulate import simulate

    step = PRESETS["mems"].with_values("simulation", duration=4.0, window_start=1.0)
    result = simulate(step)
    t, x = result.t, result["drive_pos"]
    distance = step.reference.speed * t[-1] / 2.0
    expected = t[np.flatnonzero(x >= distance)[0]]
    assert compute_metrics(result)["finish_time"] == expected
    raster = PRESETS["mems"].with_values("scan", pattern="raster", line_length=0.01, lines=2)
    raster = raster.with_values("simulation", duration=4.0, window_start=0.5)
    result = simulate(raster)
    moving = np.flatnonzero(np.abs(result["drive_vel"]) > 0.02 * raster.reference.speed)
    got = compute_metrics(result)["finish_time"]
    if moving[-1] + 1 < result.t.size:
        assert got == result.t[moving[-1] + 1]
    else:
        assert got is None
    # A run too short to cover its line has not finished.
    short = simulate(step.with_values("simulation", duration=0.3, window_start=0.1))
    assert compute_metrics(short)["finish_time"] is None


# ---------------------------------------------------------------- definitions at their edges


def test_rms_is_the_root_mean_square() -> None:
    assert rms(np.array([3.0, -4.0])) == math.sqrt(12.5)
    assert rms(np.array([-2.0])) == 2.0  # one sample is its own RMS
    assert math.isnan(rms(np.array([])))
    # Integer samples are converted before squaring: 4e9² does not fit in int64.
    assert rms([4_000_000_000, -4_000_000_000]) == 4e9


def test_settling_band_edges_and_integer_samples() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0])
    # |v - target| equal to band·|target| is inside the band (≤).
    assert settling_time(t, np.array([2.0, 1.5, 0.5, 1.5]), 1.0, 0.5) == 1.0
    assert settling_time(t, np.array([2.0, 1.5, 0.4, 1.5]), 1.0, 0.5) == 3.0
    assert settling_time([0, 1, 2], [3, 1, 1], 1.0, 0.1) == 1.0


def test_metrics_dict_refuses_a_vector_of_another_length() -> None:
    with pytest.raises(ValueError):
        metrics_dict(np.zeros(N_METRICS - 1))
    m = metrics_dict(np.r_[np.arange(N_METRICS - 1.0), np.nan])
    assert m["finish_time"] is None and m["vib_peak"] == 1.0


def test_detrended_ptp_sorts_samples_out_of_time_order() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    x = 0.5 * t + np.array([0.0, 1.0, 0.0, 1.0, 0.0])
    expected = reference_ptp(t, x)
    for order in ([4, 2, 0, 1, 3], [0, 2, 1, 3, 4], [0, 4, 3, 2, 1]):
        assert detrended_peak_to_peak(t[order], x[order]) == pytest.approx(expected, rel=1e-12)
    assert detrended_peak_to_peak([0, 1, 2, 3, 4], [0, 2, 1, 3, 2]) == pytest.approx(
        reference_ptp(np.arange(5.0), np.array([0.0, 2.0, 1.0, 3.0, 2.0])), rel=1e-12
    )


def test_an_empty_window_divides_nothing_by_zero(paper: Config) -> None:
    import warnings

    result = noisy_rows(paper, 50, seed=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 0/0 on NumPy floats would warn
        out = metrics_of_rows(result.data, metric_window(5.0, 3.0, 0.1))
    assert np.isnan(out[[0, 1, 8, 9]]).all()
    # One row in the window: its own peak, RMS and error.
    one = metrics_of_rows(result.data, metric_window(result.t[-1], result.t[-1], 0.1))
    row = result.data[-1]
    a, err = row[COLUMNS.index("rel_acc")], row[COLUMNS.index("drive_vel")] - row[
        COLUMNS.index("ref_vel")
    ]  # fmt: skip
    assert one[1] == abs(a) and one[0] == pytest.approx(abs(a), rel=1e-15)
    assert one[9] == pytest.approx(abs(err), rel=1e-15) and one[8] == pytest.approx(abs(a))


def ramp_run(config: Config, t: np.ndarray, drive_pos: np.ndarray, drive_vel: np.ndarray):  # type: ignore[no-untyped-def]
    return synthetic(config, t=t, drive_pos=drive_pos, drive_vel=drive_vel)


def test_finish_time_of_a_step_is_the_first_row_at_the_line_length(paper: Config) -> None:
    v = paper.reference.speed
    t = np.linspace(0.0, 4.0, 41)
    distance = v * 4.0 / 2.0  # D = V_d·t_end/2
    assert metric_window(1.0, 4.0, v).distance == distance
    x = np.minimum(v * t, 1.5 * distance)
    x[12] = distance  # a row exactly at D finishes the scan (≥)
    x[11] = distance - 1e-9
    m = compute_metrics(ramp_run(paper, t, x, np.full(t.size, v)))
    assert m["finish_time"] == t[12]
    short = compute_metrics(ramp_run(paper, t, 0.2 * v * t, np.full(t.size, v)))
    assert short["finish_time"] is None


def test_finish_time_of_a_raster_job_is_the_first_row_at_rest_for_good(paper: Config) -> None:
    sampled = paper.with_values("controller", sample_rate=1000.0)
    raster = sampled.with_values("scan", pattern="raster")
    v = raster.reference.speed
    assert math.isnan(metric_window(1.0, 4.0, v, raster=True).distance)
    t = np.linspace(0.0, 4.0, 41)
    band = SETTLING_BAND * v  # at rest: |ẋ_t| ≤ 2 % V_d
    vel = np.full(t.size, v)
    vel[10:15] = 0.0  # a stop between lines: not the finish
    vel[30:] = [band, 0.5 * band, -band, *([0.0] * 8)]  # at the band is at rest
    x = np.cumsum(vel) * 0.1  # far past any step's line length
    m = compute_metrics(ramp_run(raster, t, x, vel))
    assert m["finish_time"] == t[30]
    # Still moving at 3 % V_d (outside the band) on the last row: not finished.
    vel[-1] = 1.5 * band
    assert compute_metrics(ramp_run(raster, t, x, vel))["finish_time"] is None
    # The same rows as a step scan finish when x_t reaches D instead.
    step = compute_metrics(ramp_run(sampled, t, x, vel))
    assert step["finish_time"] == t[np.flatnonzero(x >= v * 4.0 / 2.0)[0]]


def test_metrics_of_a_single_row_run_use_its_time_as_the_end(paper: Config) -> None:
    config = paper.with_values("simulation", window_start=0.0)
    v = config.reference.speed
    one = compute_metrics(ramp_run(config, np.array([2.0]), np.array([v]), np.array([v])))
    assert one["finish_time"] == 2.0  # D = V_d·2/2 = V_d: reached
    half = compute_metrics(ramp_run(config, np.array([2.0]), np.array([v / 2]), np.array([v])))
    assert half["finish_time"] is None  # short of D = V_d (not of the window start's 0)
    empty = SimulationResult(config=config, data=np.zeros((0, len(COLUMNS))))
    assert math.isnan(compute_metrics(empty)["vib_rms"])  # type: ignore[arg-type]


def test_a_sustained_speed_oscillation_in_the_tail_is_a_limit_cycle(paper: Config) -> None:
    v, amp, freq = paper.reference.speed, 2e-3, 20.0  # 4 % of V_d, far above the 0.5 % floor
    config = paper.with_values("simulation", window_start=1.0)
    t = np.linspace(0.0, 4.0, 8001)  # 100 samples a period
    err = amp * np.sin(2 * np.pi * freq * t)
    m = compute_metrics(synthetic(config, t=t, drive_vel=v + err, ref_vel=np.full(t.size, v)))
    assert m["limit_cycle"] == 1.0
    assert m["limit_cycle_freq"] == pytest.approx(freq, rel=1e-3)
    assert m["limit_cycle_amp"] == pytest.approx(amp, rel=1e-3)  # half its peak-to-peak
    calm = compute_metrics(synthetic(config, t=t, drive_vel=v + 1e-3 * err, ref_vel=v + 0 * t))
    assert calm["limit_cycle"] == 0.0 and calm["limit_cycle_amp"] is None  # below the floor


def test_settling_time_of_a_run_at_speed_from_its_first_row_and_of_one_that_ends_outside(
    paper: Config,
) -> None:
    v = paper.reference.speed
    t = np.linspace(0.5, 3.0, 26)
    at_speed = compute_metrics(synthetic(paper, t=t, drive_vel=np.full(t.size, v)))
    assert at_speed["settling_time"] == 0.5  # the first row
    leaving = np.full(t.size, v)
    leaving[-1] = 1.1 * v  # outside the 2 % band on the last row
    assert compute_metrics(synthetic(paper, t=t, drive_vel=leaving))["settling_time"] is None


def test_the_accumulator_counts_rows_and_window_rows(paper: Config) -> None:
    result = noisy_rows(paper, 40, seed=6)
    win = metric_window(1.5, result.t[-1], 0.1)
    acc, hull = np.empty(N_ACC), new_hull()
    metrics_start(acc)
    for row in result.data:
        hull = metrics_reserve(acc, hull)
        metrics_add(acc, row, win, hull)
    assert acc[0] == 40 and acc[9] == np.sum(result.t >= 1.5)  # as metrics_add documents


def test_detrended_ptp_of_many_shuffled_samples_equals_the_sorted_reference() -> None:
    rng = np.random.default_rng(21)
    t = rng.uniform(0.0, 1.0, 80)
    rest = rng.permutation(np.delete(np.arange(80), t.argmin()))
    earliest_first = np.r_[t.argmin(), rest]  # every later sample after the first, out of order
    for x in (np.sqrt(t), -(t**2), np.sin(20 * t)):
        expected = reference_ptp(np.sort(t), x[np.argsort(t)])
        assert detrended_peak_to_peak(t, x) == pytest.approx(expected, rel=1e-9)
        got = detrended_peak_to_peak(t[earliest_first], x[earliest_first])
        assert got == pytest.approx(expected, rel=1e-9)
    # Ties in t (time order, but equal times in any order of x): still the reference.
    for _ in range(60):
        tt = np.sort(rng.integers(0, 8, 30)).astype(float)
        xx = rng.normal(size=tt.size)
        assert detrended_peak_to_peak(tt, xx) == pytest.approx(reference_ptp(tt, xx), rel=1e-9)
    assert detrended_peak_to_peak([1.0, 0.0], [0.0, 1.0]) == 0.0  # two points lie on their line
