"""One explicit Runge-Kutta step for every integrator in scanvib; the method is data.

A method is its Butcher tableau (:class:`ButcherTableau`: ``A``, ``b``, ``c``,
as in :class:`scipy.integrate.RK45`'s class attributes). :func:`rk_step`
advances y' = f(y) by one step h of any explicit tableau:

    k_i = f(y + h Σ_{j<i} a_ij k_j),   y ← y + (h/d) Σ_i b_i k_i,

with the weights kept as integers b_i over a common denominator d, so that
the classical RK4 (:data:`RK4`) rounds exactly as its textbook form
y + h/6 (k₁ + 2k₂ + 2k₃ + k₄): stage sums add only the non-zero a_ij, as
(a_ij h)·k_j, in order of j, and the update sums b_i k_i from i = 1.

Right-hand sides are autonomous (every scanvib model holds its inputs
constant over a step), so ``c`` documents the stage times without entering
the step. Users: the continuous loop (:mod:`scanvib.sim.simulate`,
:mod:`scanvib.sim.batch`), the plant under a held input
(:mod:`scanvib.sim.hybrid`) and the segment simulator of the identification
(:mod:`scanvib.identify.segments`).

:func:`rk_step` is inlined (numba IR) into its caller, where ``f`` and the
tableau are compile-time constants: pass a module-level tableau such as
:data:`RK4` and a compiled ``f(y, args, dy)``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

__all__ = ["RK4", "ButcherTableau", "rk_step", "scratch", "stability_polynomial"]


class ButcherTableau(NamedTuple):
    """An explicit Runge-Kutta method (Butcher tableau).

    Attributes
    ----------
    A : numpy.ndarray
        Stage coefficients a_ij, shape (s, s), strictly lower triangular.
    b : numpy.ndarray
        Weights times ``b_den``, shape (s,): the weights are ``b / b_den``.
    c : numpy.ndarray
        Stage times c_i = Σ_j a_ij (fractions of the step), shape (s,).
    b_den : float
        Common denominator of the weights (1 when ``b`` holds them as they are).

    Examples
    --------
    >>> RK4.b / RK4.b_den
    array([0.16666667, 0.33333333, 0.33333333, 0.16666667])
    >>> bool(np.allclose(RK4.A.sum(axis=1), RK4.c))
    True
    """

    A: np.ndarray
    b: np.ndarray
    c: np.ndarray
    b_den: float

    @property
    def stages(self) -> int:
        """The number of stages s."""
        return int(self.b.size)


#: The classical fourth-order Runge-Kutta method.
RK4 = ButcherTableau(
    A=np.array(
        [[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
    ),
    b=np.array([1.0, 2.0, 2.0, 1.0]),
    c=np.array([0.0, 0.5, 0.5, 1.0]),
    b_den=6.0,
)


@njit(cache=True)
def scratch(tableau: ButcherTableau, n: int) -> np.ndarray:
    """Work rows for :func:`rk_step`: one per stage and one for the stage state, shape (s+1, n).

    Examples
    --------
    >>> scratch(RK4, 9).shape
    (5, 9)
    """
    return np.zeros((tableau.b.size + 1, n))


def stability_polynomial(tableau: ButcherTableau) -> np.ndarray:
    """R(z) = 1 + Σ_k z^k bᵀA^(k-1)𝟙 (coefficients, ascending powers): the gain per step on e^{λt}.

    For an explicit s-stage method R is a polynomial of degree ≤ s.

    Examples
    --------
    >>> stability_polynomial(RK4) * [1, 1, 2, 6, 24]
    array([1., 1., 1., 1., 1.])
    """
    weights = tableau.b / tableau.b_den
    coef = [1.0]
    power = np.ones(tableau.stages)
    for _ in range(tableau.stages):
        coef.append(float(weights @ power))
        power = tableau.A @ power
    return np.array(coef)


@njit(cache=True, inline="always")  # hot: inlined at numba-IR level
def rk_step(
    f: Any,
    y: np.ndarray,
    args: Any,
    h: float,
    tableau: ButcherTableau,
    work: np.ndarray,
    bound: float,
    n: int,
    k1_ready: bool = False,
) -> bool:
    """Advance ``y`` in place by one step ``h`` of the explicit method ``tableau``.

    Parameters
    ----------
    f : compiled function
        The right-hand side, ``f(y, args, dy)`` writes dy/dt at ``y`` into ``dy``.
    y : numpy.ndarray
        State, length n; overwritten with the state one step later.
    args : any
        Passed to ``f`` as it is (parameters, held inputs).
    h : float
        Step, in the unit of time of ``f`` (s).
    tableau : ButcherTableau
        The method (a module-level constant such as :data:`RK4`).
    work : numpy.ndarray
        Scratch of shape (s+1, n) (:func:`scratch`); row i holds k_(i+1).
    bound : float
        Divergence bound on |y| (``inf``: none).
    n : int
        The number of states, ``y.size``: pass the caller's module constant
        (``N_STATES``), so that the loops over the states compile to their
        fixed length (unrolled, as fast as the textbook form).
    k1_ready : bool
        ``work[0]`` already holds f(y) (the caller evaluated it at this state and
        input for its own outputs): the first stage is not evaluated again.

    Returns
    -------
    bool
        ``False`` if a state left the bound or became NaN (every state is
        still advanced).

    Examples
    --------
    One step of y' = -y from y = 1 is R(-h), the stability polynomial. The
    step runs here as plain Python (``py_func``), the same operations as compiled:

    >>> def decay(y, rate, dy):
    ...     dy[0] = -rate * y[0]
    >>> y = np.ones(1)
    >>> rk_step.py_func(decay, y, 1.0, 0.1, RK4, scratch(RK4, 1), np.inf, 1)
    True
    >>> R = np.polyval(stability_polynomial(RK4)[::-1], -0.1)
    >>> bool(abs(y[0] - R) <= 1e-16), bool(abs(y[0] - np.exp(-0.1)) < 1e-7)
    (True, True)
    """
    A, b = tableau.A, tableau.b
    stages = b.size
    stage = work[stages]
    if not k1_ready:
        f(y, args, work[0])
    for i in range(1, stages):
        for m in range(n):
            acc = y[m]
            for j in range(i):
                if A[i, j] != 0.0:
                    acc += A[i, j] * h * work[j, m]
            stage[m] = acc
        f(stage, args, work[i])
    scale = h / tableau.b_den
    ok = True
    for m in range(n):
        total = b[0] * work[0, m]
        for i in range(1, stages):
            total += b[i] * work[i, m]
        y[m] += scale * total
        if not abs(y[m]) <= bound:  # also catches NaN
            ok = False
    return ok
