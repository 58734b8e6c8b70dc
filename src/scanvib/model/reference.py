"""Speed reference of Eq. (10): a second-order filter of the speed step V_d.

V_td(s) = ω² / (s² + 2ξωs + ω²) · V_d(s)

In state form with r = v_td and ṙ = v̇_td (zero initial state):

    v̈_td = ω² (V_d - v_td) - 2ξω v̇_td
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def reference_jerk(v_td: float, a_td: float, omega: float, xi: float, speed: float) -> float:
    """v̈_td of the reference filter (Eq. 10), in m/s³.

    Parameters
    ----------
    v_td, a_td : float
        Reference velocity (m/s) and acceleration (m/s²).
    omega : float
        Natural frequency ω, in rad/s.
    xi : float
        Damping ratio ξ (> 0).
    speed : float
        Final speed V_d, in m/s.
    """
    return omega * omega * (speed - v_td) - 2.0 * xi * omega * a_td  # Eq. (10)
