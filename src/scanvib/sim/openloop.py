"""Open-loop runs: play a recorded or planned input u(t) on the simulated rig.

An open-loop "controller" is a :class:`~scanvib.discrete.sampled.DiscreteDesign`
whose output is its command (Ad, Bd, Cu zero, Du = [0, 0, 0, 1]), so
:func:`scanvib.sim.hybrid.run_design` with ``command = u`` applies the input as
given, through the same hybrid kernel, sensors, surface and faults as every
sampled run. ``scanvib simulate --controller open-loop --input FILE.csv``
uses :func:`input_config` and :func:`play`; ``scanvib identify`` uses
:func:`play` for the free run of a fitted plant.
"""

from __future__ import annotations

import math

import numpy as np

from scanvib.config.params import Config
from scanvib.discrete.sampled import N_CTRL, N_MEAS, DiscreteDesign
from scanvib.errors import ParameterError
from scanvib.sim.results import SimulationResult

__all__ = ["hold_resample", "input_config", "open_loop_design", "play"]


def open_loop_design(config: Config, rate: float | None = None) -> DiscreteDesign:
    """A :class:`~scanvib.discrete.sampled.DiscreteDesign` whose output is its command: u = V_cmd.

    Played through :func:`scanvib.sim.hybrid.run_design` with ``command = u``, it
    applies a recorded or planned input open loop. Fault detection and the
    actuator limits are off (the input is applied as given).
    """
    rate = rate or config.controller.sample_rate
    if not rate or rate <= 0:
        raise ParameterError(
            f"controller.sample_rate = {rate!r} is out of range for an open-loop run; allowed: > 0"
        )
    du = np.zeros(N_MEAS)
    du[-1] = 1.0  # u = the command
    return DiscreteDesign(
        Ad=np.zeros((N_CTRL, N_CTRL)), Bd=np.zeros((N_CTRL, N_MEAS)), Cu=np.zeros(N_CTRL),
        period=1.0 / rate, anti_windup=False, Du=du,
    )  # fmt: skip


def hold_resample(t: np.ndarray, u: np.ndarray, rate: float) -> np.ndarray:
    """The held input ``u`` (value at t[i] held until t[i+1]) at ``rate`` Hz from t[0].

    The result covers [t[0], t[-1]] (``floor((t[-1]-t[0])·rate) + 1`` samples).

    Examples
    --------
    >>> hold_resample(np.array([0.0, 0.002, 0.005]), np.array([1.0, 2.0, 3.0]), 1000.0)
    array([1., 1., 2., 2., 2., 3.])
    """
    n = math.floor((t[-1] - t[0]) * rate + 1e-9) + 1
    grid = t[0] + np.arange(n) / rate
    index = np.searchsorted(t, grid + 1e-9 / rate, side="right") - 1
    return u[np.clip(index, 0, u.size - 1)]


def play(config: Config, t: np.ndarray, u: np.ndarray) -> SimulationResult:
    """Play the input ``u(t)`` open loop on the simulated rig of ``config``.

    The input is resampled to the controller rate (held) and applied from
    the start of the run; the run covers the input's time span. Sensors,
    surface and faults of ``config`` apply.
    """
    from scanvib.sim.hybrid import (
        run_design,  # the hybrid module imports simulate; keep imports light
    )

    design = open_loop_design(config)
    command = hold_resample(np.asarray(t, float), np.asarray(u, float), 1.0 / design.period)
    return run_design(config, design, np.ascontiguousarray(command))


def input_config(config: Config, t: np.ndarray) -> Config:
    """``config`` for playing an input sampled at times ``t`` (s).

    Without a controller rate the input's own (median) rate is used; the
    run covers the input's span, and the scan window starts no later than
    its middle.
    """
    rate = config.controller.sample_rate or 1.0 / float(np.median(np.diff(t)))
    duration = float(t[-1] - t[0]) + 1.0 / rate
    start = min(config.simulation.window_start, 0.5 * duration)
    config = config.with_values("controller", sample_rate=rate)
    sim = config.simulation
    return config.with_values("simulation", duration=max(duration, sim.dt), window_start=start)
