"""Sensor models: reading formula, on-demand noise, seeding and standstill calibration."""

from __future__ import annotations

import dataclasses
import math
import tracemalloc

import numpy as np
import pytest
from numba import njit

from scanvib.config import sensor_limits
from scanvib.config.params import MEMS_SENSORS, SensorParams
from scanvib.errors import ParameterError
from scanvib.rig import noise, sensors
from scanvib.rig.sensors import quantize, read_accelerometer


def test_reading_is_scaled_biased_clipped_and_quantized() -> None:
    assert read_accelerometer(2.0, 0.1, 0.5, 0.03, 0.0, math.inf) == pytest.approx(2.66)
    assert read_accelerometer(50.0, 0.0, 0.0, 0.0, 0.0, 19.6) == 19.6
    assert read_accelerometer(-50.0, 0.0, 0.0, 0.0, 0.0, 19.6) == -19.6
    lsb = 0.01
    value = read_accelerometer(0.123456, 0.0, 0.0, 0.0, lsb, math.inf)
    assert value == pytest.approx(0.12) and abs(value - 0.123456) <= lsb / 2
    assert quantize(0.37, 0.0) == 0.37


@njit(cache=False)
def scan_noise(model: sensors.SensorModel, i: int, start: int, count: int) -> np.ndarray:
    """accel_noise of samples start ... start + count - 1, as the kernel would draw them."""
    out = np.empty(count)
    for k in range(count):
        out[k] = sensors.accel_noise(model, i, start + k)
    return out


def test_noise_has_the_stated_density_at_each_sensor_rate() -> None:
    params = SensorParams(
        enabled=True, drive_acc_noise=4e-3, head_acc_noise=1e-3, drive_acc_rate=250.0, seed=3
    )
    model = sensors.build(params, controller_rate=1000.0, duration=20.0)
    for i, density, rate in ((0, 4e-3, 250.0), (1, 1e-3, 1000.0)):
        expected = density * math.sqrt(rate / 2)  # white noise up to the Nyquist frequency
        assert model.sigma[i] == pytest.approx(expected, rel=1e-15)
        n = round(20.0 * rate)
        # The sample std of n normal draws has a relative standard error 1/sqrt(2n).
        draws = scan_noise(model, i, 0, n)
        assert np.std(draws) == pytest.approx(expected, rel=5 / math.sqrt(2 * n))
        assert abs(np.mean(draws)) < 5 * expected / math.sqrt(n)


def test_noise_is_seeded_and_independent_of_how_it_is_drawn() -> None:
    a = sensors.build(MEMS_SENSORS, 1000.0, 1.0)
    b = sensors.build(MEMS_SENSORS, 1000.0, 1.0)
    c = sensors.build(dataclasses.replace(MEMS_SENSORS, seed=9), 1000.0, 1.0)
    assert a.keys.dtype == np.uint64 and a.keys.shape == (2,)
    for i in (sensors.DRIVE, sensors.HEAD):
        key = noise.stream_key(MEMS_SENSORS.seed, noise.SCAN_DRIVE + i)
        assert int(a.keys[i]) == key
        whole = scan_noise(a, i, 0, 2000)
        assert np.array_equal(whole, scan_noise(b, i, 0, 2000))
        assert np.array_equal(scan_noise(a, i, 1000, 1000), whole[1000:])  # sample j alone
        assert np.array_equal(whole, a.sigma[i] * noise.standard_normal_block(a.keys[i], 0, 2000))
        assert not np.any(scan_noise(c, i, 0, 2000) == whole)
    assert not np.any(scan_noise(a, 0, 0, 2000) == scan_noise(a, 1, 0, 2000))
    assert np.array_equal(a.offsets, b.offsets) and not np.array_equal(a.offsets, c.offsets)


def test_the_model_does_not_grow_with_the_run() -> None:
    short = sensors.build(MEMS_SENSORS, 1000.0, 1.0)
    tracemalloc.start()
    long = sensors.build(MEMS_SENSORS, 1000.0, 1e9)  # 1e12 samples if it were stored
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 1_000_000
    for field in ("keys", "sigma", "offsets"):
        assert np.array_equal(getattr(short, field), getattr(long, field))
    assert sum(np.asarray(f).nbytes for f in long) < 1000


def numpy_offsets(params: SensorParams, rates: tuple[float, float]) -> np.ndarray:
    """Mean calibration reading of each accelerometer, computed with NumPy from the noise.

    Returns shape (2, 2): the means, and n·eps·max|reading| (a bound on the rounding
    difference between a plain-loop and NumPy's pairwise sum of the n readings).
    """
    consts = (
        (params.drive_acc_noise, params.drive_acc_bias, params.drive_acc_scale,
         params.drive_acc_lsb, params.drive_acc_range),
        (params.head_acc_noise, params.head_acc_bias, params.head_acc_scale,
         params.head_acc_lsb, params.head_acc_range),
    )  # fmt: skip
    out = np.zeros((2, 2))
    pairs = zip(consts, rates, strict=True)
    for i, ((density, bias, scale, lsb, full_range), rate) in enumerate(pairs):
        n = round(params.calibration_time * rate)
        key = np.uint64(noise.stream_key(params.seed, noise.CAL_DRIVE + i))
        n_i = density * math.sqrt(rate / 2) * noise.standard_normal_block(key, 0, n)
        value = np.clip((1.0 + scale) * 0.0 + bias + n_i, -full_range, full_range)
        readings = lsb * np.floor(value / lsb + 0.5) if lsb > 0 else value
        if n:
            out[:, i] = np.mean(readings), n * np.finfo(float).eps * np.max(np.abs(readings))
    return out


@pytest.mark.parametrize("drive_rate", [1000.0, 400.0, 0.0])
def test_calibration_offsets_are_the_mean_calibration_reading(drive_rate: float) -> None:
    # A large seed the settings hold exactly (they store integers as floats: 2⁵³ steps).
    params = dataclasses.replace(MEMS_SENSORS, drive_acc_rate=drive_rate, seed=2**63 - 1)
    model = sensors.build(params, 1000.0, 1.0)
    expected, bound = numpy_offsets(params, (drive_rate or 1000.0, 1000.0))
    assert np.all(np.abs(model.offsets - expected) <= bound)
    assert np.all(bound > 0) and np.all(model.offsets != 0.0)
    n_cal = np.array([0, 500], dtype=np.int64)
    offsets = sensors.calibration_offsets(model.accel, model.sigma, params.seed, n_cal)
    assert offsets[0] == 0.0 and offsets[1] == model.offsets[1]


def test_standstill_calibration_estimates_the_offsets() -> None:
    model = sensors.build(MEMS_SENSORS, 1000.0, 1.0)
    n_cal = round(MEMS_SENSORS.calibration_time * 1000.0)
    sigma = sensor_limits.noise_std(MEMS_SENSORS.drive_acc_noise, 1000.0)
    # Mean of n noisy readings: error within 5 standard errors plus half an LSB.
    tol = 5 * sigma / math.sqrt(n_cal) + MEMS_SENSORS.drive_acc_lsb / 2
    assert model.offsets[0] == pytest.approx(MEMS_SENSORS.drive_acc_bias, abs=tol)
    assert model.offsets[1] == pytest.approx(MEMS_SENSORS.head_acc_bias, abs=tol)
    off = SensorParams(**{**MEMS_SENSORS.to_dict(), "calibrate_bias": False})
    assert np.array_equal(sensors.build(off, 1000.0, 1.0).offsets, np.zeros(2))
    none = dataclasses.replace(MEMS_SENSORS, calibration_time=0.0)
    assert np.array_equal(sensors.build(none, 1000.0, 1.0).offsets, np.zeros(2))


def test_disabled_sensors_are_ideal_even_with_a_calibration_configured() -> None:
    off = SensorParams(**{**MEMS_SENSORS.to_dict(), "enabled": False})
    model = sensors.build(off, 1000.0, 1.0)
    assert not model.enabled and np.array_equal(model.offsets, np.zeros(2))
    assert np.array_equal(model.keys, np.zeros(2, np.uint64))
    assert np.array_equal(model.sigma, np.zeros(2))
    assert np.array_equal(scan_noise(model, 1, 0, 100), np.zeros(100))


def test_a_seed_beyond_64_bit_signed_is_refused() -> None:
    with pytest.raises(ParameterError, match=r"sensors\.seed = 9223372036854775808 .*<= "):
        dataclasses.replace(MEMS_SENSORS, seed=2**63)  # the parameters refuse it, exactly


@pytest.mark.parametrize("ratio", [0.3, 1.0, 3.0, 50.0])
def test_repeat_probability_matches_a_monte_carlo_draw(ratio: float) -> None:
    """Two readings of one acceleration at a bin centre (the worst case) agree this often."""
    lsb, sigma = 0.01, 0.01 * ratio
    rng = np.random.default_rng(7)
    n = 400_000
    a = 0.0  # a bin centre
    first = np.round((a + sigma * rng.standard_normal(n)) / lsb)
    second = np.round((a + sigma * rng.standard_normal(n)) / lsb)
    observed = float(np.mean(first == second))
    assert sensor_limits.repeat_probability(sigma, lsb) == pytest.approx(
        observed, rel=0.02, abs=2e-4
    )
    assert sensor_limits.repeat_probability(0.0, lsb) == 1.0
    assert sensor_limits.repeat_probability(sigma, 0.0) == 0.0


def test_stuck_threshold_takes_effect_only_where_a_repeat_means_stuck() -> None:
    rate = 1000.0
    assert sensor_limits.stuck_threshold(MEMS_SENSORS, rate, 25) == 25  # noisy: as set
    assert sensor_limits.stuck_threshold(MEMS_SENSORS, rate, 0) == 0  # off
    ideal = SensorParams()  # enabled = false: exact repeats are normal
    assert sensor_limits.stuck_threshold(ideal, rate, 25) == 0
    quiet_head = dataclasses.replace(MEMS_SENSORS, head_acc_noise=0.0)
    assert sensor_limits.stuck_threshold(quiet_head, rate, 25) == 0
    coarse = dataclasses.replace(MEMS_SENSORS, drive_acc_lsb=0.5, head_acc_lsb=0.5)
    assert sensor_limits.stuck_threshold(coarse, rate, 25) == 0  # σ = 0.088 ≪ lsb: p ≥ 1/2
    # σ/lsb = 1: p ≈ 0.271, and at most 1e-3 chance alarms per hour at 1 kHz needs
    # p^(k-1) ≤ 1e-3 / 3.6e6, i.e. k - 1 ≥ 17.2 (ln 2.78e-10 / ln 0.271 = 16.9 → 17).
    sigma = sensor_limits.noise_std(MEMS_SENSORS.drive_acc_noise, rate)
    even = dataclasses.replace(MEMS_SENSORS, drive_acc_lsb=sigma, head_acc_lsb=sigma)
    p = sensor_limits.repeat_probability(sigma, sigma)
    k_min = 1 + math.ceil(math.log(1e-3 / 3.6e6) / math.log(p))
    assert 15 <= k_min <= 20
    assert sensor_limits.stuck_threshold(even, rate, 3) == k_min  # raised to what can work
    assert sensor_limits.stuck_threshold(even, rate, 40) == 40
    slow = dataclasses.replace(MEMS_SENSORS, drive_acc_rate=100.0)  # held 10 samples
    assert sensor_limits.stuck_threshold(slow, rate, 25) == 250


def test_clip_levels_are_the_clipped_readings() -> None:
    levels = sensors.clip_levels(MEMS_SENSORS)
    m = MEMS_SENSORS
    pairs = ((m.drive_acc_range, m.drive_acc_lsb), (m.head_acc_range, m.head_acc_lsb))
    for i, (full, lsb) in enumerate(pairs):
        assert levels[i] == abs(read_accelerometer(1e3, 0.0, 0.0, 0.0, lsb, full))
        assert levels[i] == abs(read_accelerometer(-1e3, 0.0, 0.0, 0.0, lsb, full))
    assert np.all(np.isinf(sensors.clip_levels(SensorParams())))
