"""The closed loop: plant + reference + estimator + controller as one ODE.

State vector ``y`` (all zero at t = 0, except u for a passive run):

==== =========== ==========================================
idx  symbol      meaning
==== =========== ==========================================
0    x_t         drive position, m
1    ẋ_t         drive velocity, m/s
2    x̃_s         head position relative to drive, m
3    x̃̇_s         relative velocity, m/s
4    q₁          estimator state 1 (Eq. 11), m/s
5    q₂          estimator state 2 (Eq. 11), m/s
6    u_c         controller state u of Eq. (17) (passive: the constant u)
7    v_td        reference velocity (Eq. 10), m/s
8    v̇_td        reference acceleration, m/s²
==== =========== ==========================================

The motor input is u = u_c (+ u_ff with feed-forward). Parameters travel to
the compiled code as one float vector built by :func:`pack`; the ``P_*``
constants index it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from scanvib.config.params import Config
from scanvib.model.controller import (
    control_rate,
    error_signals,
    estimator_rates,
    feedforward,
)
from scanvib.model.plant import (
    FRICTION_CODES,
    drive_acceleration,
    friction_law,
    relative_acceleration,
    spring_acceleration,
)
from scanvib.model.reference import reference_jerk

N_STATES = 9
X_T, V_T, XS, VS, Q1, Q2, UC, VTD, ATD = range(N_STATES)

# Parameter vector layout.
P_BT, P_CT, P_KS, P_CS, P_D, P_LINEAR = 0, 1, 2, 3, 4, 5
P_ALPHA, P_BETA, P_T, P_FF, P_PASSIVE, P_UPASS = 6, 7, 8, 9, 10, 11
P_OMEGA, P_XI, P_VD = 12, 13, 14
P_FRICTION, P_FS, P_FC, P_FV, P_VSTICK = 15, 16, 17, 18, 19
N_PARAMS = 20

#: Output columns, in CSV order.
COLUMNS = (
    "t",
    "drive_pos",
    "drive_vel",
    "drive_acc",
    "rel_pos",
    "rel_vel",
    "rel_acc",
    "u",
    "ref_vel",
    "ref_acc",
    "err_vel",
    "err_acc",
)
N_OUT = len(COLUMNS)


def pack(config: Config) -> np.ndarray:
    """The parameter vector of a configuration, for the compiled kernels."""
    p, c, r = config.plant, config.controller, config.reference
    vec = np.zeros(N_PARAMS)
    vec[P_BT], vec[P_CT], vec[P_KS], vec[P_CS], vec[P_D] = p.bt_mt, p.ct_mt, p.ks_ms, p.cs_ms, p.d
    vec[P_LINEAR] = float(p.linear)
    vec[P_ALPHA], vec[P_BETA], vec[P_T] = c.alpha, c.beta, c.T
    vec[P_FF] = float(c.feedforward)
    vec[P_PASSIVE] = float(c.kind == "passive")
    vec[P_UPASS] = config.passive_input
    vec[P_OMEGA], vec[P_XI], vec[P_VD] = r.omega, r.xi, r.speed
    vec[P_FRICTION] = FRICTION_CODES[p.friction]
    vec[P_FS], vec[P_FC], vec[P_FV] = p.friction_static, p.friction_coulomb, p.friction_viscous
    vec[P_VSTICK] = p.stick_velocity
    return vec


def initial_state(params: np.ndarray) -> np.ndarray:
    """Zero initial state; a passive run starts (and stays) at its constant u."""
    y0 = np.zeros(N_STATES)
    if params[P_PASSIVE] != 0.0:
        y0[UC] = params[P_UPASS]
    return y0


@njit(cache=True, inline="always")
def motor_input(y: np.ndarray, p: np.ndarray) -> float:
    """Total motor input u = u_c (+ u_ff when feed-forward is on)."""
    u = y[UC]
    if p[P_FF] != 0.0 and p[P_PASSIVE] == 0.0:
        u += feedforward(y[VTD], y[ATD], p[P_BT], p[P_CT])
    return u


@njit(cache=True, inline="always")
def head_own_acceleration(
    rel_pos: float, rel_vel: float, drive_vel: float, disturbance: float, p: np.ndarray
) -> float:
    """f: the head's own acceleration under the configured friction law (Eqs. 2-3).

    The strip's pull g plus the surface ``disturbance`` (m/s²) is the applied
    force per head mass; the linear plant takes it as it is (Eq. 5), else the
    friction law of ``plant.friction`` acts on it (Eq. 3 for the dead zone).
    """
    applied = spring_acceleration(rel_pos, rel_vel, p[P_KS], p[P_CS]) + disturbance  # Eq. (3)
    if p[P_LINEAR] != 0.0:
        return applied  # Eq. (5)
    return friction_law(
        applied, drive_vel + rel_vel, int(p[P_FRICTION]), p[P_D], p[P_FS], p[P_FC], p[P_FV],
        p[P_VSTICK],
    )  # fmt: skip


@njit(cache=True, inline="always")
def signals(y: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """Instantaneous signals (u, ẍ_t, f, x̃̈_s, x̃̇_t, x̃̈_t) at state ``y``."""
    u = motor_input(y, p)
    acc = drive_acceleration(y[V_T], u, p[P_BT], p[P_CT])  # Eq. (1)
    f = head_own_acceleration(y[XS], y[VS], y[V_T], 0.0, p)
    rel_acc = relative_acceleration(f, acc)  # Eq. (2)
    err_vel, err_acc = error_signals(
        y[V_T], acc, y[Q1], y[Q2], y[VTD], y[ATD], p[P_ALPHA], p[P_T]
    )  # Eqs. (9), (12)
    return u, acc, f, rel_acc, err_vel, err_acc


@njit(cache=True, inline="always")
def rhs(y: np.ndarray, p: np.ndarray, dy: np.ndarray) -> None:
    """Write dy/dt of the closed loop at state ``y`` into ``dy``."""
    _u, acc, _f, rel_acc, err_vel, err_acc = signals(y, p)
    dy[X_T] = y[V_T]
    dy[V_T] = acc
    dy[XS] = y[VS]
    dy[VS] = rel_acc
    dq1, dq2 = estimator_rates(y[Q1], y[Q2], rel_acc, p[P_T])
    dy[Q1] = dq1
    dy[Q2] = dq2
    if p[P_PASSIVE] != 0.0:
        dy[UC] = 0.0
    else:
        dy[UC] = control_rate(y[UC], err_vel, err_acc, p[P_BETA], p[P_BT])  # Eq. (17)
    dy[VTD] = y[ATD]
    dy[ATD] = reference_jerk(y[VTD], y[ATD], p[P_OMEGA], p[P_XI], p[P_VD])


@njit(cache=True, inline="always")
def output_row(t: float, y: np.ndarray, p: np.ndarray, row: np.ndarray) -> None:
    """Fill one output row (see :data:`COLUMNS`) from time and state."""
    u, acc, _f, rel_acc, err_vel, err_acc = signals(y, p)
    row[0] = t
    row[1] = y[X_T]
    row[2] = y[V_T]
    row[3] = acc
    row[4] = y[XS]
    row[5] = y[VS]
    row[6] = rel_acc
    row[7] = u
    row[8] = y[VTD]
    row[9] = y[ATD]
    row[10] = err_vel
    row[11] = err_acc
