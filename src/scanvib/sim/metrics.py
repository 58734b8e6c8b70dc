"""Performance metrics of a run, all in SI units.

The scan window runs from ``simulation.window_start`` to the end of the run;
vibration is measured there, on the relative acceleration x̃̈_s, because in
steady scanning x̃_s may sit anywhere inside the dead band (docs/model.md,
"Vibration is not offset"). Its tail is the last third of the window, from
``window_start + (2/3)(t_end - window_start)`` (:class:`MetricWindow`).

============================ ======= ==========================================
metric                        unit    definition
============================ ======= ==========================================
``vib_rms``                   m/s²    RMS of x̃̈_s over the window
``vib_peak``                  m/s²    max |x̃̈_s| over the window
``rel_pos_pp_detrended``      m       peak-to-peak of x̃_s in the window after
                                      removing a least-squares linear trend
``speed_error_final``         m/s     ẋ_t - V_d at the last sample
``speed_error_max``           m/s     max |ẋ_t - v_td| over the whole run
``settling_time``             s       time after which |ẋ_t - V_d| ≤ 2% V_d
                                      for good (``None``: not settled)
``u_max``                     —       max |u| over the whole run
``u_energy``                  —·s     ∫u² dt over the whole run (trapezoid)
``vib_rms_tail``              m/s²    RMS of x̃̈_s over the window's tail
``speed_error_rms``           m/s     RMS of ẋ_t - v_td over the window
``limit_cycle``               —       1.0 if ẋ_t - v_td holds a sustained
                                      periodic oscillation over the tail, else
                                      0.0 (:mod:`scanvib.sim.limit_cycle`)
``limit_cycle_freq``          Hz      its frequency, 1 / mean period
                                      (``None``: no limit cycle)
``limit_cycle_amp``           m/s     its amplitude, the mean over its cycles of
                                      half the peak-to-peak of ẋ_t - v_td
                                      (``None``: no limit cycle)
``finish_time``               s       when the scan is done: on a step, the first
                                      sample with x_t ≥ D = V_d·t_end/2 (the
                                      scan is a line that long); on a raster
                                      job, the first sample after which
                                      |ẋ_t| ≤ 2% V_d to the end (``None``:
                                      not within the run)
============================ ======= ==========================================

``None`` is NaN in a metrics vector (:data:`NONE_WHEN_NAN`). All metrics are
taken on the output samples (every ``save_every``-th step).
An empty scan window (or tail) gives NaN for the RMS and peak metrics over it
and 0 for ``rel_pos_pp_detrended``.

One implementation for single runs and batches, in bounded memory
-----------------------------------------------------------------
Numba functions consume one output row at a time: :func:`metrics_start`,
then :func:`metrics_reserve` and :func:`metrics_add` per row, then
:func:`metrics_finish`. :func:`compute_metrics` feeds them a finished run's
rows; the batch kernel (:mod:`scanvib.sim.batch`) each row as it is made,
never keeping the trajectory. Both give the same bits.

Every metric is a streaming reduction. The detrended peak-to-peak needs the
least-squares line before the residuals can be ranked; :mod:`scanvib.sim.line_fit`
does it exactly in bounded memory (compensated sums for the line, the convex
hulls of the points for the extreme residuals), so a run of any length is
measured in a few kB. The limit-cycle detector keeps running sums only
(:mod:`scanvib.sim.limit_cycle`, where its rule and thresholds are stated).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from scanvib.model.loop import COLUMNS
from scanvib.sim.limit_cycle import CYCLE_SLOTS, cycle_add, cycle_gate, cycle_stats, cycle_verdict
from scanvib.sim.line_fit import (
    HULL_CAPACITY,
    LINE_SLOTS,
    Hull,
    line_add,
    line_hull_sizes,
    line_ptp,
    line_reserve,
    new_hull,
)
from scanvib.sim.results import SimulationResult

__all__ = [
    "HULL_CAPACITY",
    "METRIC_NAMES",
    "NONE_WHEN_NAN",
    "N_ACC",
    "N_METRICS",
    "SETTLING_BAND",
    "TAIL_FRACTION",
    "Hull",
    "MetricWindow",
    "compute_metrics",
    "detrended_peak_to_peak",
    "detrended_ptp",
    "hull_sizes",
    "make_window",
    "metric_window",
    "metrics_add",
    "metrics_dict",
    "metrics_finish",
    "metrics_of_rows",
    "metrics_reserve",
    "metrics_start",
    "new_hull",
    "rms",
    "settle_step",
    "settling_time",
]

METRIC_NAMES = (
    "vib_rms",
    "vib_peak",
    "rel_pos_pp_detrended",
    "speed_error_final",
    "speed_error_max",
    "settling_time",
    "u_max",
    "u_energy",
    "vib_rms_tail",
    "speed_error_rms",
    "limit_cycle",
    "limit_cycle_freq",
    "limit_cycle_amp",
    "finish_time",
)
N_METRICS = len(METRIC_NAMES)

#: Metrics whose NaN means "did not happen": ``None`` in :func:`metrics_dict`.
NONE_WHEN_NAN = ("settling_time", "limit_cycle_freq", "limit_cycle_amp", "finish_time")

#: Settling band, as a fraction of V_d.
SETTLING_BAND = 0.02

#: The window's tail starts this fraction of the window after its start.
TAIL_FRACTION = 2.0 / 3.0

_T, _VEL, _POS, _ACC, _U, _REF, _XT = (
    COLUMNS.index(name)
    for name in ("t", "drive_vel", "rel_pos", "rel_acc", "u", "ref_vel", "drive_pos")
)

# Accumulator layout (one float vector per run); the line fit has its own slots from _LINE,
# the limit-cycle detector from _CYCLE.
_N, _T_PREV, _U2_PREV, _U_ENERGY, _U_MAX, _ERR_MAX, _VEL_LAST = 0, 1, 2, 3, 4, 5, 6
_SETTLE, _PENDING, _N_WIN, _SUM_SQ, _PEAK = 7, 8, 9, 10, 11
_N_TAIL, _SUM_SQ_TAIL, _SUM_SQ_ERR, _FINISH = 12, 13, 14, 15
_LINE = 16
_CYCLE = _LINE + LINE_SLOTS
N_ACC = _CYCLE + CYCLE_SLOTS


class MetricWindow(NamedTuple):
    """Where the window metrics are taken (see :func:`metric_window`).

    Attributes
    ----------
    start : float
        Start of the scan window, in s.
    tail_start : float
        Start of the window's tail (its last third), in s.
    speed : float
        Final reference speed V_d, in m/s.
    distance : float
        Length D of a step scan, V_d·t_end/2, in m (NaN: a raster job, finished
        when the drive comes to rest).
    """

    start: float
    tail_start: float
    speed: float
    distance: float


def metric_window(
    window_start: float, t_end: float, speed: float, raster: bool = False
) -> MetricWindow:
    """The window of a run whose last output row is at ``t_end``.

    Parameters
    ----------
    window_start, t_end : float
        Start of the scan window and time of the run's last output row, in s.
    speed : float
        Final reference speed V_d, in m/s.
    raster : bool
        A raster job (its finish is the drive at rest), not a step scan.

    Returns
    -------
    MetricWindow
        Same bits as :func:`make_window`, the kernels' twin (a step scan).

    Examples
    --------
    >>> metric_window(1.0, 4.0, 0.05)
    MetricWindow(start=1.0, tail_start=3.0, speed=0.05, distance=0.1)
    """
    start, t_end, speed = float(window_start), float(t_end), float(speed)
    distance = math.nan if raster else speed * t_end / 2.0
    return MetricWindow(start, start + TAIL_FRACTION * (t_end - start), speed, distance)


@njit(cache=True)
def make_window(window_start: float, t_end: float, speed: float) -> MetricWindow:
    """:func:`metric_window` for numba kernels (same arithmetic, same bits).

    Examples
    --------
    >>> make_window(1.0, 4.0, 0.05) == metric_window(1.0, 4.0, 0.05)
    True
    """
    tail = window_start + TAIL_FRACTION * (t_end - window_start)
    return MetricWindow(window_start, tail, speed, speed * t_end / 2.0)


@njit(cache=True)
def hull_sizes(acc: np.ndarray) -> tuple[int, int]:
    """Points in use on the upper and the lower side of the run's :class:`Hull`.

    Examples
    --------
    >>> hull_sizes(np.zeros(N_ACC))
    (0, 0)
    """
    return line_hull_sizes(acc, _LINE)


@njit(cache=True, inline="always")
def metrics_reserve(acc: np.ndarray, hull: Hull) -> Hull:
    """Room for one more window point: ``hull`` itself, or a copy with a full side doubled.

    Call it before every :func:`metrics_add` and carry on with what it returns
    (:func:`scanvib.sim.line_fit.line_reserve`).

    Examples
    --------
    >>> acc = np.zeros(N_ACC)
    >>> metrics_reserve(acc, new_hull()).upper.shape  # room left: the same capacity
    (64, 2)
    """
    return line_reserve(acc, _LINE, hull)


@njit(cache=True)
def metrics_start(acc: np.ndarray) -> None:
    """Reset an accumulator vector (length :data:`N_ACC`) for a new run.

    Examples
    --------
    >>> acc = np.ones(N_ACC)
    >>> metrics_start(acc)
    >>> float(np.nanmax(acc)), int(np.isnan(acc).sum())  # zeros, and "not finished yet"
    (0.0, 1)
    """
    acc[:] = 0.0
    acc[_FINISH] = math.nan  # not finished yet


@njit(cache=True, inline="always")  # hot: inlined at numba-IR level
def settle_step(acc: np.ndarray, t: float, v: float, target: float, band: float) -> None:
    """Streaming settling time: account for sample (t, v) after earlier samples.

    ``acc[_SETTLE]`` must hold the first sample time before the first call.
    After the last call, the run settled at ``acc[_SETTLE]`` unless
    ``acc[_PENDING]`` is set (the last sample was outside the band).
    """
    if abs(v - target) > band * abs(target):
        acc[_PENDING] = 1.0
    elif acc[_PENDING] != 0.0:
        acc[_PENDING] = 0.0
        acc[_SETTLE] = t


@njit(cache=True)
def _settling(t: np.ndarray, v: np.ndarray, target: float, band: float) -> float:
    acc = np.zeros(N_ACC)
    acc[_SETTLE] = t[0]
    for i in range(t.size):
        settle_step(acc, t[i], v[i], target, band)
    return math.nan if acc[_PENDING] != 0.0 else acc[_SETTLE]


@njit(cache=True)
def _rms(x: np.ndarray) -> float:
    s = 0.0
    for i in range(x.size):
        s += x[i] * x[i]
    return math.sqrt(s / x.size) if x.size > 0 else math.nan


@njit(cache=True, inline="always")  # hot: inlined at numba-IR level
def metrics_add(acc: np.ndarray, row: np.ndarray, win: MetricWindow, hull: Hull) -> None:
    """Account for one output row (columns :data:`scanvib.model.loop.COLUMNS`).

    Parameters
    ----------
    acc : numpy.ndarray
        Accumulator from :func:`metrics_start`.
    row : numpy.ndarray
        One output sample; rows must arrive in time order.
    win : MetricWindow
        The run's window (s, s, m/s).
    hull : Hull
        What :func:`metrics_reserve` just returned for this row.

    Examples
    --------
    >>> acc, row, win = np.zeros(N_ACC), np.zeros(len(COLUMNS)), metric_window(0.0, 1.0, 1.0)
    >>> metrics_add(acc, row, win, metrics_reserve(acc, new_hull()))
    >>> int(acc[0]), int(acc[9])  # rows seen, window rows seen
    (1, 1)
    """
    t = row[_T]
    vel = row[_VEL]
    u = row[_U]
    u2 = u * u
    err = vel - row[_REF]
    if acc[_N] == 0.0:
        acc[_SETTLE] = t
    else:
        acc[_U_ENERGY] += (t - acc[_T_PREV]) * (u2 + acc[_U2_PREV]) / 2.0
    acc[_N] += 1.0
    acc[_T_PREV] = t
    acc[_U2_PREV] = u2
    acc[_U_MAX] = max(acc[_U_MAX], abs(u))
    acc[_ERR_MAX] = max(acc[_ERR_MAX], abs(err))
    acc[_VEL_LAST] = vel
    settle_step(acc, t, vel, win.speed, SETTLING_BAND)
    if win.distance == win.distance:  # a step scan: the first row at x_t >= D
        if acc[_FINISH] != acc[_FINISH] and row[_XT] >= win.distance:
            acc[_FINISH] = t
    elif abs(vel) > SETTLING_BAND * win.speed:  # a raster job: still moving
        acc[_FINISH] = math.nan
    elif acc[_FINISH] != acc[_FINISH]:  # the first row at rest after the last moving one
        acc[_FINISH] = t
    if t >= win.start:
        a = row[_ACC]
        acc[_SUM_SQ] += a * a  # same order of summation as _rms
        acc[_PEAK] = max(acc[_PEAK], abs(a))
        acc[_SUM_SQ_ERR] += err * err
        if t >= win.tail_start:
            acc[_N_TAIL] += 1.0
            acc[_SUM_SQ_TAIL] += a * a
            cycle_add(acc, _CYCLE, t, err, cycle_gate(win.start, win.tail_start, win.speed))
        acc[_N_WIN] += 1.0
        line_add(acc, _LINE, t, row[_POS], hull)


@njit(cache=True)
def metrics_finish(acc: np.ndarray, win: MetricWindow, hull: Hull, out: np.ndarray) -> None:
    """Write the metrics, in :data:`METRIC_NAMES` order, into ``out``.

    ``settling_time`` is NaN when the run has not settled; ``limit_cycle_freq`` and
    ``limit_cycle_amp`` are NaN when there is no limit cycle, ``finish_time`` when
    the scan did not finish.

    Examples
    --------
    >>> acc, out = np.zeros(N_ACC), np.empty(N_METRICS)
    >>> metrics_finish(acc, metric_window(0.0, 1.0, 1.0), new_hull(), out)  # no rows
    >>> float(out[0]), float(out[2]), float(out[3])
    (nan, 0.0, -1.0)
    """
    n_win = acc[_N_WIN]
    out[0] = math.sqrt(acc[_SUM_SQ] / n_win) if n_win > 0 else math.nan
    out[1] = acc[_PEAK] if n_win > 0 else math.nan
    out[2] = line_ptp(acc, _LINE, hull)
    out[3] = acc[_VEL_LAST] - win.speed
    out[4] = acc[_ERR_MAX]
    out[5] = math.nan if acc[_PENDING] != 0.0 else acc[_SETTLE]
    out[6] = acc[_U_MAX]
    out[7] = acc[_U_ENERGY]
    n_tail = acc[_N_TAIL]
    out[8] = math.sqrt(acc[_SUM_SQ_TAIL] / n_tail) if n_tail > 0 else math.nan
    out[9] = math.sqrt(acc[_SUM_SQ_ERR] / n_win) if n_win > 0 else math.nan
    out[10], out[11], out[12] = cycle_verdict(cycle_stats(acc, _CYCLE), win.speed)
    out[13] = acc[_FINISH]


@njit(cache=True)
def metrics_of_rows(data: np.ndarray, win: MetricWindow) -> np.ndarray:
    """The metrics vector of a run given all its output rows, shape (n, N_OUT).

    Examples
    --------
    >>> rows = np.zeros((4, len(COLUMNS)))
    >>> rows[:, 0] = [0.0, 1.0, 2.0, 3.0]
    >>> rows[:, COLUMNS.index("rel_acc")] = [9.0, 2.0, -2.0, 1.0]
    >>> out = metrics_of_rows(rows, metric_window(1.0, 3.0, 0.0))
    >>> float(out[0]), float(out[8])  # RMS over [1, 3] s, and over the tail [7/3, 3] s
    (1.7320508075688772, 1.0)
    """
    acc = np.empty(N_ACC)
    out = np.empty(N_METRICS)
    hull = new_hull()
    metrics_start(acc)
    for i in range(data.shape[0]):
        hull = metrics_reserve(acc, hull)
        metrics_add(acc, data[i], win, hull)
    metrics_finish(acc, win, hull, out)
    return out


@njit(cache=True)
def detrended_ptp(t: np.ndarray, x: np.ndarray, n: int) -> float:
    """Peak-to-peak of ``x[:n]`` after removing its least-squares line in ``t[:n]``.

    ``t[:n]`` must be non-decreasing; the same hull path as :func:`metrics_add`.

    Examples
    --------
    >>> float(detrended_ptp(np.arange(4.0), np.array([0.0, 2.0, 2.0, 0.0]), 4))
    2.0
    """
    acc = np.zeros(LINE_SLOTS)
    hull = new_hull()
    for i in range(n):
        hull = line_reserve(acc, 0, hull)
        line_add(acc, 0, t[i], x[i], hull)
    return line_ptp(acc, 0, hull)


def metrics_dict(values: np.ndarray) -> dict[str, float | None]:
    """Metric name → value from a metrics vector.

    NaN for "did not happen" (:data:`NONE_WHEN_NAN`: no settling, no limit
    cycle) becomes ``None``; any other NaN stays NaN.

    Examples
    --------
    >>> m = metrics_dict(np.arange(float(N_METRICS)))
    >>> m["vib_rms"], m["speed_error_rms"]
    (0.0, 9.0)
    >>> metrics_dict(np.full(N_METRICS, np.nan))["limit_cycle_amp"] is None
    True
    """
    out: dict[str, float | None] = {k: float(v) for k, v in zip(METRIC_NAMES, values, strict=True)}
    for k in NONE_WHEN_NAN:
        if math.isnan(out[k]):  # type: ignore[arg-type]
            out[k] = None
    return out


def rms(x: np.ndarray) -> float:
    """Root mean square of the samples of ``x`` (NaN when empty).

    Examples
    --------
    >>> rms(np.array([3.0, -4.0, 0.0, 0.0]))
    2.5
    """
    return float(_rms(np.ascontiguousarray(x, dtype=float)))


def detrended_peak_to_peak(t: np.ndarray, x: np.ndarray) -> float:
    """Peak-to-peak of ``x`` after removing its least-squares line in ``t``.

    Samples may come in any order (they are sorted by t first). NaN if any
    sample is not finite; 0 for fewer than 2 samples.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 5)
    >>> round(detrended_peak_to_peak(t, 2.0 * t + np.array([0.0, 1.0, 0.0, 1.0, 0.0])), 12)
    1.0
    """
    t = np.ascontiguousarray(t, dtype=float).ravel()
    x = np.ascontiguousarray(x, dtype=float).ravel()
    if t.size > 1 and not bool(np.all(t[1:] > t[:-1])):
        order = np.lexsort((x, t))
        t, x = t[order], x[order]
    return float(detrended_ptp(t, x, t.size))


def settling_time(t: np.ndarray, v: np.ndarray, target: float, band: float) -> float | None:
    """First time after which ``|v - target| <= band * |target|`` holds to the end.

    Returns ``None`` when the last sample is outside the band.

    Examples
    --------
    >>> settling_time(np.arange(5.0), np.array([0.0, 0.9, 1.05, 0.99, 1.0]), 1.0, 0.02)
    3.0
    """
    t = np.ascontiguousarray(t, dtype=float)
    value = float(_settling(t, np.ascontiguousarray(v, dtype=float), target, band))
    return None if math.isnan(value) else value


def compute_metrics(result: SimulationResult) -> dict[str, float | None]:
    """All metrics of one run (see the module docstring for definitions).

    Parameters
    ----------
    result : SimulationResult
        A finished run; its last row's time ends the window.

    Returns
    -------
    dict
        Metric name → value (those of :data:`NONE_WHEN_NAN` may be ``None``).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.sim.simulate import simulate
    >>> config = PRESETS["paper"].with_values("simulation", duration=1.5, window_start=1.0)
    >>> m = compute_metrics(simulate(config))
    >>> sorted(m) == sorted(METRIC_NAMES), bool(m["vib_rms"] > 0.0)
    (True, True)
    """
    config = result.config
    data = np.ascontiguousarray(result.data, dtype=float)
    start = config.simulation.window_start
    t_end = float(data[-1, _T]) if data.shape[0] > 0 else start
    raster = config.scan.pattern == "raster"
    values = metrics_of_rows(data, metric_window(start, t_end, config.reference.speed, raster))
    return metrics_dict(values)
