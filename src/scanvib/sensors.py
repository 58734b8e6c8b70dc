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

What "stuck" can mean (:func:`stuck_threshold`). The controller flags an
accelerometer whose reading repeats exactly for ``controller.stuck_samples``
samples. Whether an exact repeat is evidence of a fault depends on the sensor:

* ideal readings (``enabled = false``) or a noise-free channel repeat exactly
  whenever the true acceleration is constant (at rest, at steady speed), so
  the check cannot work there and is off;
* a reading clipped at ±range repeats legitimately; readings at the clip level
  (:func:`clip_levels`) never count as repeats;
* a noisy quantized reading repeats by chance with probability
  p = Σ_k P_k² per sample (P_k: the chance that the noise puts the reading in
  bin k; :func:`repeat_probability`, about lsb/(2σ√π) for σ ≫ lsb), so k
  repeats in a row happen about rate·p^(k-1) times per second. The effective
  threshold is at least the smallest k with at most :data:`FALSE_ALARMS_PER_HOUR`
  chance alarms per hour of operation, and none if p ≥ 1/2 (σ small against
  the lsb): then no k separates a stuck sensor from a quiet one;
* a sensor sampled more slowly than the controller holds each reading for up
  to ⌈f_c/f_s⌉ controller samples, so the count is scaled by that factor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .params import SensorParams

#: Index of each accelerometer in the arrays below.
DRIVE, HEAD = 0, 1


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


@dataclass(frozen=True)
class SensorModel:
    """Everything the compiled kernel needs to read the sensors.

    Attributes
    ----------
    enabled : bool
        False: ideal measurements (every other field is ignored).
    acc : numpy.ndarray
        Shape (2, 5): per accelerometer [bias, scale, lsb, range, period]
        (period 0: sample with the controller).
    noise : numpy.ndarray
        Shape (2, n): the noise sample of each accelerometer sample, m/s².
    encoder_resolution : float
        Velocity quantization, m/s.
    offsets : numpy.ndarray
        Shape (2,): offsets the controller subtracts (from calibration), m/s².
    """

    enabled: bool
    acc: np.ndarray
    noise: np.ndarray
    encoder_resolution: float
    offsets: np.ndarray


def _rates(params: SensorParams, controller_rate: float) -> tuple[float, float]:
    return (
        params.drive_acc_rate or controller_rate,
        params.head_acc_rate or controller_rate,
    )


def noise_std(density: float, rate: float) -> float:
    """Standard deviation of white noise of ``density`` (per √Hz) sampled at ``rate``."""
    return density * math.sqrt(rate / 2.0)


def build(params: SensorParams, controller_rate: float, duration: float) -> SensorModel:
    """The sensor model for a run of ``duration`` s at ``controller_rate`` Hz.

    Noise is drawn from ``numpy.random.default_rng(params.seed)``, one stream
    per accelerometer (``SeedSequence.spawn``): the calibration samples first,
    then the scan. The same seed gives the same readings. With
    ``params.enabled`` false the measurements are ideal (:func:`ideal`).
    """
    if not params.enabled:
        return ideal()
    rates = _rates(params, controller_rate)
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
    acc = np.array(
        [
            [
                params.drive_acc_bias,
                params.drive_acc_scale,
                params.drive_acc_lsb,
                params.drive_acc_range,
                1.0 / rates[0] if params.drive_acc_rate else 0.0,
            ],
            [
                params.head_acc_bias,
                params.head_acc_scale,
                params.head_acc_lsb,
                params.head_acc_range,
                1.0 / rates[1] if params.head_acc_rate else 0.0,
            ],
        ]
    )
    offsets = calibrate(acc, cal_noise) if params.calibrate_bias else np.zeros(2)
    return SensorModel(
        enabled=params.enabled,
        acc=acc,
        noise=noise,
        encoder_resolution=params.encoder_resolution,
        offsets=offsets,
    )


def calibrate(acc: np.ndarray, cal_noise: list[np.ndarray]) -> np.ndarray:
    """Offsets estimated at standstill: the mean reading with zero true acceleration."""
    offsets = np.zeros(2)
    for i in (DRIVE, HEAD):
        bias, scale, lsb, full_range, _ = acc[i]
        readings = [read_accelerometer(0.0, n, bias, scale, lsb, full_range) for n in cal_noise[i]]
        offsets[i] = float(np.mean(readings)) if readings else 0.0
    return offsets


def ideal() -> SensorModel:
    """Perfect measurements."""
    return SensorModel(False, np.zeros((2, 5)), np.zeros((2, 1)), 0.0, np.zeros(2))


#: Accepted rate of chance stuck-sensor alarms on a healthy noisy sensor, per hour.
FALSE_ALARMS_PER_HOUR = 1e-3


def repeat_probability(sigma: float, lsb: float) -> float:
    """Chance that two readings of the same acceleration quantize to the same value.

    Each reading is Q(a + n) with n ~ N(0, σ²) and Q rounding to multiples of
    ``lsb``; the chance is Σ_k P_k² over the bins k, maximised over where a
    lies within a bin. 0 without quantization (σ > 0), 1 without noise.
    """
    if sigma <= 0.0:
        return 1.0
    if lsb <= 0.0:
        return 0.0
    from scipy.special import erf  # lazy: scipy.special costs start-up time

    if sigma > 20.0 * lsb:  # Σ P_k² → lsb ∫ φ² = lsb/(2σ√π): 1e-4 above it here (safe side)
        return lsb / (2.0 * sigma * math.sqrt(math.pi))
    half = math.ceil(8.0 * sigma / lsb + 2.0)
    k = np.arange(-half, half + 1, dtype=float)
    scale = 1.0 / (sigma * math.sqrt(2.0))
    worst = 0.0
    for frac in np.linspace(0.0, 0.5, 11):  # by symmetry, offsets in half a bin suffice
        pk = 0.5 * (erf((k + 0.5 - frac) * lsb * scale) - erf((k - 0.5 - frac) * lsb * scale))
        worst = max(worst, float(np.sum(pk**2)))
    return min(1.0, worst)


def stuck_threshold(params: SensorParams, controller_rate: float, stuck: int) -> int:
    """The stuck-reading threshold that takes effect, in controller samples (0: off).

    Parameters
    ----------
    params : SensorParams
        The sensors of the run.
    controller_rate : float
        Controller sample rate, Hz.
    stuck : int
        ``controller.stuck_samples``: exact repeats of a reading that mean stuck.

    Returns
    -------
    int
        0 if ``stuck`` is 0 or the check cannot work on these sensors (see the
        module docstring); else ``max(stuck, k_min)`` sensor samples times the
        number of controller samples a reading is held, the largest over both
        accelerometers.
    """
    if stuck <= 0 or not params.enabled or not controller_rate > 0.0:
        return 0
    rates = _rates(params, controller_rate)
    densities = (params.drive_acc_noise, params.head_acc_noise)
    lsbs = (params.drive_acc_lsb, params.head_acc_lsb)
    threshold = 0
    for rate, density, lsb in zip(rates, densities, lsbs, strict=True):
        p = repeat_probability(noise_std(density, rate), lsb)
        if p >= 0.5:  # a quiet sensor: repeats are normal, and a stuck one looks the same
            return 0
        k_min = 1
        if p > 0.0:
            k_min = 1 + math.ceil(math.log(FALSE_ALARMS_PER_HOUR / (3600.0 * rate)) / math.log(p))
        hold = max(1, math.ceil(controller_rate / rate - 1e-9))
        threshold = max(threshold, max(stuck, k_min) * hold)
    return threshold


def clip_levels(params: SensorParams) -> np.ndarray:
    """|reading| of each accelerometer when clipped at its range (inf: no range, or ideal)."""
    if not params.enabled:
        return np.full(2, math.inf)
    pairs = ((params.drive_acc_range, params.drive_acc_lsb),
             (params.head_acc_range, params.head_acc_lsb))  # fmt: skip
    return np.array([abs(quantize(r, q)) if math.isfinite(r) else math.inf for r, q in pairs])
