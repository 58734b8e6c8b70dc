"""Sensor models: two accelerometers and the encoder velocity.

Each accelerometer reading is

    a_meas = Q_lsb( clip( (1 + scale)·a + bias + n, ±range ) )

with white noise n of density σ_d (m/s²/√Hz); sampled at f, its standard
deviation is σ_d·√(f/2) (the noise power up to the Nyquist frequency). The
sensor samples at its own rate and the controller reads the latest sample.
The relative acceleration is the head reading minus the drive reading, as on
the rig. The encoder velocity is quantized to ``encoder_resolution``.

Standstill calibration (:func:`calibrate`): with the drive at rest before the
scan, both true accelerations are zero, so the mean reading over
``calibration_time`` estimates each offset; the controller subtracts it.

Whether a stuck-reading check can work on these sensors is decided in
:mod:`scanvib.config.sensor_limits` (the settings layer needs it too).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from scanvib.config.params import SensorParams
from scanvib.config.sensor_limits import (
    noise_std,
    sensor_rates,
)

__all__ = [
    "ACCEL_DTYPE",
    "DRIVE",
    "HEAD",
    "SensorModel",
    "build",
    "calibrate",
    "clip_levels",
    "ideal",
    "quantize",
    "read_accelerometer",
]

#: Index of each accelerometer in the arrays below.
DRIVE, HEAD = 0, 1
#: One accelerometer's constants: bias (m/s²), scale error (1), LSB (m/s²), full
#: range (m/s²) and sample period (s; 0: it samples with the controller).
ACCEL_DTYPE = np.dtype(
    [("bias", "f8"), ("scale", "f8"), ("lsb", "f8"), ("full_range", "f8"), ("period", "f8")],
    align=True,
)


@njit(cache=True)
def quantize(value: float, step: float) -> float:
    """Round ``value`` to a multiple of ``step`` (``step = 0``: unchanged)."""
    if step > 0.0:
        return step * math.floor(value / step + 0.5)
    return value


@njit(cache=True)
def read_accelerometer(
    true: float, noise: float, bias: float, scale: float, lsb: float, full_range: float
) -> float:
    """One accelerometer reading, m/s² (see the module docstring)."""
    value = (1.0 + scale) * true + bias + noise
    value = min(max(value, -full_range), full_range)
    return quantize(value, lsb)


class SensorModel(NamedTuple):
    """Everything the compiled kernel needs to read the sensors (it takes this record as it is).

    Attributes
    ----------
    enabled : bool
        False: ideal measurements (every other field is ignored).
    accel : numpy.ndarray
        Shape (2,), :data:`ACCEL_DTYPE`: the constants of the drive and the
        head accelerometer (indices :data:`DRIVE`, :data:`HEAD`).
    noise : numpy.ndarray
        Shape (2, n): the noise sample of each accelerometer sample, m/s².
    encoder_resolution : float
        Velocity quantization, m/s.
    offsets : numpy.ndarray
        Shape (2,): offsets the controller subtracts (from calibration), m/s².

    Examples
    --------
    >>> from scanvib.config.params import MEMS_SENSORS
    >>> model = build(MEMS_SENSORS, controller_rate=1000.0, duration=0.1)
    >>> float(model.accel[HEAD]["period"]), model.noise.shape
    (0.001, (2, 102))
    """

    enabled: bool
    accel: np.ndarray
    noise: np.ndarray
    encoder_resolution: float
    offsets: np.ndarray


def build(params: SensorParams, controller_rate: float, duration: float) -> SensorModel:
    """The sensor model for a run of ``duration`` s at ``controller_rate`` Hz.

    Noise is drawn from ``numpy.random.default_rng(params.seed)``, one stream
    per accelerometer (``SeedSequence.spawn``): the calibration samples first,
    then the scan. The same seed gives the same readings. With
    ``params.enabled`` false the measurements are ideal (:func:`ideal`).
    """
    if not params.enabled:
        return ideal()
    rates = sensor_rates(params, controller_rate)
    densities = (params.drive_acc_noise, params.head_acc_noise)
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(params.seed).spawn(2)]
    n_cal = [round(params.calibration_time * r) if params.calibrate_bias else 0 for r in rates]
    n_run = [math.ceil(duration * r) + 2 for r in rates]
    n_max = max(n_run)
    cal_noise, noise = [], np.zeros((2, n_max))
    for i, (rng, rate, density) in enumerate(zip(streams, rates, densities, strict=True)):
        sigma = noise_std(density, rate)
        cal_noise.append(rng.standard_normal(n_cal[i]) * sigma)
        noise[i, : n_run[i]] = rng.standard_normal(n_run[i]) * sigma
    accel = np.zeros(2, ACCEL_DTYPE)
    accel[DRIVE] = (
        params.drive_acc_bias,
        params.drive_acc_scale,
        params.drive_acc_lsb,
        params.drive_acc_range,
        1.0 / rates[0] if params.drive_acc_rate else 0.0,
    )
    accel[HEAD] = (
        params.head_acc_bias,
        params.head_acc_scale,
        params.head_acc_lsb,
        params.head_acc_range,
        1.0 / rates[1] if params.head_acc_rate else 0.0,
    )
    offsets = calibrate(accel, cal_noise) if params.calibrate_bias else np.zeros(2)
    return SensorModel(
        enabled=bool(params.enabled),
        accel=accel,
        noise=noise,
        encoder_resolution=float(params.encoder_resolution),
        offsets=offsets,
    )


def calibrate(accel: np.ndarray, cal_noise: list[np.ndarray]) -> np.ndarray:
    """Offsets estimated at standstill: the mean reading with zero true acceleration.

    ``accel`` holds the accelerometers' constants (:data:`ACCEL_DTYPE`),
    ``cal_noise`` each one's noise samples during the calibration, m/s².
    """
    offsets = np.zeros(2)
    for i in (DRIVE, HEAD):
        a = accel[i]
        bias, scale, lsb, full_range = a["bias"], a["scale"], a["lsb"], a["full_range"]
        readings = [read_accelerometer(0.0, n, bias, scale, lsb, full_range) for n in cal_noise[i]]
        offsets[i] = float(np.mean(readings)) if readings else 0.0
    return offsets


def ideal() -> SensorModel:
    """Perfect measurements."""
    return SensorModel(False, np.zeros(2, ACCEL_DTYPE), np.zeros((2, 1)), 0.0, np.zeros(2))


def clip_levels(params: SensorParams) -> np.ndarray:
    """|reading| of each accelerometer when clipped at its range (inf: no range, or ideal)."""
    if not params.enabled:
        return np.full(2, math.inf)
    pairs = ((params.drive_acc_range, params.drive_acc_lsb),
             (params.head_acc_range, params.head_acc_lsb))  # fmt: skip
    return np.array([abs(quantize(r, q)) if math.isfinite(r) else math.inf for r, q in pairs])
