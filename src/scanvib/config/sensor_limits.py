"""When a stuck-reading check can tell a stuck accelerometer from a healthy one.

The threshold that takes effect is :func:`stuck_threshold`. The controller flags an
accelerometer whose reading repeats exactly for ``controller.stuck_samples``
samples. Whether an exact repeat is evidence of a fault depends on the sensor:

* ideal readings (``enabled = false``) or a noise-free channel repeat exactly
  whenever the true acceleration is constant (at rest, at steady speed), so
  the check cannot work there and is off;
* a reading clipped at ±range repeats legitimately; readings at the clip level
  (:func:`scanvib.rig.sensors.clip_levels`) never count as repeats;
* a noisy quantized reading repeats by chance with probability
  p = Σ_k P_k² per sample (P_k: the chance that the noise puts the reading in
  bin k; :func:`repeat_probability`, about lsb/(2σ√π) for σ ≫ lsb), so k
  repeats in a row happen about rate·p^(k-1) times per second. The effective
  threshold is at least the smallest k with at most :data:`FALSE_ALARMS_PER_HOUR`
  chance alarms per hour of operation, and none if p ≥ 1/2 (σ small against
  the lsb): then no k separates a stuck sensor from a quiet one;
* a sensor sampled more slowly than the controller holds each reading for up
  to ⌈f_c/f_s⌉ controller samples, so the count is scaled by that factor.

These rules read only the sensor settings, so the settings layer
(:mod:`scanvib.config.effect`) uses them to tell whether
``controller.stuck_samples`` can take effect, and the sensor models
(:mod:`scanvib.rig.sensors`) and the discrete controller use the same numbers.
"""

from __future__ import annotations

import math

import numpy as np

from scanvib.config.params import SensorParams

__all__ = [
    "FALSE_ALARMS_PER_HOUR",
    "noise_std",
    "repeat_probability",
    "sensor_rates",
    "stuck_threshold",
]


def sensor_rates(params: SensorParams, controller_rate: float) -> tuple[float, float]:
    """Sample rates of the drive and head accelerometers, Hz (0 in the config: the controller's)."""
    return (
        params.drive_acc_rate or controller_rate,
        params.head_acc_rate or controller_rate,
    )


def noise_std(density: float, rate: float) -> float:
    """Standard deviation of white noise of ``density`` (per √Hz) sampled at ``rate``."""
    return density * math.sqrt(rate / 2.0)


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
    rates = sensor_rates(params, controller_rate)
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
