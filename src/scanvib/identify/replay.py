"""Replay a recorded log through the sampled controller, open loop.

:func:`replay` feeds the recorded readings of a log (:mod:`scanvib.identify.logs`),
sample by sample, to the one sampled controller of the project
(:class:`scanvib.discrete.controller.Controller`, designed from the configuration at the
log's sample rate) and records what it would have commanded. The loop is
open: the commands do not act on the recording, so this shows what the
controller sees on real data (its estimate of the relative velocity, its
error signals, its output and any sensor-fault fallback) before the loop is
closed on the rig.

Accelerometer offsets (m/s², subtracted from the readings before the
controller sees them) come from, in this order:

1. the ``offsets=(drive, head)`` argument (CLI ``--offsets DRIVE,HEAD``),
   when given: the user knows them (a separate calibration, a datasheet);
2. with ``sensors.calibrate_bias`` on, the log's leading standstill (at most
   ``sensors.calibration_time``), as the rig calibrates before a scan;
3. with ``sensors.calibrate_bias`` on but no standstill in the log, the
   configured sensors' zero-g offsets ``sensors.drive_acc_bias`` and
   ``sensors.head_acc_bias``, with a warning. Those keys describe the
   accelerometers of the configuration: they are these sensors' offsets
   when the configuration describes this rig (or when the log was made by
   the simulator with it), and they are the best estimate there is without
   a standstill; the warning names them so that a user whose configuration
   describes other sensors passes ``offsets``. When they are both 0 the
   warning says that no offset is removed.

With ``sensors.calibrate_bias`` off no offset is removed (the controller of
such a configuration does not calibrate), unless ``offsets`` is given.

The speed command is that of the configuration (``reference.speed`` from
t = 0, or the raster job of ``[scan]``).

Output columns (:data:`REPLAY_COLUMNS`, SI units):

========== ======= ===============================================================
column     unit    meaning
========== ======= ===============================================================
t          s       sample time (from the log)
u_log      input   the input recorded in the log
u          input   what the controller would have commanded, u[k]
w          m/s     estimated relative velocity w = q₁ - q₂ (Eq. 11)
err_vel    m/s     x̃̇_t of Eq. (12) (integral form)
err_acc    m/s²    x̃̈_t of Eq. (12)
ref_vel    m/s     v_td (Eq. 10)
ref_acc    m/s²    v̇_td
rel_acc    m/s²    measured x̃̈_s with the calibrated offsets removed
fault      0/1     the sensor-fault fallback was active
========== ======= ===============================================================

Each row's signals are those the controller held when it computed u[k]
(state before the step, readings of sample k), as
:func:`scanvib.sim.rig_loop.hybrid_kernel` records them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from scanvib.config import sensor_limits
from scanvib.config.params import Config
from scanvib.discrete.controller import Controller
from scanvib.discrete.sampled import (
    CATD,
    CQ1,
    CQ2,
    CVTD,
    M_ACC,
    M_CMD,
    M_HEAD,
    M_VEL,
    N_MEAS,
    design,
    limits,
)
from scanvib.errors import ParameterError
from scanvib.identify.logs import VALUE_LIMITS, Log, check_rate, check_values
from scanvib.model.controller import error_signals
from scanvib.rig.scan import speed_command
from scanvib.sim.budget import check_cost, time_limit

#: Peak memory of a replay per log sample, bytes (the table and its CSV text; about 3x).
BYTES_PER_SAMPLE = 600.0
#: Compute time of a replay per log sample, s (about 3x the measured 6e-5 s).
SECONDS_PER_SAMPLE = 2e-4

REPLAY_COLUMNS = ("t", "u_log", "u", "w", "err_vel", "err_acc", "ref_vel", "ref_acc", "rel_acc",
                  "fault")  # fmt: skip


def _quiet_channels(
    config: Config, log: Log, rate: float, warn: Callable[[str], None] | None
) -> bool:
    """Whether the log's accelerometer readings repeat more than the configured sensors can.

    The stuck-reading check assumes the configured sensor model; on readings
    that repeat exactly far more often than that model allows (an ideal or a
    simulated noise-free log) it would flag healthy samples, so it is then
    switched off for the replay, with a warning.
    """
    stuck = sensor_limits.stuck_threshold(config.sensors, rate, config.controller.stuck_samples)
    if stuck <= 0 or log.n < 2:
        return False
    sens = config.sensors
    for name, density, lsb in (("drive_acc", sens.drive_acc_noise, sens.drive_acc_lsb),
                               ("head_acc", sens.head_acc_noise, sens.head_acc_lsb)):  # fmt: skip
        x = getattr(log, name)
        observed = float(np.mean(x[1:] == x[:-1]))
        expected = sensor_limits.repeat_probability(sensor_limits.noise_std(density, rate), lsb)
        if observed > max(10.0 * expected, 0.01):
            if warn is not None:
                warn(f"the log's {name} readings repeat exactly in {100 * observed:.3g}% of the "
                     f"samples, which the configured sensors (sensors.{name}_noise = {density:g}) "
                     f"do not ({100 * expected:.2g}%); the stuck-reading check is off for this "
                     "replay")  # fmt: skip
            return True
    return False


def replay_design(config: Config, rate: float, quiet: bool = False) -> Controller:
    """The configured controller (limits and fault checks included) sampled at ``rate`` Hz.

    The fault checks are those the simulator applies (:func:`scanvib.discrete.sampled.limits`):
    the stuck-reading check takes effect only on sensors whose readings do not
    repeat without a fault, and a clipped reading never counts as a repeat;
    ``quiet`` switches it off for a log whose readings repeat anyway.
    """
    at_rate = config.with_values("controller", sample_rate=rate)
    checks = limits(at_rate)
    if quiet:  # readings that repeat without a fault (see _quiet_channels)
        checks["stuck"] = 0
    return Controller(design(config, rate, **checks))


def check_offsets(offsets: tuple[float, float] | None) -> tuple[float, float] | None:
    """Check the ``offsets=(drive, head)`` argument of :func:`replay` (m/s²).

    Raises
    ------
    ParameterError
        Unless it is ``None`` or two finite numbers within ±``VALUE_LIMITS['drive_acc']``.
    """
    if offsets is None:
        return None
    limit = VALUE_LIMITS["drive_acc"]
    try:
        drive, head = (float(v) for v in offsets)
    except (TypeError, ValueError):
        raise ParameterError(
            f"replay offsets = {offsets!r} is invalid; allowed: two numbers (drive, head) in m/s²"
        ) from None
    for name, value in (("drive", drive), ("head", head)):
        if not (math.isfinite(value) and abs(value) <= limit):
            raise ParameterError(
                f"replay offsets {name} = {value!r} m/s² is out of range; "
                f"allowed: a finite number with |offset| <= {limit:g} m/s²"
            )
    return drive, head


def _set_offsets(ctrl: Controller, config: Config, log: Log, rate: float,
                 offsets: tuple[float, float] | None, warn: Callable[[str], None] | None
                 ) -> str:  # fmt: skip
    """Set the controller's offsets (drive, head) as the module docstring says; their source."""
    sens = config.sensors
    if offsets is not None:
        ctrl.offsets[:] = offsets
        return "argument"
    if not sens.calibrate_bias:
        ctrl.offsets[:] = 0.0
        return "none (sensors.calibrate_bias = false)"
    n_cal = round(sens.calibration_time * rate)
    # A standstill is no input and a drive at rest (within an encoder count or 10 µm/s).
    rest = max(2.0 * sens.encoder_resolution, 1e-5)
    moving = (log.u != 0.0) | (np.abs(log.drive_vel) > rest)
    still = int(np.argmax(moving)) if moving.any() else log.n
    n = min(n_cal, max(0, still - 1))
    if n > 0:
        ctrl.calibrate(log.drive_acc[:n], log.head_acc[:n])
        return "standstill"
    drive, head = sens.drive_acc_bias, sens.head_acc_bias
    if drive == 0.0 and head == 0.0:
        text = (
            "no accelerometer offset is removed (sensors.drive_acc_bias and "
            "sensors.head_acc_bias are 0)"
        )
    else:
        text = (
            f"the offsets are taken from the configuration: sensors.drive_acc_bias = {drive:g} "
            f"and sensors.head_acc_bias = {head:g} m/s²"
        )
    if warn is not None:
        warn(
            f"log {log.source!r} does not start with a standstill (u changes at the first "
            f"sample), so the offsets cannot be calibrated from it; {text}. If these are not "
            "this rig's offsets, give them as offsets=(drive, head) (scanvib replay --offsets "
            "DRIVE,HEAD, m/s²) or start the log at rest"
        )
    ctrl.offsets[:] = (drive, head)
    return "configuration"


def replay(
    config: Config, log: Log, warn: Callable[[str], None] | None = None,
    offsets: tuple[float, float] | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:  # fmt: skip
    """Run the sampled controller of ``config`` over the readings of ``log``.

    Parameters
    ----------
    config : Config
        Controller, reference, actuator and sensor-calibration settings;
        ``controller.kind`` ``passive`` replays the constant input.
    log : Log
        The recording (its rate sets the controller's).
    warn : callable, optional
        Receives remarks (e.g. a configured sample rate that differs from the log's,
        or a log without a standstill to calibrate the offsets from).
    offsets : (float, float), optional
        Accelerometer offsets (drive, head) to remove, m/s²; they take
        precedence over the standstill calibration (module docstring).

    Returns
    -------
    table : numpy.ndarray
        Shape (n, len(REPLAY_COLUMNS)).
    summary : dict
        Peaks and RMS of the output and error signals, the offsets used and
        where they came from (``offsets_source``) and the fault fraction.

    Raises
    ------
    ParameterError
        For ``offsets`` that are not two finite numbers in range, or a log
        too long to replay in the time limit (:func:`scanvib.sim.budget.check_cost`).
    LogError
        For a log with a value out of range (:func:`scanvib.identify.logs.check_values`) or
        sampled outside :data:`scanvib.identify.logs.MIN_RATE` ..
        :data:`scanvib.identify.logs.MAX_RATE`.
    """
    offsets = check_offsets(offsets)
    check_values(log)
    check_rate(log.rate, f"log {log.source!r}")
    check_cost(
        f"replay of log {log.source!r} ({log.n} samples)",
        nbytes=log.n * BYTES_PER_SAMPLE,
        seconds=log.n * SECONDS_PER_SAMPLE,
        allowed=f"at most {time_limit() / SECONDS_PER_SAMPLE:.3g} samples (a shorter log)",
    )
    rate = log.rate
    configured = config.controller.sample_rate
    if configured > 0 and abs(configured - rate) > 1e-6 * rate and warn is not None:
        warn(f"controller.sample_rate = {configured:g} Hz but the log is sampled at "
             f"{rate:.6g} Hz; the replay runs at the log's rate")  # fmt: skip
    ctrl = replay_design(config, rate, _quiet_channels(config, log, rate, warn))
    source = _set_offsets(ctrl, config, log, rate, offsets, warn)
    command = speed_command(config, rate, log.n)
    alpha, T = config.controller.error_alpha, config.controller.T
    m = np.empty((log.n, N_MEAS))
    m[:, M_VEL], m[:, M_ACC], m[:, M_HEAD], m[:, M_CMD] = (log.drive_vel, log.drive_acc,
                                                          log.head_acc, command)  # fmt: skip
    trace = ctrl.trace(m)  # one compiled call; c[k] is the state u[k] comes from
    c = trace.c
    # The compiled error_signals' formula, on the whole trace at once (numpy, same rounding).
    err_vel, err_acc = error_signals.py_func(
        log.drive_vel, log.drive_acc - ctrl.offsets[0], c[:, CQ1], c[:, CQ2], c[:, CVTD],
        c[:, CATD], alpha, T,
    )  # fmt: skip
    out = np.zeros((log.n, len(REPLAY_COLUMNS)))
    out[:, 2], out[:, 3], out[:, 4], out[:, 5] = trace.u, c[:, CQ1] - c[:, CQ2], err_vel, err_acc
    out[:, 6], out[:, 7], out[:, 9] = c[:, CVTD], c[:, CATD], trace.fault
    out[:, 0] = log.t
    out[:, 1] = log.u
    out[:, 8] = (log.head_acc - ctrl.offsets[1]) - (log.drive_acc - ctrl.offsets[0])
    summary = {
        "samples": log.n,
        "rate_hz": rate,
        "offsets_m_s2": {"drive": float(ctrl.offsets[0]), "head": float(ctrl.offsets[1])},
        "offsets_source": source,
        "u_peak": float(np.max(np.abs(out[:, 2]))),
        "u_rms": float(np.sqrt(np.mean(out[:, 2] ** 2))),
        "w_peak_m_s": float(np.max(np.abs(out[:, 3]))),
        "err_vel_peak_m_s": float(np.max(np.abs(out[:, 4]))),
        "err_acc_rms_m_s2": float(np.sqrt(np.mean(out[:, 5] ** 2))),
        "fault_fraction": float(np.mean(out[:, 9])),
    }
    return out, summary
