"""The linear closed loop of the paper written out by hand, for tests.

Written from docs/model.md (Eqs. 1, 2, 5, 10-12, 17) with the dead zone off,
not taken from the package, so that the simulator (``tests/sim/test_simulate.py``,
solved exactly with the matrix exponential) and the stability maps
(``tests/analysis/test_maps.py``, its eigenvalues) are checked against the
same independent matrix.
"""

from __future__ import annotations

import numpy as np

from scanvib.config.params import Config

__all__ = ["LOOP", "linear_closed_loop"]

#: The loop's own states in :func:`linear_closed_loop`: ẋ_t, x̃_s, x̃̇_s, q₁, q₂, u. Nothing
#: feeds x_t back and the reference filter (v_td, v̇_td, V_d) is driven by nothing in the loop,
#: so the matrix is block triangular and these six are the closed-loop poles.
LOOP = slice(1, 7)


def linear_closed_loop(config: Config) -> np.ndarray:
    """10×10 matrix of the linear loop, augmented with the constant V_d.

    State: [x_t, ẋ_t, x̃_s, x̃̇_s, q₁, q₂, u, v_td, v̇_td, V_d].
    """
    p, c, r = config.plant, config.controller, config.reference
    a, b, k, cs = p.ct_mt, p.bt_mt, p.ks_ms, p.cs_ms
    al, be, T, w, xi = c.alpha, c.beta, c.T, r.omega, r.xi
    M = np.zeros((10, 10))
    acc = np.zeros(10)  # ẍ_t = -a ẋ_t + b u
    acc[1], acc[6] = -a, b
    rel = -acc  # x̃̈_s = -c_s x̃̇_s - k_s x̃_s - ẍ_t
    rel[2] -= k
    rel[3] -= cs
    err_acc = acc.copy()  # x̃̈_t = ẍ_t - α(q₁ - q₂) - v̇_td
    err_acc[4] -= al
    err_acc[5] += al
    err_acc[8] -= 1
    err_vel = np.zeros(10)  # x̃̇_t = ẋ_t - αT q₂ - v_td
    err_vel[1], err_vel[5], err_vel[7] = 1, -al * T, -1
    M[0, 1] = 1
    M[1] = acc
    M[2, 3] = 1
    M[3] = rel
    M[4] = rel
    M[4, 4] -= 1 / T
    M[5, 4], M[5, 5] = 1 / T, -1 / T
    M[6] = -(be**2 * err_vel + 2 * be * err_acc) / b
    M[6, 6] -= be
    M[7, 8] = 1
    M[8, 7], M[8, 8], M[8, 9] = -(w**2), -2 * xi * w, w**2
    return M
