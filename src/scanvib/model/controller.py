"""Oscillation-suppression controller: Eqs. (9)-(12) and (17) of the paper.

The unmeasured relative velocity x̃̇_s is replaced by the band-limited
estimate of Eq. (11), realised with two first-order states q₁, q₂:

    q̇₁ = x̃̈_s - q₁/T          w = q₁ - q₂ = (Ts/(Ts+1)) (T/(Ts+1)) x̃̈_s
    q̇₂ = (q₁ - q₂)/T         ∫w dt = T q₂

The error signals (Eqs. 9, 12) and their integral:

    x̃̈_t = ẍ_t - α w - v̇_td
    x̃̇_t = ẋ_t - α T q₂ - v_td

and the dynamic output feedback of Eq. (17), with state u:

    u̇ = -β u - (m_t/b_t) (β² x̃̇_t + 2β x̃̈_t)

Only measured signals enter: ẋ_t, ẍ_t and x̃̈_s.
"""

from __future__ import annotations

from numba import njit

__all__ = [
    "control_rate",
    "error_signals",
    "estimator_rates",
    "feedforward",
    "velocity_estimate",
]


@njit(cache=True)
def estimator_rates(q1: float, q2: float, rel_acc: float, T: float) -> tuple[float, float]:
    """Derivatives (q̇₁, q̇₂) of the relative-velocity estimator (Eq. 11).

    Examples
    --------
    >>> estimator_rates(0.0, 0.0, 2.0, 0.1)
    (2.0, 0.0)
    """
    return rel_acc - q1 / T, (q1 - q2) / T  # Eq. (11) realisation


@njit(cache=True)
def velocity_estimate(q1: float, q2: float) -> float:
    """w = q₁ - q₂, the filtered relative velocity of Eq. (11), in m/s.

    Examples
    --------
    >>> velocity_estimate(0.25, 0.125)
    0.125
    """
    return q1 - q2


@njit(cache=True)
def error_signals(
    drive_vel: float,
    drive_acc: float,
    q1: float,
    q2: float,
    v_td: float,
    a_td: float,
    alpha: float,
    T: float,
) -> tuple[float, float]:
    """Error signals (x̃̇_t, x̃̈_t) of Eqs. (9) and (12), in m/s and m/s².

    Examples
    --------
    With the estimator at rest the errors are the tracking errors of the drive:

    >>> error_signals(0.04, 0.5, 0.0, 0.0, 0.05, 0.25, 60.0, 0.1)
    (-0.010000000000000002, 0.25)
    """
    err_acc = drive_acc - alpha * (q1 - q2) - a_td  # Eq. (12)
    err_vel = drive_vel - alpha * T * q2 - v_td  # integral of Eq. (12)
    return err_vel, err_acc


@njit(cache=True)
def control_rate(u: float, err_vel: float, err_acc: float, beta: float, bt_mt: float) -> float:
    """u̇ of the dynamic output feedback (Eq. 17), in input units per s.

    Examples
    --------
    >>> control_rate(0.0, 0.0, 0.11, 160.0, 0.55)  # -2β x̃̈_t/(b_t/m_t)
    -64.0
    """
    return -beta * u - (beta * beta * err_vel + 2.0 * beta * err_acc) / bt_mt  # Eq. (17)


@njit(cache=True)
def feedforward(v_td: float, a_td: float, bt_mt: float, ct_mt: float) -> float:
    """Speed feed-forward u_ff = (m_t/b_t)(v̇_td + (c_t/m_t) v_td).

    Beyond the paper (docs/model.md, "Speed feed-forward"): it is the input that
    makes Eq. (1) follow v_td exactly, so it removes the steady-state error.

    Examples
    --------
    >>> round(feedforward(0.05, 0.0, 0.55, 0.55), 15)  # steady: u = (c_t/b_t) V_d
    0.05
    """
    return (a_td + ct_mt * v_td) / bt_mt
