"""Sensor models: two accelerometers and the encoder velocity.

Each accelerometer reading is

    a_meas = Q_lsb( clip( (1 + scale)·a + bias + n, ±range ) )

with white noise n of density σ_d (m/s²/√Hz); sampled at f, its standard
deviation is σ_d·√(f/2) (the noise power up to the Nyquist frequency). The
sensor samples at its own rate and the controller reads the latest sample.
The relative acceleration is the head reading minus the drive reading, as on
the rig. The encoder velocity is quantized to ``encoder_resolution``.

The noise is counter-based (:mod:`scanvib.rig.noise`): sample j of an
accelerometer is a function of the seed, the sensor and j alone
(:func:`accel_noise`), drawn when it is needed, so a run stores no noise and
a batch draws the same noise however it is split.

Standstill calibration (:func:`calibration_offsets`): with the drive at rest
before the scan, both true accelerations are zero, so the mean reading over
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
from scanvib.errors import ParameterError
from scanvib.rig.noise import (
    CAL_DRIVE,
    MAX_SEED,
    SCAN_DRIVE,
    SCAN_HEAD,
    standard_normal,
    stream_key,
)

__all__ = [
    "ACCEL_DTYPE",
    "DRIVE",
    "HEAD",
    "SensorModel",
    "accel_noise",
    "build",
    "calibration_offsets",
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
    keys : numpy.ndarray
        Shape (2,), uint64: the key of each accelerometer's scan noise stream,
        ``stream_key(seed, SCAN_DRIVE)`` and ``stream_key(seed, SCAN_HEAD)``
        (:mod:`scanvib.rig.noise`); :func:`accel_noise` draws from them.
    sigma : numpy.ndarray
        Shape (2,): each accelerometer's noise standard deviation at its own
        sample rate, m/s².
    encoder_resolution : float
        Velocity quantization, m/s.
    offsets : numpy.ndarray
        Shape (2,): offsets the controller subtracts (from calibration), m/s².

    Examples
    --------
    >>> from scanvib.config.params import MEMS_SENSORS
    >>> model = build(MEMS_SENSORS, controller_rate=1000.0, duration=0.1)
    >>> float(model.accel[HEAD]["period"]), model.keys.dtype, model.sigma.shape
    (0.001, dtype('uint64'), (2,))
    """

    enabled: bool
    accel: np.ndarray
    keys: np.ndarray
    sigma: np.ndarray
    encoder_resolution: float
    offsets: np.ndarray


@njit(cache=True)
def accel_noise(model: SensorModel, i: int, j: int) -> float:
    """The noise of sample ``j`` ≥ 0 of accelerometer ``i`` during the scan, m/s².

    ``model.sigma[i] * standard_normal(model.keys[i], j)``: a pure function of
    the seed, the sensor and the sample index, so the kernel draws it when the
    sample is due and nothing is stored (0 for the :func:`ideal` model).

    Parameters
    ----------
    model : SensorModel
        The sensors (:func:`build`).
    i : int
        Accelerometer, :data:`DRIVE` or :data:`HEAD`.
    j : int
        Index of the sensor's sample, counted at its own rate from the scan start.

    Returns
    -------
    float
        The noise added to that reading, m/s².

    Examples
    --------
    >>> from scanvib.config.params import MEMS_SENSORS
    >>> model = build(MEMS_SENSORS, controller_rate=1000.0, duration=1.0)
    >>> x = accel_noise(model, HEAD, 250)
    >>> x == accel_noise(model, HEAD, 250) != accel_noise(model, DRIVE, 250)
    True
    >>> accel_noise(ideal(), DRIVE, 250)
    0.0
    """
    return model.sigma[i] * standard_normal(model.keys[i], j)


@njit(cache=True)
def calibration_offsets(
    accel: np.ndarray, sigma: np.ndarray, seed: int, n_cal: np.ndarray
) -> np.ndarray:
    """Offsets estimated at standstill: the mean reading with zero true acceleration.

    Accelerometer ``i`` takes ``n_cal[i]`` readings
    ``read_accelerometer(0, sigma[i]·standard_normal(stream_key(seed, CAL_DRIVE + i), j), ...)``,
    j = 0 ... n_cal[i] - 1, summed in a plain loop; no readings give 0.

    Parameters
    ----------
    accel : numpy.ndarray
        Shape (2,), :data:`ACCEL_DTYPE`: the accelerometers' constants.
    sigma : numpy.ndarray
        Shape (2,): noise standard deviation of each at its own rate, m/s².
    seed : int
        The run's noise seed, 0 ≤ seed ≤ :data:`scanvib.rig.noise.MAX_SEED`.
    n_cal : numpy.ndarray
        Shape (2,), int64: number of calibration readings of each accelerometer.

    Returns
    -------
    numpy.ndarray
        Shape (2,): the offset of each accelerometer, m/s².

    Examples
    --------
    >>> accel = np.zeros(2, ACCEL_DTYPE)
    >>> accel["bias"], accel["full_range"] = (0.25, -0.5), np.inf
    >>> calibration_offsets(accel, np.zeros(2), 0, np.array([10, 0]))
    array([0.25, 0.  ])
    """
    offsets = np.zeros(2)
    for i in range(2):
        n = n_cal[i]
        if n <= 0:
            continue
        a = accel[i]
        key = stream_key(seed, CAL_DRIVE + i)
        total = 0.0
        for j in range(n):
            noise = sigma[i] * standard_normal(key, j)
            total += read_accelerometer(0.0, noise, a.bias, a.scale, a.lsb, a.full_range)
        offsets[i] = total / n
    return offsets


def build(params: SensorParams, controller_rate: float, duration: float) -> SensorModel:
    """The sensor model for a run at ``controller_rate`` Hz.

    The noise is not drawn here: the record holds one key per accelerometer
    (:mod:`scanvib.rig.noise`, streams :data:`~scanvib.rig.noise.SCAN_DRIVE`
    and :data:`~scanvib.rig.noise.SCAN_HEAD` of ``params.seed``) and the kernel
    draws each sample with :func:`accel_noise` when it is due, so the memory
    does not grow with the run. The standstill calibration
    (:func:`calibration_offsets`) uses streams
    :data:`~scanvib.rig.noise.CAL_DRIVE` and :data:`~scanvib.rig.noise.CAL_HEAD`.
    The same seed gives the same readings. With ``params.enabled`` false the
    measurements are ideal (:func:`ideal`).

    Parameters
    ----------
    params : SensorParams
        The sensor settings; ``params.seed`` must be ≤ 2⁶³ - 1.
    controller_rate : float
        Controller sample rate, Hz (the rate of an accelerometer set to 0 Hz).
    duration : float
        Length of the scan, s. Kept for compatibility: nothing is allocated
        per sample any more, so the model does not depend on it.

    Returns
    -------
    SensorModel
        The record the compiled kernel takes.

    Raises
    ------
    ParameterError
        If ``params.seed`` is above 2⁶³ - 1.

    Examples
    --------
    >>> from scanvib.config.params import MEMS_SENSORS
    >>> a = build(MEMS_SENSORS, 1000.0, 1.0)
    >>> b = build(MEMS_SENSORS, 1000.0, 3600.0)
    >>> bool((a.keys == b.keys).all() and (a.offsets == b.offsets).all())
    True
    """
    del duration  # the noise is drawn on demand
    if not params.enabled:
        return ideal()
    if not 0 <= params.seed <= MAX_SEED:
        raise ParameterError(
            f"sensors.seed = {params.seed!r} is out of range; allowed: an integer "
            f">= 0 and <= {MAX_SEED} (2**63 - 1)"
        )
    rates = sensor_rates(params, controller_rate)
    densities = (params.drive_acc_noise, params.head_acc_noise)
    sigma = np.array([noise_std(d, r) for d, r in zip(densities, rates, strict=True)])
    keys = np.array(
        [stream_key(params.seed, SCAN_DRIVE), stream_key(params.seed, SCAN_HEAD)],
        dtype=np.uint64,
    )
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
    counts = [round(params.calibration_time * r) if params.calibrate_bias else 0 for r in rates]
    offsets = calibration_offsets(accel, sigma, params.seed, np.array(counts, dtype=np.int64))
    return SensorModel(
        enabled=bool(params.enabled),
        accel=accel,
        keys=keys,
        sigma=sigma,
        encoder_resolution=float(params.encoder_resolution),
        offsets=offsets,
    )


def ideal() -> SensorModel:
    """Perfect measurements: no noise (keys and sigma 0), no offsets.

    Examples
    --------
    >>> model = ideal()
    >>> model.enabled, model.keys.tolist(), model.sigma.tolist()
    (False, [0, 0], [0.0, 0.0])
    """
    return SensorModel(
        enabled=False,
        accel=np.zeros(2, ACCEL_DTYPE),
        keys=np.zeros(2, np.uint64),
        sigma=np.zeros(2),
        encoder_resolution=0.0,
        offsets=np.zeros(2),
    )


def clip_levels(params: SensorParams) -> np.ndarray:
    """|reading| of each accelerometer when clipped at its range (inf: no range, or ideal)."""
    if not params.enabled:
        return np.full(2, math.inf)
    pairs = ((params.drive_acc_range, params.drive_acc_lsb),
             (params.head_acc_range, params.head_acc_lsb))  # fmt: skip
    return np.array([abs(quantize(r, q)) if math.isfinite(r) else math.inf for r, q in pairs])
