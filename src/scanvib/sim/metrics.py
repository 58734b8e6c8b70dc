"""Performance metrics of a run, all in SI units.

The scan window runs from ``simulation.window_start`` to the end of the run;
vibration is measured there, on the relative acceleration x̃̈_s, because in
steady scanning x̃_s may sit anywhere inside the dead band (docs/model.md,
"Vibration is not offset").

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
============================ ======= ==========================================

All metrics are taken on the output samples (every ``save_every``-th step).
An empty scan window (possible only with a coarse ``save_every``) gives NaN
for ``vib_rms`` and ``vib_peak`` and 0 for ``rel_pos_pp_detrended``.

One implementation for single runs and batches
----------------------------------------------
The maths lives in a few numba functions that consume one output row at a
time: :func:`metrics_start`, :func:`metrics_add` and :func:`metrics_finish`.
:func:`compute_metrics` feeds them the rows of a finished run; the batch
kernel of :mod:`scanvib.sim.batch` feeds them each row as it is produced and
never keeps the trajectory. Both therefore give the same bits.

Everything except the detrended peak-to-peak is a streaming reduction. That
one needs the least-squares line before the residuals can be ranked, so the
accumulator keeps the (t, x̃_s) samples of the scan window in a scratch
buffer (16 bytes a sample: under 100 kB per thread for the paper run) and
fits the line in two passes over it (centred sums, numerically stable).
The alternative, a streaming fit plus a second integration to rank the
residuals, would cost a full rerun of every simulation; the buffer is freed
when the run finishes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from scanvib.model.loop import COLUMNS
from scanvib.sim.results import SimulationResult

__all__ = [
    "METRIC_NAMES",
    "N_ACC",
    "N_METRICS",
    "SETTLING_BAND",
    "compute_metrics",
    "detrended_peak_to_peak",
    "detrended_ptp",
    "metrics_add",
    "metrics_dict",
    "metrics_finish",
    "metrics_of_rows",
    "metrics_start",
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
)
N_METRICS = len(METRIC_NAMES)

#: Settling band, as a fraction of V_d.
SETTLING_BAND = 0.02

_T, _VEL, _POS, _ACC, _U, _REF = (
    COLUMNS.index(name) for name in ("t", "drive_vel", "rel_pos", "rel_acc", "u", "ref_vel")
)

# Accumulator layout (one float vector per run).
_N, _T_PREV, _U2_PREV, _U_ENERGY, _U_MAX, _ERR_MAX, _VEL_LAST = 0, 1, 2, 3, 4, 5, 6
_SETTLE, _PENDING, _N_WIN, _SUM_SQ, _PEAK = 7, 8, 9, 10, 11
N_ACC = 12


@njit(cache=True)
def metrics_start(acc: np.ndarray) -> None:
    """Reset an accumulator vector (length :data:`N_ACC`) for a new run."""
    acc[:] = 0.0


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
def metrics_add(
    acc: np.ndarray,
    row: np.ndarray,
    window_start: float,
    speed: float,
    buf_t: np.ndarray,
    buf_x: np.ndarray,
) -> None:
    """Account for one output row (columns :data:`scanvib.model.loop.COLUMNS`).

    Parameters
    ----------
    acc : numpy.ndarray
        Accumulator from :func:`metrics_start`.
    row : numpy.ndarray
        One output sample; rows must arrive in time order.
    window_start : float
        Start of the scan window, in s.
    speed : float
        Final reference speed V_d, in m/s.
    buf_t, buf_x : numpy.ndarray
        Scratch for the window's t (s) and x̃_s (m), as long as the window.
    """
    t = row[_T]
    vel = row[_VEL]
    u = row[_U]
    u2 = u * u
    if acc[_N] == 0.0:
        acc[_SETTLE] = t
    else:
        acc[_U_ENERGY] += (t - acc[_T_PREV]) * (u2 + acc[_U2_PREV]) / 2.0
    acc[_N] += 1.0
    acc[_T_PREV] = t
    acc[_U2_PREV] = u2
    acc[_U_MAX] = max(acc[_U_MAX], abs(u))
    acc[_ERR_MAX] = max(acc[_ERR_MAX], abs(vel - row[_REF]))
    acc[_VEL_LAST] = vel
    settle_step(acc, t, vel, speed, SETTLING_BAND)
    if t >= window_start:
        k = int(acc[_N_WIN])
        a = row[_ACC]
        acc[_SUM_SQ] += a * a  # same order of summation as _rms
        acc[_PEAK] = max(acc[_PEAK], abs(a))
        buf_t[k] = t
        buf_x[k] = row[_POS]
        acc[_N_WIN] = k + 1


@njit(cache=True)
def detrended_ptp(t: np.ndarray, x: np.ndarray, n: int) -> float:
    """Peak-to-peak of ``x[:n]`` after removing its least-squares line in ``t[:n]``."""
    if n < 2:
        return 0.0
    t_mean = 0.0
    x_mean = 0.0
    for i in range(n):
        t_mean += t[i]
        x_mean += x[i]
    t_mean /= n
    x_mean /= n
    s_tt = 0.0
    s_tx = 0.0
    for i in range(n):
        dt = t[i] - t_mean
        s_tt += dt * dt
        s_tx += dt * (x[i] - x_mean)
    slope = s_tx / s_tt if s_tt > 0.0 else 0.0
    lo = math.inf
    hi = -math.inf
    for i in range(n):
        r = (x[i] - x_mean) - slope * (t[i] - t_mean)
        lo = min(lo, r)
        hi = max(hi, r)
    return hi - lo


@njit(cache=True)
def metrics_finish(
    acc: np.ndarray, speed: float, buf_t: np.ndarray, buf_x: np.ndarray, out: np.ndarray
) -> None:
    """Write the metrics, in :data:`METRIC_NAMES` order, into ``out``.

    ``settling_time`` is NaN when the run has not settled.
    """
    n_win = int(acc[_N_WIN])
    out[0] = math.sqrt(acc[_SUM_SQ] / n_win) if n_win > 0 else math.nan
    out[1] = acc[_PEAK] if n_win > 0 else math.nan
    out[2] = detrended_ptp(buf_t, buf_x, n_win)
    out[3] = acc[_VEL_LAST] - speed
    out[4] = acc[_ERR_MAX]
    out[5] = math.nan if acc[_PENDING] != 0.0 else acc[_SETTLE]
    out[6] = acc[_U_MAX]
    out[7] = acc[_U_ENERGY]


@njit(cache=True)
def metrics_of_rows(data: np.ndarray, window_start: float, speed: float) -> np.ndarray:
    """The metrics vector of a run given all its output rows, shape (n, N_OUT)."""
    acc = np.empty(N_ACC)
    buf_t = np.empty(data.shape[0])
    buf_x = np.empty(data.shape[0])
    out = np.empty(N_METRICS)
    metrics_start(acc)
    for i in range(data.shape[0]):
        metrics_add(acc, data[i], window_start, speed, buf_t, buf_x)
    metrics_finish(acc, speed, buf_t, buf_x, out)
    return out


def metrics_dict(values: np.ndarray) -> dict[str, float | None]:
    """Metric name → value from a metrics vector (NaN settling time → ``None``)."""
    out: dict[str, float | None] = {k: float(v) for k, v in zip(METRIC_NAMES, values, strict=True)}
    if math.isnan(out["settling_time"]):  # type: ignore[arg-type]
        out["settling_time"] = None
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

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 5)
    >>> round(detrended_peak_to_peak(t, 2.0 * t + np.array([0.0, 1.0, 0.0, 1.0, 0.0])), 12)
    1.0
    """
    t = np.ascontiguousarray(t, dtype=float)
    return float(detrended_ptp(t, np.ascontiguousarray(x, dtype=float), t.size))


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
        A finished run.

    Returns
    -------
    dict
        Metric name → value (``settling_time`` may be ``None``).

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
    values = metrics_of_rows(data, config.simulation.window_start, config.reference.speed)
    return metrics_dict(values)
