"""``scanvib design``: the rig controller's weights for a rig, checked before they are written.

:func:`design_weights` applies one rule that scales the weights of the rig
controller (:mod:`scanvib.discrete.rig_design`) with the rig's own time scales
and sensor noise; :func:`design_config` returns the rig as given with that
controller (``controller.kind = 'rig'`` and its ``[design]`` section), after the
checks that a run would otherwise fail late or silently. The rule, with
ω_n = √(k_s/m_s) the strip's mode, ω the reference's natural frequency and
g = b_t/m_t the motor gain:

================== ======================================= ====================
weight             rule                                    paper rig (Table 2)
================== ======================================= ====================
``ref_omega``      ω_r = R_REF·ω (quiet sensors: R_QUIET·ω)   1.31 rad/s
``speed_bandwidth`` ω_c = R_BANDWIDTH·ω_r                  3.86 rad/s
``damping``        K_v = κ_v·ω_n·s_n / g                   0.308 input·s/m
``centring``       K_x = κ_x·ω_n²·s_n / g                  84.2 input/m
``estimator_time`` T = τ_T / ω_n                           0.047 s
offset tracker     τ_b = τ_B / ω_r                         1.26 s
================== ======================================= ====================

s_n scales the accelerometer path with the sensor noise. With σ = √(σ_drive² +
σ_head²) the noise density of the relative acceleration (m/s²/√Hz) and σ_MEMS
that of the ``mems`` preset, s_n = min(1, σ_MEMS/σ): a noisier rig gets
proportionally smaller gains (the same noise reaches the drive), and a rig up
to :data:`S_QUIET` times quieter keeps the gains measured for MEMS sensors.
Quieter still (σ ≤ σ_MEMS/S_QUIET, ideal sensors included) the noise no longer
limits the suspension: s_n = :data:`S_QUIET` and ω_r = R_QUIET·ω, the quiet-sensor
weights. They were measured on the Section 4 step with ideal sensors (3 s and
30 s, at 1 and 10 kHz): at ω_r = 4 rad/s every s_n from 20 to 40 stays within
5 dB of Eq. (17) in continuous time without a limit cycle, 44 is 12–15 dB
louder and 50 falls into a limit cycle; S_QUIET = 28 sits in the middle of
that band.

The MEMS constants were chosen by measurement: about 200 random designs, then
Nelder–Mead from the best, of the six weights on the long-scan suite
(:mod:`scanvib.suite`; every scenario, two sensor and plate seeds, 30 s at
1 kHz with the MEMS sensors), minimising the mean vibration against the
passive input in dB plus half the worst scenario's, with a penalty of 10× the
dB by which any scenario is louder than passive; ω_r was held at or above
1.05 rad/s so that the scan finishes within 5 % of the paper design's time
(the reference lags by about 2ξ/ω_r: 1.5 s at ω_r = 1.31 rad/s, against the
0.6 s that Eq. (17)'s own speed error costs the paper's design). The search's
last steps moved the weights in the fourth digit while the rough plate's
figure jumped by several dB between seeds: the objective is rough at that
scale, so the constants are rounded to three digits. The README's "Which
controller for my rig?" gives the measured outcome on ten seeds, against every
other method.

The checks (each a one-line :class:`~scanvib.errors.ParameterError` naming the
field): the rig must be sampled (``controller.sample_rate > 0``); the input the
scan needs, (c_t/b_t)·V_d, must fit under ``actuator.u_max``; the designed
loop's continuous poles (spring engaged) must all have Re p < 0; and the
sample rate must pass the one sample-rate rule
(:func:`scanvib.discrete.sample_rate.sampled_rule_failure`: ω_max·h ≤ 0.6 and a
stable sampled loop), which names the lowest rate that would do.
"""

from __future__ import annotations

import math

import numpy as np

from scanvib.config.design_params import DesignParams
from scanvib.config.params import MEMS_SENSORS, Config, SensorParams
from scanvib.discrete.rig_design import closed_loop_poles
from scanvib.discrete.sample_rate import sampled_rule_failure
from scanvib.errors import ParameterError

__all__ = [
    "DESIGN_SETS",
    "KAPPA_CENTRING",
    "KAPPA_DAMPING",
    "R_BANDWIDTH",
    "R_QUIET",
    "R_REF",
    "S_QUIET",
    "TAU_BIAS",
    "TAU_ESTIMATOR",
    "design_config",
    "design_weights",
    "noise_scale",
]

#: The config fields :func:`design_config` sets itself (a user's value would have no effect).
DESIGN_SETS: frozenset[str] = frozenset(
    {"controller.kind", "controller.offset_tracking"}
    | {f"design.{name}" for name in DesignParams.__dataclass_fields__}
)
#: ω_r / ω: the design's reference against the configured one.
R_REF = 0.1195
#: Sensors this many times quieter than the ``mems`` preset's (or ideal) get the quiet weights.
S_QUIET = 28.0
#: ω_r / ω with quiet sensors.
R_QUIET = 0.364
#: ω_c / ω_r: the PI speed loop against the design's reference.
R_BANDWIDTH = 2.94
#: (b_t/m_t)·K_v / ω_n: the in-band damping rate against the strip's mode.
KAPPA_DAMPING = 0.00338
#: (b_t/m_t)·K_x / ω_n²: the in-band virtual spring against the strip's stiffness.
KAPPA_CENTRING = 0.0184
#: T·ω_n: the estimator's time constant in periods of the mode (radians).
TAU_ESTIMATOR = 2.38
#: τ_b·ω_r: the offset tracker's time constant against the design's reference.
TAU_BIAS = 1.66


def _relative_density(sensors: SensorParams) -> float:
    return math.hypot(sensors.drive_acc_noise, sensors.head_acc_noise)


def noise_scale(config: Config) -> float:
    """s_n, the accelerometer-path scale of the rule (module docstring).

    min(1, σ_MEMS/σ), or :data:`S_QUIET` for sensors at least that much quieter
    than the ``mems`` preset's (ideal sensors, ``sensors.enabled = false``, and
    noise-free ones included).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> noise_scale(PRESETS["mems"]), noise_scale(PRESETS["paper"])
    (1.0, 28.0)
    >>> loud = PRESETS["mems"].with_values("sensors", drive_acc_noise=0.0078, head_acc_noise=0.0078)
    >>> round(noise_scale(loud), 3)
    0.503
    """
    sigma = _relative_density(config.sensors) if config.sensors.enabled else 0.0
    mems = _relative_density(MEMS_SENSORS)
    if sigma * S_QUIET <= mems:
        return S_QUIET
    return min(1.0, mems / sigma)


def design_weights(config: Config) -> tuple[DesignParams, float]:
    """The rule's weights for the rig of ``config`` and its offset tracker τ_b (s).

    Parameters
    ----------
    config : Config
        The rig: plant, reference, sensors (the controller section is not read).

    Returns
    -------
    (DesignParams, float)
        The ``[design]`` section and ``controller.offset_tracking``.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> w, tau_b = design_weights(PRESETS["mems"])
    >>> round(w.ref_omega, 4), round(w.estimator_time, 4), round(tau_b, 3)
    (1.3145, 0.0474, 1.263)
    """
    p = config.plant
    wn = math.sqrt(p.ks_ms)
    s = noise_scale(config)
    ref = (R_QUIET if s == S_QUIET else R_REF) * config.reference.omega
    weights = DesignParams(
        ref_omega=ref,
        speed_bandwidth=R_BANDWIDTH * ref,
        damping=KAPPA_DAMPING * wn * s / p.bt_mt,
        centring=KAPPA_CENTRING * wn * wn * s / p.bt_mt,
        estimator_time=TAU_ESTIMATOR / wn,
    )
    return weights, TAU_BIAS / ref


def design_config(config: Config) -> Config:
    """The rig of ``config`` with the rig controller designed for it (:func:`design_weights`).

    Parameters
    ----------
    config : Config
        The rig, sampled (``controller.sample_rate > 0``). Its sensors, sample
        rate, delay, actuator limits and fault checks are kept as they are.

    Returns
    -------
    Config
        ``controller.kind = 'rig'``, the ``[design]`` weights and the offset
        tracker set; everything else as given. ``scanvib simulate --config``
        runs it.

    Raises
    ------
    ParameterError
        If the rig is not sampled, the scan needs more input than
        ``actuator.u_max``, the designed loop is unstable, or the sample rate
        is too low for it (module docstring); the message names the field.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> designed = design_config(PRESETS["mems"])
    >>> designed.controller.kind, designed.controller.sample_rate
    ('rig', 1000.0)
    >>> design_config(PRESETS["mems"].with_values("controller", sample_rate=20.0))
    Traceback (most recent call last):
    ...
    scanvib.errors.RunRefusedError: controller.sample_rate = 20 Hz is too low for the design: ...
    """
    rate = config.controller.sample_rate
    if not rate > 0:
        raise ParameterError(
            f"controller.sample_rate = {rate:g} Hz: scanvib design makes a sampled controller; "
            "allowed: the rig's sample rate > 0 Hz (e.g. 1000)"
        )
    p, speed, u_max = config.plant, config.reference.speed, config.actuator.u_max
    need = p.ct_mt / p.bt_mt * speed
    if not need < u_max:
        raise ParameterError(
            f"actuator.u_max = {u_max:g} is out of range for the scan: holding "
            f"reference.speed = {speed:g} m/s needs u = (c_t/b_t)·V_d = {need:.4g}; "
            f"allowed: actuator.u_max > {need:.4g}, or a lower reference.speed"
        )
    weights, tau_b = design_weights(config)
    designed = config.with_values("controller", kind="rig", offset_tracking=tau_b)
    designed = designed.with_values("design", **weights.to_dict())
    worst = float(np.max(closed_loop_poles(designed).real))
    if not worst < 0.0:
        raise ParameterError(
            f"plant = {p.to_dict()} cannot be stabilised by the rig controller's rule "
            f"(closed-loop pole Re p = {worst:.4g} 1/s); allowed: a rig whose designed loop "
            "has Re p < 0 (try a higher reference.omega or check the plant's signs)"
        )
    refused = sampled_rule_failure(designed)
    if refused is not None:
        raise refused
    return designed
