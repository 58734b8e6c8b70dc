"""Each accelerometer samples at its own rate, not at the other one's (issue 23).

The other sensor tests set the two rates equal (or one to the controller's), so a
head period taken from the drive's rate went unseen. Here the rates differ from
each other and from the controller's, and each channel's held reading must change
exactly when a sample of its own period falls due.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from scanvib.config.params import MEMS_SENSORS, PRESETS
from scanvib.rig import sensors
from scanvib.sim.hybrid import simulate_sampled
from scanvib.sim.rig_loop import SAMPLE_COLUMNS

CONTROLLER_RATE = 1000.0  # Hz, the mems preset's
#: (drive, head) accelerometer rates, Hz: each slower than the controller, and unlike each other.
RATES = [(250.0, 100.0), (100.0, 250.0), (500.0, 300.0)]


@pytest.mark.parametrize(("drive_rate", "head_rate"), RATES)
def test_the_model_keeps_each_accelerometer_at_its_own_period(
    drive_rate: float, head_rate: float
) -> None:
    params = dataclasses.replace(MEMS_SENSORS, drive_acc_rate=drive_rate, head_acc_rate=head_rate)
    model = sensors.build(params, controller_rate=CONTROLLER_RATE, duration=1.0)
    assert model.accel[sensors.DRIVE]["period"] == pytest.approx(1.0 / drive_rate, rel=1e-15)
    assert model.accel[sensors.HEAD]["period"] == pytest.approx(1.0 / head_rate, rel=1e-15)
    # White noise of density d sampled at f: d·√(f/2), each at its own f.
    drive_sigma = params.drive_acc_noise * math.sqrt(drive_rate / 2.0)
    head_sigma = params.head_acc_noise * math.sqrt(head_rate / 2.0)
    assert model.sigma.tolist() == pytest.approx([drive_sigma, head_sigma], rel=1e-15)


def changes_expected(n: int, rate: float) -> np.ndarray:
    """Controller samples k ≥ 1 whose reading is new: a sample of period 1/rate in ((k-1)h, kh].

    Sample j of the sensor falls due at j/rate; the controller at k·h reads the
    latest one taken by then (integers: j·CONTROLLER_RATE ≤ k·rate).
    """
    k = np.arange(1, n)
    latest = np.floor(k * rate / CONTROLLER_RATE + 1e-9)  # rates here give exact ratios
    before = np.floor((k - 1) * rate / CONTROLLER_RATE + 1e-9)
    return k[latest > before]


@pytest.mark.parametrize(("drive_rate", "head_rate"), RATES)
def test_the_held_readings_change_at_multiples_of_each_own_period(
    drive_rate: float, head_rate: float
) -> None:
    sensor_values = {
        **MEMS_SENSORS.to_dict(),
        "drive_acc_rate": drive_rate,
        "head_acc_rate": head_rate,
        # No quantization: two noisy readings are then never equal (probability 0),
        # so a reading changes exactly when a new sample is taken.
        "drive_acc_lsb": 0.0,
        "head_acc_lsb": 0.0,
    }
    config = PRESETS["mems"].with_values("sensors", **sensor_values)
    config = config.with_values("simulation", duration=0.3, window_start=0.1)
    assert config.controller.sample_rate == CONTROLLER_RATE
    samples = simulate_sampled(config).samples
    n = samples.shape[0]
    assert n == round(0.3 * CONTROLLER_RATE)
    for column, rate in (("drive_acc", drive_rate), ("head_acc", head_rate)):
        reading = samples[:, SAMPLE_COLUMNS.index(column)]
        changed = 1 + np.flatnonzero(np.diff(reading) != 0.0)
        np.testing.assert_array_equal(changed, changes_expected(n, rate), err_msg=column)
        # ... so a channel holds each reading for CONTROLLER_RATE / rate samples on average.
        assert changed.size == math.floor((n - 1) * rate / CONTROLLER_RATE)
