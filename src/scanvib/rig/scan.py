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

import numpy as np

from scanvib.config.params import Config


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
