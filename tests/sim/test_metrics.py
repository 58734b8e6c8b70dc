"""Metrics on synthetic signals with known values, against independent NumPy references."""

from __future__ import annotations

import math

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
    MetricWindow,
    compute_metrics,
    detrended_peak_to_peak,
    hull_sizes,
    make_window,
    metric_window,
    metrics_add,
    metrics_finish,
    metrics_of_rows,
    metrics_reserve,
    metrics_start,
    new_hull,
    settling_time,
)
from scanvib.sim.simulate import SimulationResult

POS = COLUMNS.index("rel_pos")
PTP = METRIC_NAMES.index("rel_pos_pp_detrended")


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


def test_hull_of_a_long_decaying_oscillation_stays_small() -> None:
    t, x = decaying_scan(1_000_000, seed=1)
    ptp, n_up, n_lo, cap_up, cap_lo = stream(t, x, metric_window(1.0, t[-1], 1.0))
    print(f"1e6 samples: hull sizes upper {n_up}, lower {n_lo}; capacities {cap_up}, {cap_lo}")
    assert n_up < 200 and n_lo < 200
    assert ptp == pytest.approx(reference_ptp(t, x), rel=1e-12)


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
