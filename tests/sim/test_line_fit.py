"""The streaming line fit: its residuals' peak-to-peak against NumPy's least squares."""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.sim.line_fit import (
    LINE_SLOTS,
    line_add,
    line_hull_sizes,
    line_ptp,
    line_reserve,
    new_hull,
)


def streamed(t: np.ndarray, x: np.ndarray, base: int = 0) -> tuple[float, tuple[int, int]]:
    acc, hull = np.zeros(base + LINE_SLOTS), new_hull()
    for ti, xi in zip(t, x, strict=True):
        hull = line_reserve(acc, base, hull)
        line_add(acc, base, float(ti), float(xi), hull)
    return float(line_ptp(acc, base, hull)), line_hull_sizes(acc, base)


def reference(t: np.ndarray, x: np.ndarray) -> float:
    slope, intercept = np.polyfit(t, x, 1)
    r = x - (slope * t + intercept)
    return float(r.max() - r.min())


@pytest.mark.parametrize("base", [0, 5])
def test_noisy_oscillation_with_a_trend(base: int) -> None:
    rng = np.random.default_rng(4)
    t = np.linspace(1.0, 4.0, 30001)
    x = 1e-4 * np.exp(-t) * np.sin(40 * t) + 3e-3 * t + 1e-7 * rng.standard_normal(t.size)
    value, sizes = streamed(t, x, base)
    assert value == pytest.approx(reference(t, x), rel=1e-9)
    assert max(sizes) < 200  # bounded: the hull of an oscillation is small


def test_a_concave_signal_fills_the_hull_and_stays_exact() -> None:
    t = np.linspace(0.0, 1.0, 3000)
    x = np.sqrt(t + 0.01)
    value, sizes = streamed(t, x)
    assert sizes[0] > 1000  # every point on the upper side: the capacity doubled
    assert value == pytest.approx(reference(t, x), rel=1e-9)


def test_fewer_than_two_points_give_zero() -> None:
    assert streamed(np.array([1.0]), np.array([2.0]))[0] == 0.0
    assert streamed(np.array([]), np.array([]))[0] == 0.0
