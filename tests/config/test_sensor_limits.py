"""The chance of repeated readings and the stuck-reading threshold, against brute force (issue 23).

Mutation testing of the config room left :mod:`scanvib.config.sensor_limits`
alive at its edges: the switch to the large-σ limit, the number of bins summed,
the guards for a disabled sensor or a zero rate, a threshold of one sample. The
references here are computed independently: the repeat probability by summing
Σ_k P_k² over many more bins and offsets than the module does.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import norm

from scanvib.config.params import MEMS_SENSORS
from scanvib.config.sensor_limits import (
    FALSE_ALARMS_PER_HOUR,
    noise_std,
    repeat_probability,
    sensor_rates,
    stuck_threshold,
)


def brute_repeat(sigma: float, lsb: float) -> float:
    """max over the offset a in a bin of Σ_k P(Q(a + n) = k·lsb)², n ~ N(0, σ²)."""
    half = int(12 * sigma / lsb) + 5
    edges = (np.arange(-half, half + 2) - 0.5) * lsb
    worst = 0.0
    for a in np.linspace(0.0, 0.5, 51) * lsb:
        p = np.diff(norm.cdf((edges - a) / sigma))
        worst = max(worst, float(np.sum(p**2)))
    return worst


@pytest.mark.parametrize("ratio", [0.05, 0.1, 0.3, 1.0, 5.0, 12.0, 20.0])
def test_the_repeat_probability_is_the_largest_sum_of_squared_bin_chances(ratio: float) -> None:
    # σ/lsb from a quiet sensor (0.05: nearly always the same bin) to the switch at 20.
    # (lsb ≥ 0.25 here: a mutant summing 8/(σ·lsb) bins must not allocate gigabytes.)
    for lsb in (1.0, 0.5, 0.25):
        assert repeat_probability(ratio * lsb, lsb) == pytest.approx(
            brute_repeat(ratio * lsb, lsb), rel=1e-6, abs=1e-12
        )


@pytest.mark.parametrize("ratio", [20.5, 40.0, 1e3])
def test_above_twenty_lsb_the_limit_of_a_smooth_density_is_used(ratio: float) -> None:
    for lsb in (1.0, 0.5, 6e-4):
        sigma = ratio * lsb
        limit = lsb / (2.0 * sigma * math.sqrt(math.pi))  # lsb ∫ φ² = lsb / (2σ√π)
        assert repeat_probability(sigma, lsb) == limit
        assert limit == pytest.approx(brute_repeat(sigma, lsb), rel=2e-4)


def test_no_noise_always_repeats_and_no_quantization_never() -> None:
    assert repeat_probability(0.0, 1.0) == 1.0
    assert repeat_probability(-1.0, 0.0) == 1.0
    assert repeat_probability(1.0, 0.0) == 0.0
    assert repeat_probability(1.0, -1.0) == 0.0


def expected_threshold(params: object, rate: float, stuck: int) -> int:
    """The rule of stuck_threshold, written out: max(stuck, k_min)·hold over both sensors."""
    out = 0
    for f, density, lsb in zip(sensor_rates(params, rate),  # type: ignore[arg-type]
                               (params.drive_acc_noise, params.head_acc_noise),  # type: ignore[attr-defined]
                               (params.drive_acc_lsb, params.head_acc_lsb), strict=True):  # type: ignore[attr-defined]  # fmt: skip
        p = brute_repeat(density * math.sqrt(f / 2.0), lsb) if lsb > 0 else 0.0
        if p >= 0.5:
            return 0
        # k_min repeats in a row happen by chance less than FALSE_ALARMS_PER_HOUR an hour.
        k_min = 1
        if p > 0.0:
            k_min = 2
            while p ** (k_min - 1) * 3600.0 * f > FALSE_ALARMS_PER_HOUR:
                k_min += 1
        hold = max(1, math.ceil(rate / f - 1e-9))
        out = max(out, max(stuck, k_min) * hold)
    return out


@pytest.mark.parametrize("stuck", [1, 2, 25, 400])
@pytest.mark.parametrize("rate", [0.5, 100.0, 1000.0, 3000.0])
def test_the_stuck_threshold_follows_its_rule(stuck: int, rate: float) -> None:
    slow = dataclasses.replace(MEMS_SENSORS, drive_acc_rate=250.0, head_acc_rate=0.0)
    for params in (MEMS_SENSORS, slow):
        assert stuck_threshold(params, rate, stuck) == expected_threshold(params, rate, stuck)


def test_without_quantization_one_repeat_is_already_stuck() -> None:
    exact = dataclasses.replace(MEMS_SENSORS, drive_acc_lsb=0.0, head_acc_lsb=0.0)
    assert stuck_threshold(exact, 1000.0, 1) == 1
    assert stuck_threshold(exact, 1000.0, 3) == 3
    half = dataclasses.replace(exact, drive_acc_rate=500.0)  # each reading held 2 samples
    assert stuck_threshold(half, 1000.0, 3) == 6


def test_the_check_is_off_when_it_cannot_run() -> None:
    assert stuck_threshold(MEMS_SENSORS, 1000.0, 0) == 0
    assert stuck_threshold(MEMS_SENSORS, 1000.0, -1) == 0
    assert stuck_threshold(MEMS_SENSORS, 0.0, 25) == 0  # a continuous controller
    off = dataclasses.replace(MEMS_SENSORS, enabled=False)
    assert stuck_threshold(off, 1000.0, 25) == 0  # ideal sensors
    assert stuck_threshold(MEMS_SENSORS, 1000.0, 25) > 0


def test_noise_and_rates() -> None:
    assert noise_std(2.0, 8.0) == 4.0  # 2·√(8/2)
    rates = sensor_rates(dataclasses.replace(MEMS_SENSORS, drive_acc_rate=0.0), 800.0)
    assert rates == (800.0, 1000.0)
    rates = sensor_rates(dataclasses.replace(MEMS_SENSORS, head_acc_rate=0.0), 800.0)
    assert rates == (1000.0, 800.0)
