"""A streaming detector of a sustained periodic oscillation of the speed error.

This is the streaming part of the metrics ``limit_cycle``, ``limit_cycle_freq``
and ``limit_cycle_amp`` (:mod:`scanvib.sim.metrics`). It watches the speed
error e = ẋ_t - v_td over the window's tail, one output row at a time, in
:data:`CYCLE_SLOTS` slots of a float vector (from a ``base`` index, like
:mod:`scanvib.sim.line_fit`): no buffer grows with the run.

The rule
--------
1. Running statistics of e over the tail so far (Welford): mean ē and RMS σ
   of e - ē.
2. Crossings with hysteresis: with x = e - ē and the band
   h = max(:data:`HYSTERESIS` · σ, :data:`BAND_FLOOR` · |V_d|), x > h after
   x < -h is an upward crossing (its time interpolated linearly to the level
   h between the two rows). A band relative to σ ignores ripple riding on a
   large swing; the floor keeps rounding noise of a settled run, or a
   decay to nothing, from counting.
3. Between two upward crossings lies one cycle: its period (count, mean and
   variance by Welford) and its amplitude, half the peak-to-peak of e over
   the cycle, summed separately for cycles ending in the first and in the
   second half of the tail. The cycle before the second crossing is not
   counted: the running statistics of a partial first cycle misplace the
   crossings (on the paper's cycle the periods' spread fell from 5.5% to
   0.16% without it). The first counted crossing still sits against a mean
   of about 1.5 cycles, off by up to ~0.04 period, so the frequency can be
   off by up to ~4% / (cycles counted) (measured 0.15% on the paper's cycle).
4. A limit cycle is declared when all of these hold:

   - at least :data:`MIN_CYCLES` cycles in the tail and at least
     :data:`MIN_HALF_CYCLES` ending in each half of it (sustained over the
     tail: an oscillation begun in its second half, or later than about
     three periods before its middle, is not);
   - the periods are regular: their coefficient of variation (population
     standard deviation / mean) is at most :data:`PERIOD_CV_MAX`;
   - the amplitude does not decay: the mean amplitude of the second half's
     cycles is at least :data:`AMP_RATIO_MIN` times the first half's;
   - the mean amplitude is at least :data:`AMP_FLOOR` · |V_d|.

   Then ``limit_cycle`` = 1, ``limit_cycle_freq`` = 1 / mean period (Hz) and
   ``limit_cycle_amp`` = the mean cycle amplitude (m/s); otherwise 0, NaN, NaN.

Why these thresholds (measured 2026-12-19, ``tests/sim/test_limit_cycle.py``)
-----------------------------------------------------------------------------
The paper's stick-slip cycle, sampled at 1 kHz over 30 s (continuous, 60 s):
7 (16) counted cycles, 3 (7) in the first half, periods with a coefficient
of variation of 0.0016 (0.0004), an amplitude ratio of 1.000 and an
amplitude of 6.2 (6.0) mm/s, 12% of V_d. The passive run and the continuous
run of 15 s never leave the floor band (|e - ē| < 1e-6 m/s). The ``mems`` preset
over 30 s switches between levels at irregular times: CV 0.78 (one short
spurious cycle among ~1 s ones), ratio 1.9; over sensor seeds 1-10, CV 0.18
to 0.75. White noise gives CV ≈ 0.6. CV 0.1 sits 60 times above the regular
cycle and 1.8 times below the most regular ``mems`` run. A decay to
80% over half a tail is not sustained. Four cycles are the fewest that give a
period spread; with two crossings spent on warming up and one cycle required
in the first half, the tail must hold about six periods: the paper's 1 kHz
cycle (1.024 s) is detected in a 20 s run (4 cycles, 1 in the first half),
not in 15 or 18 s (2 and 3 cycles, none in the first half). 0.5 σ is 0.35 of
the amplitude of a sine, 0.38 of the paper's cycle and 0.5 of a square wave:
ripple of a few percent does not cross it. The floors, 0.1% and 0.5%
of V_d, are far above rounding and far below the 12% of the paper's cycle.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "AMP_FLOOR",
    "AMP_RATIO_MIN",
    "BAND_FLOOR",
    "CYCLE_SLOTS",
    "HYSTERESIS",
    "MIN_CYCLES",
    "MIN_HALF_CYCLES",
    "PERIOD_CV_MAX",
    "CycleGate",
    "CycleStats",
    "cycle_add",
    "cycle_gate",
    "cycle_stats",
    "cycle_verdict",
]

#: Hysteresis half-band, as a fraction of the running RMS of e - ē over the tail.
HYSTERESIS = 0.5
#: Least hysteresis half-band, as a fraction of |V_d|.
BAND_FLOOR = 1e-3
#: Least mean cycle amplitude of a limit cycle, as a fraction of |V_d|.
AMP_FLOOR = 5e-3
#: Least number of cycles in the tail.
MIN_CYCLES = 4
#: Least number of cycles ending in each half of the tail.
MIN_HALF_CYCLES = 1
#: Largest coefficient of variation of the periods.
PERIOD_CV_MAX = 0.1
#: Least ratio of the second half's mean cycle amplitude to the first half's.
AMP_RATIO_MIN = 0.8

# Slots from ``base``: Welford of e (n, mean, M2); side of the band (-1, 0, +1); previous
# time and deviation; upward crossings, the last one's time; extremes of e in the cycle;
# Welford of the periods (n, mean, M2); amplitude sums and counts of the two halves.
_EN, _EMEAN, _EM2, _SIDE, _TP, _XP, _NUP, _TUP, _HI, _LO = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
_PN, _PMEAN, _PM2, _A1, _N1, _A2, _N2 = 10, 11, 12, 13, 14, 15, 16
#: Slots of the detector's state.
CYCLE_SLOTS = 17


class CycleGate(NamedTuple):
    """Fixed quantities of a run's detector (see :func:`cycle_gate`).

    Attributes
    ----------
    middle : float
        Middle of the window's tail, in s: cycles ending before it belong to the first half.
    band_floor : float
        Least hysteresis half-band, in m/s.
    """

    middle: float
    band_floor: float


class CycleStats(NamedTuple):
    """What the detector saw over the tail (see :func:`cycle_stats`).

    Attributes
    ----------
    cycles, first, second : int
        Cycles in the tail; of those, ending in its first and second half.
    period : float
        Mean period, in s (NaN without a cycle).
    period_cv : float
        Coefficient of variation of the periods (NaN without a cycle).
    amp : float
        Mean cycle amplitude (half peak-to-peak of e), in m/s (NaN without a cycle).
    amp_ratio : float
        Mean amplitude of the second half's cycles over the first half's (NaN if either is empty).
    """

    cycles: int
    first: int
    second: int
    period: float
    period_cv: float
    amp: float
    amp_ratio: float


@njit(cache=True, inline="always")  # per tail row: inlined, so no call per row
def cycle_gate(start: float, tail_start: float, speed: float) -> CycleGate:
    """The gate of a window starting at ``start`` with its tail from ``tail_start`` (s).

    The tail is the last third of the window, so it lasts half of ``tail_start - start``
    and its middle lies a quarter of that after ``tail_start``.

    Examples
    --------
    >>> cycle_gate(1.0, 3.0, 0.05)
    CycleGate(middle=3.5, band_floor=5e-05)
    """
    return CycleGate(tail_start + 0.25 * (tail_start - start), BAND_FLOOR * abs(speed))


@njit(cache=True, inline="always")  # hot: inlined at numba-IR level
def cycle_add(acc: np.ndarray, base: int, t: float, e: float, gate: CycleGate) -> None:
    """Account for the speed error ``e`` (m/s) at time ``t`` (s), a row of the tail.

    ``acc[base : base + CYCLE_SLOTS]`` must be zero before the first row; rows
    must arrive in time order.

    Examples
    --------
    >>> acc, gate = np.zeros(CYCLE_SLOTS), cycle_gate(0.0, 2.0, 1.0)
    >>> for k in range(3001):  # 3 s of a 2 Hz sine, amplitude 0.1 m/s
    ...     cycle_add(acc, 0, k * 1e-3, 0.1 * math.sin(4.0 * math.pi * k * 1e-3), gate)
    >>> s = cycle_stats(acc, 0)
    >>> s.cycles, round(s.period, 4), round(s.amp, 4)
    (3, 0.5, 0.1)
    """
    n = acc[base + _EN] + 1.0
    d = e - acc[base + _EMEAN]
    mean = acc[base + _EMEAN] + d / n
    acc[base + _EN] = n
    acc[base + _EMEAN] = mean
    acc[base + _EM2] += d * (e - mean)
    band = max(HYSTERESIS * math.sqrt(acc[base + _EM2] / n), gate.band_floor)
    x = e - mean
    side = acc[base + _SIDE]
    if side <= 0.0 and x > band:
        if side < 0.0:
            tp, xp = acc[base + _TP], acc[base + _XP]
            tc = tp + (band - xp) / (x - xp) * (t - tp) if xp < band else t
            if acc[base + _NUP] > 1.0:  # the first cycle only warms the statistics up
                _close_cycle(acc, base, tc, gate.middle)
            acc[base + _NUP] += 1.0
            acc[base + _TUP] = tc
            acc[base + _HI] = e
            acc[base + _LO] = e
        acc[base + _SIDE] = 1.0
    elif side >= 0.0 and x < -band:
        acc[base + _SIDE] = -1.0
    acc[base + _HI] = max(acc[base + _HI], e)
    acc[base + _LO] = min(acc[base + _LO], e)
    acc[base + _TP] = t
    acc[base + _XP] = x


@njit(cache=True, inline="always")
def _close_cycle(acc: np.ndarray, base: int, tc: float, middle: float) -> None:
    """The cycle since the last upward crossing ends at ``tc``: its period and amplitude."""
    period = tc - acc[base + _TUP]
    pn = acc[base + _PN] + 1.0
    d = period - acc[base + _PMEAN]
    acc[base + _PN] = pn
    acc[base + _PMEAN] += d / pn
    acc[base + _PM2] += d * (period - acc[base + _PMEAN])
    amp = 0.5 * (acc[base + _HI] - acc[base + _LO])
    if tc < middle:
        acc[base + _A1] += amp
        acc[base + _N1] += 1.0
    else:
        acc[base + _A2] += amp
        acc[base + _N2] += 1.0


@njit(cache=True)
def cycle_stats(acc: np.ndarray, base: int) -> CycleStats:
    """The cycles seen so far (:class:`CycleStats`).

    Examples
    --------
    >>> cycle_stats(np.zeros(CYCLE_SLOTS), 0).cycles  # no rows
    0
    """
    pn = acc[base + _PN]
    n1, n2 = acc[base + _N1], acc[base + _N2]
    nan = math.nan
    period = acc[base + _PMEAN] if pn > 0 else nan
    cv = math.sqrt(acc[base + _PM2] / pn) / period if pn > 0 else nan
    amp = (acc[base + _A1] + acc[base + _A2]) / pn if pn > 0 else nan
    ratio = (acc[base + _A2] / n2) / (acc[base + _A1] / n1) if n1 > 0 and n2 > 0 else nan
    return CycleStats(int(pn), int(n1), int(n2), period, cv, amp, ratio)


@njit(cache=True)
def cycle_verdict(stats: CycleStats, speed: float) -> tuple[float, float, float]:
    """(limit_cycle, freq in Hz, amplitude in m/s) of the rule in the module docstring.

    Examples
    --------
    >>> cycle_verdict(CycleStats(8, 4, 4, 0.5, 0.01, 0.1, 1.0), 1.0)
    (1.0, 2.0, 0.1)
    >>> cycle_verdict(CycleStats(8, 0, 8, 0.5, 0.01, 0.1, math.nan), 1.0)  # not sustained
    (0.0, nan, nan)
    """
    ok = (
        stats.cycles >= MIN_CYCLES
        and stats.first >= MIN_HALF_CYCLES
        and stats.second >= MIN_HALF_CYCLES
        and stats.period_cv <= PERIOD_CV_MAX
        and stats.amp_ratio >= AMP_RATIO_MIN
        and stats.amp >= AMP_FLOOR * abs(speed)
        and stats.amp > 0.0
    )
    if not ok:
        return 0.0, math.nan, math.nan
    return 1.0, 1.0 / stats.period, stats.amp
