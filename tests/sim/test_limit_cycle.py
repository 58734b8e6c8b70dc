"""The limit-cycle metrics on synthetic speed errors and on real runs, against NumPy references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scanvib.config.params import PRESETS, Config
from scanvib.model.loop import COLUMNS
from scanvib.sim.batch import simulate_many
from scanvib.sim.limit_cycle import (
    AMP_FLOOR,
    AMP_RATIO_MIN,
    CYCLE_SLOTS,
    PERIOD_CV_MAX,
    CycleStats,
    cycle_add,
    cycle_gate,
    cycle_stats,
)
from scanvib.sim.metrics import (
    METRIC_NAMES,
    N_ACC,
    N_METRICS,
    compute_metrics,
    metric_window,
    metrics_add,
    metrics_finish,
    metrics_of_rows,
    metrics_reserve,
    metrics_start,
    new_hull,
)
from scanvib.sim.simulate import SimulationResult, simulate

V_D = 0.05  # m/s
WINDOW_START, DURATION, RATE = 1.0, 30.0, 1000.0  # s, s, Hz
T = np.linspace(0.0, DURATION, round(DURATION * RATE) + 1)
TAIL_START = WINDOW_START + 2.0 / 3.0 * (DURATION - WINDOW_START)
TAIL = T >= TAIL_START
LC, FREQ, AMP = (
    METRIC_NAMES.index(k) for k in ("limit_cycle", "limit_cycle_freq", "limit_cycle_amp")
)


def rows(e: np.ndarray) -> np.ndarray:
    """Output rows at a steady reference V_D with speed error ``e`` (other columns zero)."""
    data = np.zeros((T.size, len(COLUMNS)))
    data[:, COLUMNS.index("t")] = T
    data[:, COLUMNS.index("ref_vel")] = V_D
    data[:, COLUMNS.index("drive_vel")] = V_D + e
    return data


def detect(e: np.ndarray) -> tuple[np.ndarray, CycleStats]:
    """The three metrics through metrics_of_rows, and the detector's stats on the same tail."""
    data = rows(e)
    out = metrics_of_rows(data, metric_window(WINDOW_START, DURATION, V_D))
    acc, gate = np.zeros(CYCLE_SLOTS), cycle_gate(WINDOW_START, TAIL_START, V_D)
    err = data[:, COLUMNS.index("drive_vel")] - V_D
    for k in np.flatnonzero(TAIL):
        cycle_add(acc, 0, T[k], err[k], gate)
    return out[[LC, FREQ, AMP]], cycle_stats(acc, 0)


def test_metric_names_keep_the_first_ten_in_order() -> None:
    assert METRIC_NAMES[10:13] == ("limit_cycle", "limit_cycle_freq", "limit_cycle_amp")
    assert METRIC_NAMES[13:] == ("finish_time",) and N_METRICS == 14


def test_a_sustained_noisy_sine_is_detected_with_its_frequency_and_amplitude() -> None:
    amp, freq, sigma = 3e-3, 1.3, 3e-5  # 6% of V_d; noise 1% of the amplitude
    rng = np.random.default_rng(11)
    e = amp * np.sin(2 * np.pi * freq * T + 0.4) + sigma * rng.standard_normal(T.size)
    (flag, f, a), stats = detect(e)
    assert flag == 1.0
    # The mean period is (last - first counted crossing) / cycles. The first is placed
    # against a running mean of ~1.5 cycles, off by up to A/(1.5π): a shift of up to
    # 0.04 period, i.e. 0.4% over 9 cycles; noise jitters a crossing by σ/(2πfA) = 1.2 ms.
    assert f == pytest.approx(freq, rel=0.01)
    # Each cycle's half peak-to-peak is A plus the noise at its crest and trough:
    # within 4σ of A (a normal sample beyond 4σ has probability 3e-5).
    assert abs(a - amp) < 4 * sigma
    assert stats.cycles >= round(freq * (DURATION - TAIL_START)) - 2  # all but the warm-up ones
    assert stats.amp_ratio == pytest.approx(1.0, abs=4 * sigma / amp)


@pytest.mark.parametrize(("ripple_hz", "ripple"), [(200.0, 0.03), (170.0, 0.05)])
def test_a_cycle_with_a_few_percent_ripple_is_counted_once_per_period(
    ripple_hz: float, ripple: float
) -> None:
    # A clean 1.25 Hz sine plus a fast ripple of 3-5% of its amplitude. The band is
    # h = HYSTERESIS·σ with σ ≈ A/√2 (the ripple adds r²/2 to σ²: < 0.2%): h ≈ 0.35 A, far
    # above the ripple's whole swing 2r ≤ 0.1 A, so the ripple can never carry x from +h
    # back below -h: one upward crossing per period of the sine, a fraction
    # asin(h/A)/(2π) ≈ 0.057 of a period after its upward zero crossing k/f. (A band at
    # its floor, 0.1% of V_d = 0.017 A, lies inside the ripple, whose slope 2π·f_r·r
    # beats the sine's 2π·f·A: the ripple crosses it again around every zero crossing.)
    amp, freq = 3e-3, 1.25
    e = amp * np.sin(2 * np.pi * freq * T) + ripple * amp * np.sin(2 * np.pi * ripple_hz * T)
    (flag, f, a), stats = detect(e)
    # The tail starts at phase frac(f · TAIL_START) = 0.42 (past the crest, the sine
    # falling): x goes below -h before the first upward crossing, which is counted.
    assert (freq * TAIL_START) % 1.0 == pytest.approx(0.4167, abs=1e-3)
    lag = math.asin(0.5 / math.sqrt(2.0)) / (2 * np.pi)  # of a period: h/A = 0.5/√2
    ks = np.arange(math.ceil(freq * TAIL_START), math.floor(freq * DURATION) + 1)
    seen = ks[(ks + lag) / freq < DURATION]  # crossings of the level h before the last row
    middle = TAIL_START + 0.5 * (DURATION - TAIL_START)
    ends = (seen[2:] + lag) / freq  # the first two crossings only warm the statistics up
    assert (stats.cycles, stats.first, stats.second) == (
        ends.size,
        int(np.sum(ends < middle)),
        int(np.sum(ends >= middle)),
    )
    assert flag == 1.0
    # As for the noisy sine: the first counted crossing, against a running mean over
    # ~1.5 cycles, is off by up to 0.04 period: 0.4% over these 10 cycles.
    assert f == pytest.approx(freq, rel=0.01)
    # Half peak-to-peak of the sum: at least the sine's crest (the ripple adds at its
    # crest, sampled 5+ times per ripple period), at most A + r.
    assert amp < a <= amp * (1.0 + ripple)


def test_a_decaying_sine_is_not_sustained() -> None:
    amp, freq, tau = 3e-3, 1.3, 10.0  # over half the tail (4.83 s) the envelope falls to 0.62
    e = amp * np.exp(-(T - TAIL_START) / tau) * np.sin(2 * np.pi * freq * T)
    (flag, f, a), stats = detect(e)
    assert flag == 0.0 and math.isnan(f) and math.isnan(a)
    # Expected ratio on the analytic grid: cycles end at the upward zero crossings
    # k/f in the tail, the first two only warm up, and a cycle's half peak-to-peak
    # is the envelope at its middle (peak and trough a quarter period either side).
    # The crossing at 30 s (= 39/f) would be seen only after the last row.
    ends = np.arange(math.ceil(TAIL_START * freq), math.ceil(DURATION * freq)) / freq
    ends = ends[2:]
    envelope = np.exp(-(ends - 0.5 / freq - TAIL_START) / tau)
    middle = TAIL_START + 0.5 * (DURATION - TAIL_START)
    expected = envelope[ends >= middle].mean() / envelope[ends < middle].mean()
    assert stats.amp_ratio == pytest.approx(expected, rel=1e-3)  # envelope curvature: ~1e-4
    assert stats.amp_ratio < AMP_RATIO_MIN


def test_white_noise_has_no_regular_period() -> None:
    rng = np.random.default_rng(12)
    (flag, f, a), stats = detect(2e-3 * rng.standard_normal(T.size))  # 4% of V_d
    assert flag == 0.0 and math.isnan(f) and math.isnan(a)
    # Crossings of independent samples come at geometric intervals: CV near 1.
    assert stats.cycles > 10 and stats.period_cv > 0.5 > PERIOD_CV_MAX


@pytest.mark.parametrize("level", [0.0, 1e-3, -2.5e-3])
def test_a_constant_error_has_no_cycle(level: float) -> None:
    (flag, f, a), stats = detect(np.full(T.size, level))
    assert flag == 0.0 and math.isnan(f) and math.isnan(a)
    assert stats.cycles == 0


def test_a_sine_begun_in_the_last_sixth_is_not_sustained() -> None:
    begin = DURATION - (DURATION - WINDOW_START) / 6.0  # the middle of the tail
    e = np.where(begin <= T, 3e-3 * np.sin(2 * np.pi * 1.3 * (T - begin)), 0.0)
    (flag, f, a), stats = detect(e)
    assert flag == 0.0 and math.isnan(f) and math.isnan(a)
    assert stats.first == 0 and stats.second >= 4  # seen, but only in the tail's second half


@pytest.mark.parametrize(
    ("fraction", "expected"), [(0.8 * AMP_FLOOR, 0.0), (1.25 * AMP_FLOOR, 1.0)]
)
def test_the_amplitude_floor(fraction: float, expected: float) -> None:
    (flag, _, a), _ = detect(fraction * V_D * np.sin(2 * np.pi * 1.3 * T))
    assert flag == expected
    if expected:
        assert a == pytest.approx(fraction * V_D, rel=1e-3)  # crest missed by ≤ 1 - cos(π f/RATE)


def test_streaming_a_detected_cycle_equals_compute_metrics_bit_for_bit(paper: Config) -> None:
    data = rows(3e-3 * np.sin(2 * np.pi * 1.3 * T) + 1e-3 * np.sin(2 * np.pi * 3.9 * T))
    config = paper.with_values("simulation", window_start=WINDOW_START)
    expected = compute_metrics(SimulationResult(config=config, data=data))
    win = metric_window(WINDOW_START, DURATION, paper.reference.speed)
    acc, out, hull = np.empty(N_ACC), np.empty(N_METRICS), new_hull()
    metrics_start(acc)
    for row in data:
        hull = metrics_reserve(acc, hull)
        metrics_add(acc, row, win, hull)
    metrics_finish(acc, win, hull, out)
    assert expected["limit_cycle"] == 1.0
    got = np.array([math.nan if expected[k] is None else expected[k] for k in METRIC_NAMES])
    np.testing.assert_array_equal(out, got)


# ---------------------------------------------------------------- real runs


def run(preset: str, duration: float, **controller: object) -> Config:
    config = PRESETS[preset].with_values("simulation", duration=duration)
    return config.with_values("controller", **controller) if controller else config


def tail_error(result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    t = result.t
    start = result.config.simulation.window_start
    tail = t >= start + 2.0 / 3.0 * (t[-1] - start)
    return t[tail], (result["drive_vel"] - result["ref_vel"])[tail]


def fft_peak(t: np.ndarray, e: np.ndarray) -> float:
    """Frequency of the largest peak of the Hann-windowed spectrum, zero-padded 16 times (Hz)."""
    x = (e - e.mean()) * np.hanning(e.size)
    n = 16 * e.size
    spectrum = np.abs(np.fft.rfft(x, n))
    return float(np.fft.rfftfreq(n, t[1] - t[0])[1 + np.argmax(spectrum[1:])])


def mean_crossing_period(t: np.ndarray, e: np.ndarray) -> float:
    """Mean interval between upward crossings of the tail's mean (NumPy, whole tail at once)."""
    x = e - e.mean()
    up = np.flatnonzero((x[:-1] <= 0) & (x[1:] > 0))
    return float(np.mean(np.diff(t[up])))


@pytest.mark.parametrize(
    "config",
    [run("paper", 30.0, sample_rate=1000.0), run("paper", 60.0)],
    ids=["sampled_1kHz_30s", "continuous_60s"],
)
def test_the_stick_slip_cycle_is_detected(config: Config) -> None:
    result = simulate(config)
    m = compute_metrics(result)
    t, e = tail_error(result)
    print(f"{config.simulation.duration} s: {m['limit_cycle_freq']} Hz, {m['limit_cycle_amp']} m/s")
    assert m["limit_cycle"] == 1.0
    # The zero-padded Hann peak of ≥ 9 periods is biased by well under a tenth of
    # its 1/T bin (0.1 Hz or less): 1% of 0.95 Hz.
    assert m["limit_cycle_freq"] == pytest.approx(fft_peak(t, e), rel=0.01)
    # The first counted crossing, against a running mean of ~1.5 cycles, may be off by
    # 0.04 period: < 0.6% over the 7 or more cycles counted here (module docstring).
    assert 1 / m["limit_cycle_freq"] == pytest.approx(mean_crossing_period(t, e), rel=0.006)  # type: ignore[operator]
    # A periodic cycle has the same peak-to-peak every cycle; the samples (0.1 ms)
    # miss its extremes by far less than 1%.
    assert m["limit_cycle_amp"] == pytest.approx(0.5 * np.ptp(e), rel=0.01)
    assert 0.1 * V_D < m["limit_cycle_amp"] < 0.15 * V_D  # type: ignore[operator]  # 44-56 mm/s


@pytest.mark.parametrize("duration", [15.0, 25.0])  # 18 s: 5.5 periods, none; 20 s: 6.2, one
def test_how_long_a_run_must_be_to_show_the_sampled_cycle(duration: float) -> None:
    result = simulate(run("paper", duration, sample_rate=1000.0))
    t, e = tail_error(result)
    periods = (t[-1] - t[0]) / mean_crossing_period(t, e)  # periods in the tail (NumPy)
    m = compute_metrics(result)
    print(f"{duration} s: {periods:.2f} periods in the tail, limit_cycle {m['limit_cycle']}")
    # The rule needs a crossing after a downward one, two warm-up crossings, then
    # four cycles: more than 5 periods. Within 7 periods it has them, the first
    # counted one ending by 3 periods (< the middle of the tail). Between: the phase.
    if periods < 5.0:
        assert m["limit_cycle"] == 0.0
    elif periods > 7.0:
        assert m["limit_cycle"] == 1.0


@pytest.mark.parametrize(
    "config",
    [
        run("paper", 30.0, sample_rate=1000.0, kind="passive"),
        run("paper", 15.0),  # the continuous cycle starts only at ~33 s
        run("mems", 30.0),  # noise: the switching between levels is irregular
        run("mems", 30.0, kind="passive"),
    ],
    ids=["passive_1kHz_30s", "continuous_15s", "mems_30s", "mems_passive_30s"],
)
def test_runs_without_a_cycle(config: Config) -> None:
    m = compute_metrics(simulate(config))
    print(config.controller.kind, config.simulation.duration, m["limit_cycle"])
    assert m["limit_cycle"] == 0.0
    assert m["limit_cycle_freq"] is None and m["limit_cycle_amp"] is None


def test_the_batch_kernels_give_the_same_bits_on_a_detected_cycle() -> None:
    configs = [run("paper", 30.0, sample_rate=1000.0), run("paper", 60.0)]
    batch = simulate_many(configs)
    assert not batch.failed.any()
    for i, config in enumerate(configs):
        m = compute_metrics(simulate(config))
        single = np.array([math.nan if m[k] is None else m[k] for k in METRIC_NAMES])
        assert batch.metrics[i, LC] == 1.0
        assert np.array_equal(batch.metrics[i], single, equal_nan=True)


def test_beta_10_stays_quiet_for_60_s_where_beta_160_cycles() -> None:
    # The README's long-run finding, asserted: over 30-60 s of the continuous Section 4
    # step, β = 160 holds the 0.95 Hz stick-slip cycle while β = 10 stays at rest in the band
    # (its vibration is rounding noise, 15 orders below β = 160's).
    from scanvib.config.params import PRESETS
    from scanvib.sim.metrics import compute_metrics
    from scanvib.sim.simulate import simulate

    def late(beta: float) -> dict:
        config = PRESETS["paper"].with_values("controller", beta=beta)
        config = config.with_values("simulation", duration=60.0, window_start=30.0)
        return compute_metrics(simulate(config))

    quiet, cycling = late(10.0), late(160.0)
    assert quiet["limit_cycle"] == 0.0 and quiet["vib_rms"] < 1e-9
    assert cycling["limit_cycle"] == 1.0 and cycling["vib_rms"] > 1e-2
    assert cycling["limit_cycle_freq"] == pytest.approx(0.95, abs=0.01)
