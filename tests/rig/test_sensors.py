"""Sensor models: reading formula, noise level, seeding and standstill calibration."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from scanvib.config import sensor_limits
from scanvib.config.params import MEMS_SENSORS, SensorParams
from scanvib.rig import sensors
from scanvib.rig.sensors import quantize, read_accelerometer


def test_reading_is_scaled_biased_clipped_and_quantized() -> None:
    assert read_accelerometer(2.0, 0.1, 0.5, 0.03, 0.0, math.inf) == pytest.approx(2.66)
    assert read_accelerometer(50.0, 0.0, 0.0, 0.0, 0.0, 19.6) == 19.6
    assert read_accelerometer(-50.0, 0.0, 0.0, 0.0, 0.0, 19.6) == -19.6
    lsb = 0.01
    value = read_accelerometer(0.123456, 0.0, 0.0, 0.0, lsb, math.inf)
    assert value == pytest.approx(0.12) and abs(value - 0.123456) <= lsb / 2
    assert quantize(0.37, 0.0) == 0.37


def test_noise_has_the_stated_density() -> None:
    params = SensorParams(enabled=True, drive_acc_noise=4e-3, head_acc_noise=1e-3, seed=3)
    model = sensors.build(params, controller_rate=1000.0, duration=20.0)
    n = model.noise.shape[1]
    for i, density in ((0, 4e-3), (1, 1e-3)):
        expected = density * math.sqrt(1000.0 / 2)
        # The sample std of n normal draws has a relative standard error 1/sqrt(2n).
        assert np.std(model.noise[i]) == pytest.approx(expected, rel=5 / math.sqrt(2 * n))


def test_noise_is_seeded() -> None:
    a = sensors.build(MEMS_SENSORS, 1000.0, 1.0)
    b = sensors.build(MEMS_SENSORS, 1000.0, 1.0)
    c = sensors.build(SensorParams(**{**MEMS_SENSORS.to_dict(), "seed": 9}), 1000.0, 1.0)
    assert np.array_equal(a.noise, b.noise) and np.array_equal(a.offsets, b.offsets)
    assert not np.array_equal(a.noise, c.noise)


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


def test_disabled_sensors_are_ideal_even_with_a_calibration_configured() -> None:
    off = SensorParams(**{**MEMS_SENSORS.to_dict(), "enabled": False})
    model = sensors.build(off, 1000.0, 1.0)
    assert not model.enabled and np.array_equal(model.offsets, np.zeros(2))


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
