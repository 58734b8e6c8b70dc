"""Plant: drive unit, elastic strip and dead zone (Eqs. 1-3 of the paper).

Pure scalar functions, compiled with numba so that the simulation kernel,
the reference solver and the analysis all evaluate the same maths.

Symbols (see ``docs/notation.md``): x_t drive position, x̃_s = x_s - x_t
relative head position, u motor input.
"""

from __future__ import annotations

from numba import njit

__all__ = [
    "COULOMB",
    "DEADZONE",
    "FRICTION_CODES",
    "VISCOUS_COULOMB",
    "deadzone",
    "drive_acceleration",
    "friction_law",
    "relative_acceleration",
    "spring_acceleration",
]


@njit(cache=True)
def deadzone(g: float, d: float) -> float:
    """Dead zone of half width ``d`` (Eq. 3).

    Parameters
    ----------
    g : float
        Spring-damper acceleration of the head, in m/s².
    d : float
        Half width of the dead zone, in m/s² (d ≥ 0).

    Returns
    -------
    float
        f = g - d for g > d, 0 for |g| ≤ d, g + d for g < -d. Continuous in g.

    Examples
    --------
    >>> deadzone(2.0, 0.5), deadzone(0.3, 0.5), deadzone(-2.0, 0.5)
    (1.5, 0.0, -1.5)
    """
    if g > d:
        return g - d
    if g < -d:
        return g + d
    return 0.0


@njit(cache=True)
def drive_acceleration(vel: float, u: float, bt_mt: float, ct_mt: float) -> float:
    """Drive-unit acceleration ẍ_t (Eq. 1), in m/s².

    ẍ_t = -(c_t/m_t) ẋ_t + (b_t/m_t) u

    Examples
    --------
    >>> drive_acceleration(0.05, 0.05, 0.55, 0.55)  # at the matched input: no acceleration
    0.0
    """
    return -ct_mt * vel + bt_mt * u  # Eq. (1)


#: Friction-law codes in the packed parameter vector.
DEADZONE, COULOMB, VISCOUS_COULOMB = 0, 1, 2
FRICTION_CODES = {"deadzone": DEADZONE, "coulomb": COULOMB, "viscous_coulomb": VISCOUS_COULOMB}


@njit(cache=True)
def spring_acceleration(rel_pos: float, rel_vel: float, ks_ms: float, cs_ms: float) -> float:
    """g = -(c_s/m_s) x̃̇_s - (k_s/m_s) x̃_s, the strip's pull on the head (Eq. 3), m/s².

    Examples
    --------
    >>> round(spring_acceleration(-1e-3, 0.0, 2518.0, 1.88), 12)  # pulled back to the drive
    2.518
    """
    return -cs_ms * rel_vel - ks_ms * rel_pos


@njit(cache=True)
def friction_law(
    applied: float, head_vel: float, law: int, d: float, f_static: float, f_kinetic: float,
    f_viscous: float, v_stick: float,
) -> float:  # fmt: skip
    """The head's own acceleration f under a friction law, in m/s².

    Parameters
    ----------
    applied : float
        Everything but friction acting on the head, per head mass (the strip's
        g plus any surface disturbance), m/s².
    head_vel : float
        The head's absolute velocity ẋ_s = ẋ_t + x̃̇_s, m/s.
    law : int
        ``DEADZONE`` (Eq. 3, half width d), ``COULOMB`` or ``VISCOUS_COULOMB``.
    d, f_static, f_kinetic, f_viscous, v_stick : float
        Dead-zone half width (m/s²), break-away and kinetic friction (m/s²),
        viscous friction (1/s) and the Karnopp stick band (m/s).

    Notes
    -----
    Karnopp's model: inside the stick band |ẋ_s| < v_stick friction cancels
    the applied force up to the break-away level, f = deadzone(applied,
    f_static); outside it, f = applied - f_kinetic·sign(ẋ_s) - f_viscous·ẋ_s.
    The paper's dead zone is the same stick rule applied at every speed.

    Examples
    --------
    Sliding forward at 0.01 m/s under Coulomb friction of 0.7 m/s²:

    >>> friction_law(2.0, 0.01, COULOMB, 0.9, 0.9, 0.7, 0.0, 1e-4)
    1.3
    """
    if law == DEADZONE:
        return deadzone(applied, d)  # Eq. (3)
    if abs(head_vel) < v_stick:
        return deadzone(applied, f_static)
    sign = 1.0 if head_vel > 0.0 else -1.0
    f = applied - f_kinetic * sign
    if law == VISCOUS_COULOMB:
        f -= f_viscous * head_vel
    return f


@njit(cache=True)
def relative_acceleration(f: float, drive_acc: float) -> float:
    """Relative acceleration x̃̈_s = f - ẍ_t (Eq. 2), in m/s².

    Examples
    --------
    >>> relative_acceleration(1.5, 0.5)
    1.0
    """
    return f - drive_acc  # Eq. (2)
