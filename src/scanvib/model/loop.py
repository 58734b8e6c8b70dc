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

The first four states are the plant's, in the order the sampled simulator
(:mod:`scanvib.sim.hybrid`) integrates them on their own.

The motor input is u = u_c (+ u_ff with feed-forward). The parameters travel
to the compiled code as one record (:data:`LOOP_DTYPE`, built by
:func:`pack`), whose fields are named after the configuration's keys.

Outputs
-------
Every simulator writes its output rows (:data:`COLUMNS`) with
:func:`write_row` and keeps the rows that :func:`is_saved` selects: row 0
(t = 0), every ``save_every``-th row and the last one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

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

__all__ = [
    "ATD",
    "COLUMNS",
    "LOOP_DTYPE",
    "N_OUT",
    "N_STATES",
    "Q1",
    "Q2",
    "UC",
    "VS",
    "VTD",
    "V_T",
    "XS",
    "X_T",
    "head_own_acceleration",
    "initial_state",
    "is_saved",
    "motor_input",
    "n_saved",
    "output_row",
    "pack",
    "pack_table",
    "rhs",
    "saved_rows",
    "signals",
    "write_row",
]

N_STATES = 9
X_T, V_T, XS, VS, Q1, Q2, UC, VTD, ATD = range(N_STATES)

#: The parameter record: (field, NumPy type, value from a configuration), in order.
#: Units: b_t/m_t m/s² per input unit, c_t/m_t 1/s, k_s/m_s 1/s², c_s/m_s 1/s,
#: d and the friction levels m/s², friction_viscous 1/s, stick_velocity and
#: speed m/s, alpha and beta 1/s, T s, passive_input input units, omega rad/s.
_FIELDS: tuple[tuple[str, str, Callable[[Config], Any]], ...] = (
    ("bt_mt", "f8", lambda c: c.plant.bt_mt),
    ("ct_mt", "f8", lambda c: c.plant.ct_mt),
    ("ks_ms", "f8", lambda c: c.plant.ks_ms),
    ("cs_ms", "f8", lambda c: c.plant.cs_ms),
    ("d", "f8", lambda c: c.plant.d),
    ("friction_static", "f8", lambda c: c.plant.friction_static),
    ("friction_coulomb", "f8", lambda c: c.plant.friction_coulomb),
    ("friction_viscous", "f8", lambda c: c.plant.friction_viscous),
    ("stick_velocity", "f8", lambda c: c.plant.stick_velocity),
    ("alpha", "f8", lambda c: c.controller.error_alpha),
    ("beta", "f8", lambda c: c.controller.beta),
    ("T", "f8", lambda c: c.controller.T),
    ("passive_input", "f8", lambda c: c.passive_input),
    ("omega", "f8", lambda c: c.reference.omega),
    ("xi", "f8", lambda c: c.reference.xi),
    ("speed", "f8", lambda c: c.reference.speed),
    ("friction", "i8", lambda c: FRICTION_CODES[c.plant.friction]),
    ("linear", "?", lambda c: c.plant.linear),
    ("feedforward", "?", lambda c: c.controller.feedforward),
    ("passive", "?", lambda c: c.controller.kind == "passive"),
)
#: NumPy dtype of the parameter record of the compiled kernels (see :func:`pack`).
LOOP_DTYPE = np.dtype([(name, kind) for name, kind, _ in _FIELDS], align=True)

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


def pack_table(configs: Sequence[Config]) -> np.ndarray:
    """The parameter records of configurations, for the compiled kernels.

    Parameters
    ----------
    configs : sequence of Config
        Plant, controller and reference settings (the other sections are not used).

    Returns
    -------
    numpy.ndarray
        Shape (N,), dtype :data:`LOOP_DTYPE`; the fields are named after the
        configuration's keys (``kind == "passive"`` is the field ``passive``,
        the friction law the code of :data:`scanvib.model.plant.FRICTION_CODES`).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> table = pack_table([PRESETS["paper"], PRESETS["paper"].with_values("controller", beta=5.0)])
    >>> table["beta"]
    array([160.,   5.])
    """
    table = np.zeros(len(configs), LOOP_DTYPE)
    for name, _, value in _FIELDS:
        table[name] = [value(config) for config in configs]
    return table


def pack(config: Config) -> np.void:
    """The parameter record of one configuration: row 0 of :func:`pack_table`.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> p = pack(PRESETS["paper"])
    >>> float(p["beta"]), bool(p["passive"]), int(p["friction"])
    (160.0, False, 0)
    """
    return pack_table([config])[0]


def initial_state(p: np.void) -> np.ndarray:
    """Zero initial state; a passive run starts (and stays) at its constant u.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> passive = PRESETS["paper"].with_values("controller", kind="passive")
    >>> float(initial_state(pack(passive))[UC]) == passive.passive_input
    True
    """
    y0 = np.zeros(N_STATES)
    if p["passive"]:
        y0[UC] = p["passive_input"]
    return y0


@njit(cache=True, inline="always")
def motor_input(y: np.ndarray, p: Any) -> float:
    """Total motor input u = u_c (+ u_ff when feed-forward is on)."""
    u = y[UC]
    if p.feedforward and not p.passive:
        u += feedforward(y[VTD], y[ATD], p.bt_mt, p.ct_mt)
    return u


@njit(cache=True, inline="always")
def head_own_acceleration(
    rel_pos: float, rel_vel: float, drive_vel: float, disturbance: float, p: Any
) -> float:
    """f: the head's own acceleration under the configured friction law (Eqs. 2-3).

    The strip's pull g plus the surface ``disturbance`` (m/s²) is the applied
    force per head mass; the linear plant takes it as it is (Eq. 5), else the
    friction law of ``plant.friction`` acts on it (Eq. 3 for the dead zone).
    """
    applied = spring_acceleration(rel_pos, rel_vel, p.ks_ms, p.cs_ms) + disturbance  # Eq. (3)
    if p.linear:
        return applied  # Eq. (5)
    return friction_law(
        applied, drive_vel + rel_vel, p.friction, p.d, p.friction_static, p.friction_coulomb,
        p.friction_viscous, p.stick_velocity,
    )  # fmt: skip


@njit(cache=True, inline="always")
def signals(y: np.ndarray, p: Any) -> tuple[float, float, float, float, float, float]:
    """Instantaneous signals (u, ẍ_t, f, x̃̈_s, x̃̇_t, x̃̈_t) at state ``y``.

    Examples
    --------
    At rest the only signal is the reference's error (zero too at t = 0):

    >>> from scanvib.config.params import PRESETS
    >>> p = pack(PRESETS["paper"])
    >>> signals(initial_state(p), p)
    (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    """
    u = motor_input(y, p)
    acc = drive_acceleration(y[V_T], u, p.bt_mt, p.ct_mt)  # Eq. (1)
    f = head_own_acceleration(y[XS], y[VS], y[V_T], 0.0, p)
    rel_acc = relative_acceleration(f, acc)  # Eq. (2)
    err_vel, err_acc = error_signals(
        y[V_T], acc, y[Q1], y[Q2], y[VTD], y[ATD], p.alpha, p.T
    )  # Eqs. (9), (12)
    return u, acc, f, rel_acc, err_vel, err_acc


@njit(cache=True, inline="always")
def rhs(y: np.ndarray, p: Any, dy: np.ndarray) -> None:
    """Write dy/dt of the closed loop at state ``y`` into ``dy``.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> p = pack(PRESETS["paper"])
    >>> dy = np.empty(N_STATES)
    >>> rhs(initial_state(p), p, dy)
    >>> float(dy[ATD]) == 11.0**2 * 0.05  # the reference's jerk ω²·V_d at t = 0
    True
    """
    _u, acc, _f, rel_acc, err_vel, err_acc = signals(y, p)
    dy[X_T] = y[V_T]
    dy[V_T] = acc
    dy[XS] = y[VS]
    dy[VS] = rel_acc
    dq1, dq2 = estimator_rates(y[Q1], y[Q2], rel_acc, p.T)
    dy[Q1] = dq1
    dy[Q2] = dq2
    if p.passive:
        dy[UC] = 0.0
    else:
        dy[UC] = control_rate(y[UC], err_vel, err_acc, p.beta, p.bt_mt)  # Eq. (17)
    dy[VTD] = y[ATD]
    dy[ATD] = reference_jerk(y[VTD], y[ATD], p.omega, p.xi, p.speed)


@njit(cache=True, inline="always")
def write_row(
    row: np.ndarray, t: float, plant: np.ndarray, u: float, drive_acc: float,
    rel_acc: float, ref: tuple[float, float], err: tuple[float, float],
) -> None:  # fmt: skip
    """Write one output row (:data:`COLUMNS`): the one place that knows the column order.

    Parameters
    ----------
    row : numpy.ndarray
        Length :data:`N_OUT`; overwritten.
    t : float
        Time, s.
    plant : numpy.ndarray
        The plant states [x_t, ẋ_t, x̃_s, x̃̇_s] (m, m/s, m, m/s): the first four
        of the loop state.
    u, drive_acc, rel_acc : float
        Motor input (input units), ẍ_t and x̃̈_s (m/s²).
    ref, err : tuple of float
        (v_td, v̇_td) and (x̃̇_t, x̃̈_t): the reference and the errors, m/s and m/s².
    """
    row[0] = t
    row[1] = plant[X_T]
    row[2] = plant[V_T]
    row[3] = drive_acc
    row[4] = plant[XS]
    row[5] = plant[VS]
    row[6] = rel_acc
    row[7] = u
    row[8] = ref[0]
    row[9] = ref[1]
    row[10] = err[0]
    row[11] = err[1]


@njit(cache=True, inline="always")
def output_row(t: float, y: np.ndarray, p: Any, row: np.ndarray) -> None:
    """Fill one output row (see :data:`COLUMNS`) from time and the loop state."""
    u, acc, _f, rel_acc, err_vel, err_acc = signals(y, p)
    write_row(row, t, y, u, acc, rel_acc, (y[VTD], y[ATD]), (err_vel, err_acc))


@njit(cache=True, inline="always")
def is_saved(row: int, last: int, save_every: int) -> bool:
    """Whether row ``row`` of the rows 0 … ``last`` is kept: every ``save_every``-th, and the last.

    Row 0 is the state at t = 0 and row i the state after step (or sub-step) i.

    Examples
    --------
    >>> [r for r in range(8) if is_saved(r, 7, 3)]
    [0, 3, 6, 7]
    """
    return row % save_every == 0 or row == last


@njit(cache=True)
def n_saved(last: int, save_every: int) -> int:
    """How many of the rows 0 … ``last`` :func:`is_saved` keeps.

    Examples
    --------
    >>> n_saved(7, 3), n_saved(6, 3)
    (4, 3)
    """
    n = last // save_every + 1
    if last % save_every != 0:
        n += 1
    return n


@njit(cache=True)
def saved_rows(last: int, save_every: int) -> np.ndarray:
    """The indices of the rows 0 … ``last`` that :func:`is_saved` keeps, in order.

    Examples
    --------
    >>> saved_rows(7, 3)
    array([0, 3, 6, 7])
    """
    rows = np.empty(n_saved(last, save_every), dtype=np.int64)
    j = 0
    for r in range(last + 1):
        if is_saved(r, last, save_every):
            rows[j] = r
            j += 1
    return rows
