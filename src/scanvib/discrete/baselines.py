"""What an engineer would use instead of the paper's controller.

Each baseline is a :class:`~scanvib.discrete.sampled.DiscreteDesign`, so it runs in the
same hybrid kernel, through the same sensors, actuator limits and fault
fallback as the paper's controller (:func:`scanvib.sim.hybrid.run_design`). The
controller state keeps the layout of :mod:`scanvib.discrete.sampled`: the reference
filter of Eq. (10) in the same slots (every method follows the same smooth
reference), the integrator in the u_c slot (so back-calculation anti-windup
and the fault fallback work unchanged), and a notch filter, if any, in the
two estimator slots.

PI speed loop on the encoder velocity ẋ_t, tuning rule: with the drive model
of Eq. (1), V(s)/U(s) = (b_t/m_t)/(s + c_t/m_t), the PI u = K_p e + K_i ∫e
(e = v_td − ẋ_t) places both closed-loop poles at −ω_c (critical damping):

    K_p = (2ω_c − c_t/m_t)/(b_t/m_t),    K_i = ω_c²/(b_t/m_t)

with ω_c = ``bandwidth`` (default: the reference's ω, so the loop is as fast
as the speed profile it follows). With integral action the steady-state speed
error is zero.

Notch at the spring mode ω_n = √(k_s/m_s), on the speed error before the PI:

    N(s) = (s² + 2ζ_z ω_n s + ω_n²)/(s² + 2ζ_p ω_n s + ω_n²),

ζ_z = c_s/(2√(k_s m_s)) (the mode's own damping, so the notch cancels the
lightly damped pair) and ζ_p = 0.5 (width).

Shaped reference: the speed command is convolved with an input shaper
(:mod:`scanvib.discrete.shapers`) designed at the nominal mode before it enters the
reference filter (:func:`shaped_command`).
"""

from __future__ import annotations

import math

import numpy as np

from scanvib.config.params import Config
from scanvib.discrete.sampled import (
    CATD,
    CQ1,
    CQ2,
    CU,
    CVTD,
    M_CMD,
    M_VEL,
    N_CTRL,
    N_MEAS,
    DiscreteDesign,
    fallback_row,
    limits,
    sample_period,
    zoh,
)
from scanvib.discrete.shapers import Shaper

#: Pole damping of the notch filter.
NOTCH_WIDTH = 0.5


def mode(config: Config) -> tuple[float, float]:
    """Natural frequency (Hz) and damping ratio of the strip's mode (linear plant)."""
    p = config.plant
    omega = math.sqrt(p.ks_ms)
    return omega / (2 * math.pi), p.cs_ms / (2 * omega)


def pi_gains(config: Config, bandwidth: float | None = None) -> tuple[float, float]:
    """(K_p, K_i) of the PI speed loop by pole placement at −ω_c (see module docstring)."""
    p = config.plant
    wc = config.reference.omega if bandwidth is None else bandwidth
    return (2 * wc - p.ct_mt) / p.bt_mt, wc * wc / p.bt_mt


def pi_matrices(
    config: Config, *, bandwidth: float | None = None, notch: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Continuous (A, B, C_u, D_u) of the PI loop: ċ = A c + B m, u = C_u c + D_u m."""
    kp, ki = pi_gains(config, bandwidth)
    ref = config.reference
    A = np.zeros((N_CTRL, N_CTRL))
    B = np.zeros((N_CTRL, N_MEAS))
    # Reference filter, Eq. (10): the same for every method.
    A[CVTD, CATD] = 1.0
    A[CATD, CVTD], A[CATD, CATD], B[CATD, M_CMD] = (
        -(ref.omega**2),
        -2 * ref.xi * ref.omega,
        ref.omega**2,
    )
    # e = v_td − ẋ_t as a row over (state, measurement).
    e_c, e_m = np.zeros(N_CTRL), np.zeros(N_MEAS)
    e_c[CVTD], e_m[M_VEL] = 1.0, -1.0
    if notch:
        wn = math.sqrt(config.plant.ks_ms)
        zeta_z = mode(config)[1]
        # n̈ + 2ζ_p ω_n ṅ + ω_n² n = e;  e_n = e + 2(ζ_z − ζ_p) ω_n ṅ
        A[CQ1, CQ2] = 1.0
        A[CQ2, CQ1], A[CQ2, CQ2] = -(wn**2), -2 * NOTCH_WIDTH * wn
        A[CQ2] += e_c
        B[CQ2] += e_m
        e_c = e_c.copy()
        e_c[CQ2] += 2 * (zeta_z - NOTCH_WIDTH) * wn
    A[CU] += ki * e_c  # ∫: u_i' = K_i e_n
    B[CU] += ki * e_m
    Cu = kp * e_c
    Cu[CU] += 1.0  # u = K_p e_n + u_i
    Du = kp * e_m
    return A, B, Cu, Du


def pi_design(
    config: Config, *, bandwidth: float | None = None, notch: bool = False
) -> DiscreteDesign:
    """The PI speed loop (optionally with a notch at the spring mode) as a discrete design.

    Sample rate, actuator limits and fault detection come from ``config``
    exactly as for the paper's controller.
    """
    A, B, Cu, Du = pi_matrices(config, bandwidth=bandwidth, notch=notch)
    period = sample_period(config.controller.sample_rate)
    Ad, Bd = zoh(A, B, period)
    return DiscreteDesign(
        Ad=Ad,
        Bd=Bd,
        Cu=Cu,
        period=period,
        initial_u=0.0,
        Fu=fallback_row(config.with_values("controller", kind="paper")),
        Du=Du,
        **limits(config),
    )


def shaped_command(command: np.ndarray, shaper: Shaper, period: float) -> np.ndarray:
    """The speed command after an input shaper (sampled at ``period`` s), from standstill."""
    return shaper.apply(command, period, initial=0.0)
