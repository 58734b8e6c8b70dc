"""The motion a scan makes: the speed command fed to the reference filter.

``pattern = "step"`` is the paper's constant V_d from t = 0. ``pattern =
"raster"`` is a C-scan job: for each of ``lines`` lines, a forward pass of
``line_length`` at V_d, a dwell (the step-over happens on the other axis), a
return pass at ``return_speed`` and another dwell. The command steps between
these speeds; the second-order reference of Eq. (10) turns each step into a
smooth speed transition, so each pass travels ``line_length`` (the filter has
unit DC gain and the area under a filtered step equals the step's).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from scanvib.config.params import Config

__all__ = [
    "CommandSpec",
    "command_at",
    "command_scratch",
    "command_spec",
    "commands",
    "job_duration",
    "line_segments",
    "raster_segments",
    "speed_command",
]


def line_segments(config: Config) -> list[tuple[float, float]]:
    """(duration in s, commanded speed in m/s) of the segments of one raster line."""
    scan, speed = config.scan, config.reference.speed
    back = scan.return_speed or speed
    line = [
        (scan.line_length / speed, speed),
        (scan.dwell, 0.0),
        (scan.line_length / back, -back),
        (scan.dwell, 0.0),
    ]
    return [seg for seg in line if seg[0] > 0.0]


def raster_segments(config: Config, until: float = math.inf) -> list[tuple[float, float]]:
    """(duration in s, commanded speed in m/s) of each raster segment, in order.

    Only the segments that start at or before ``until`` (s) are listed, so a
    run of a few seconds of a job of 10⁹ lines builds a few segments, not 4·10⁹.
    """
    line = line_segments(config)
    out: list[tuple[float, float]] = []
    start = 0.0
    for _ in range(config.scan.lines):
        for seg in line:
            if start > until:
                return out
            out.append(seg)
            start += seg[0]
    return out


def job_duration(config: Config) -> float:
    """Length of the scan job, in s (the step pattern: the run's duration).

    In closed form, ``lines`` times the length of one line.
    """
    if config.scan.pattern == "step":
        return config.simulation.duration
    return config.scan.lines * sum(d for d, _ in line_segments(config))


def speed_command(config: Config, sample_rate: float, n: int) -> np.ndarray:
    """The speed command V_cmd at each of ``n`` controller samples, m/s.

    Past the end of a raster job the command is zero (the drive stops).
    """
    if config.scan.pattern == "step":
        return np.full(n, config.reference.speed)
    t = np.arange(n) / sample_rate
    segments = raster_segments(config, until=float(t[-1]) if n else 0.0)
    if not segments:
        return np.zeros(n)
    # Segment j covers [s_j, s_j+1), the starts summed in order as the job runs.
    bounds = np.concatenate([[0.0], np.cumsum([d for d, _ in segments])])
    speeds = np.append([v for _, v in segments], 0.0)  # after the job: stopped
    index = np.searchsorted(bounds, t, side="right") - 1
    return speeds[np.clip(index, 0, len(segments))]


class CommandSpec(NamedTuple):
    """The speed command of a run as the compiled kernels generate it, sample by sample.

    The kernel asks for V_cmd at samples k = 0, 1, 2, ... in order
    (:func:`command_at`), so a run of any length needs no array of its command.

    Attributes
    ----------
    given : numpy.ndarray
        An explicit command, one value per sample (e.g. an open-loop input);
        empty: the scan pattern below generates it.
    rate : float
        Samples per second, Hz.
    speed : float
        V_d of the ``step`` pattern, m/s.
    raster : bool
        The ``raster`` pattern: the segments below, line after line.
    seg_dur, seg_speed : numpy.ndarray
        Shape (4,): duration (s) and speed (m/s) of the segments of one raster
        line (:func:`line_segments`); the first ``n_seg`` are used.
    n_seg : int
        Segments per line.
    lines : int
        Raster lines; after the last the command is zero.
    lags : numpy.ndarray
        int64, ascending: the lags (samples) of an input shaper's taps; empty: none.
    weights : numpy.ndarray
        The weight of each tap (:meth:`scanvib.discrete.shapers.Shaper.taps`).
    """

    given: np.ndarray
    rate: float
    speed: float
    raster: bool
    seg_dur: np.ndarray
    seg_speed: np.ndarray
    n_seg: int
    lines: int
    lags: np.ndarray
    weights: np.ndarray


def command_spec(
    config: Config,
    sample_rate: float,
    *,
    given: np.ndarray | None = None,
    taps: tuple[np.ndarray, np.ndarray] | None = None,
) -> CommandSpec:
    """The command of ``config`` at ``sample_rate`` Hz, for :func:`command_at`.

    Parameters
    ----------
    config : Config
        Its ``scan`` and ``reference`` sections set the pattern.
    sample_rate : float
        Controller samples per second, Hz.
    given : numpy.ndarray, optional
        An explicit command per sample instead of the pattern.
    taps : (lags, weights), optional
        An input shaper's taps (:meth:`scanvib.discrete.shapers.Shaper.taps`)
        applied to the command, from standstill.

    Examples
    --------
    The generated command equals :func:`speed_command` sample for sample:

    >>> from scanvib.config.params import PRESETS
    >>> config = PRESETS["mems"].with_values("scan", pattern="raster", line_length=0.01, lines=3)
    >>> spec = command_spec(config, 1000.0)
    >>> bool(np.array_equal(commands(spec, 2000), speed_command(config, 1000.0, 2000)))
    True
    """
    segments = line_segments(config) if config.scan.pattern == "raster" else []
    dur, speed = np.zeros(4), np.zeros(4)
    for i, (d, v) in enumerate(segments):
        dur[i], speed[i] = d, v
    lags, weights = taps if taps is not None else (np.zeros(0, np.int64), np.zeros(0))
    return CommandSpec(
        given=np.zeros(0) if given is None else np.ascontiguousarray(given, dtype=np.float64),
        rate=float(sample_rate),
        speed=float(config.reference.speed),
        raster=config.scan.pattern == "raster",
        seg_dur=dur,
        seg_speed=speed,
        n_seg=len(segments),
        lines=int(config.scan.lines),
        lags=np.ascontiguousarray(lags, dtype=np.int64),
        weights=np.ascontiguousarray(weights, dtype=np.float64),
    )


@njit(cache=True)
def command_scratch(spec: CommandSpec) -> np.ndarray:
    """Scratch for :func:`command_at`: the raster cursor (2 values) and the shaper's ring."""
    size = spec.lags[-1] + 1 if spec.lags.size else 1
    out = np.zeros(2 + size)
    out[1] = spec.seg_dur[0] if spec.n_seg > 0 else math.inf
    return out


@njit(cache=True)
def _unshaped(spec: CommandSpec, k: int, cursor: np.ndarray) -> float:
    """V_cmd at sample k before shaping; k must step 0, 1, 2, ... (raster cursor)."""
    if spec.given.size:
        return spec.given[k]
    if not spec.raster:
        return spec.speed
    t = k / spec.rate
    total = spec.lines * spec.n_seg
    j = int(cursor[0])
    # Segment j covers [b_j, b_j+1); the bounds are summed in order, as the job runs.
    while j < total and t >= cursor[1]:
        j += 1
        if j < total:
            cursor[1] = cursor[1] + spec.seg_dur[j % spec.n_seg]
    cursor[0] = j
    return spec.seg_speed[j % spec.n_seg] if j < total else 0.0


@njit(cache=True)
def command_at(spec: CommandSpec, k: int, scratch: np.ndarray) -> float:
    """V_cmd at sample k (call for k = 0, 1, 2, ... in order, with :func:`command_scratch`).

    With shaper taps, y[k] = Σ w_i x[k - lag_i] summed in ascending lag, x = 0
    before the first sample (from standstill), as
    :meth:`scanvib.discrete.shapers.Shaper.apply` computes it.
    """
    x = _unshaped(spec, k, scratch)
    if spec.lags.size == 0:
        return x
    ring = scratch[2:]
    size = ring.size
    ring[k % size] = x
    y = 0.0
    for i in range(spec.lags.size):
        lag = spec.lags[i]
        y += spec.weights[i] * (ring[(k - lag) % size] if k >= lag else 0.0)
    return y


@njit(cache=True)
def commands(spec: CommandSpec, n: int) -> np.ndarray:
    """The first ``n`` samples of :func:`command_at` as an array (for tests and plots)."""
    out = np.empty(n)
    scratch = command_scratch(spec)
    for k in range(n):
        out[k] = command_at(spec, k, scratch)
    return out
