"""A least-squares line and the peak-to-peak of its residuals, one point at a time.

This is the streaming part of the metric ``rel_pos_pp_detrended``
(:mod:`scanvib.sim.metrics`): the peak-to-peak of x̃_s over the scan window
after removing its least-squares line, in memory that does not grow with
the window.

The line comes from the sums of t', x', t'², t'x' in coordinates relative to
the first point (t' = t - t0, x' = x - x0, so no sum cancels badly), each
summed with a compensation term (Knuth's two-sum): the slope is good to a
few ulps (≤ 1.3e-15 measured), where Welford's centred updates drift like
√n·eps (2e-14 at n = 3000).

The residual r = (x - x̄) - slope·(t - t̄) is linear in the point, so its
maximum sits at a vertex of the upper convex hull of the points and its
minimum at a vertex of the lower hull. Points arrive in time order, so
Andrew's monotone chain keeps both hulls online, and :func:`line_ptp` ranks
only their vertices: exact, in the memory of the hull (:class:`Hull`,
doubled by :func:`line_reserve` when full). That is a few dozen points for
an oscillating x̃_s, the whole window only for a signal concave throughout.

The state lives in :data:`LINE_SLOTS` slots of a float vector from a
``base`` index, so that it can sit inside a larger accumulator.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "HULL_CAPACITY",
    "LINE_SLOTS",
    "Hull",
    "line_add",
    "line_hull_sizes",
    "line_ptp",
    "line_reserve",
    "new_hull",
]

#: Initial capacity (points) of each side of a :class:`Hull`.
HULL_CAPACITY = 64

# Slots from ``base``: points, t0, x0, then the sums of t', x', t'², t'x', each followed by its
# compensation term, then the hull sizes and the overflow flag.
_N, _T0, _X0, _S_T, _S_X, _S_TT, _S_TX = 0, 1, 2, 3, 5, 7, 9
_N_UP, _N_LO, _OVERFLOW = 11, 12, 13
#: Slots of the line-fit state.
LINE_SLOTS = 14


class Hull(NamedTuple):
    """Upper and lower convex hulls of the points (t - t0, x - x0).

    Attributes
    ----------
    upper, lower : numpy.ndarray
        Shape (capacity, 2), float64: rows (s, m); the sizes in use live in
        the state vector. Make one with :func:`new_hull`.
    """

    upper: np.ndarray
    lower: np.ndarray


@njit(cache=True)
def new_hull() -> Hull:
    """An empty :class:`Hull` with :data:`HULL_CAPACITY` points a side.

    Examples
    --------
    >>> new_hull().upper.shape
    (64, 2)
    """
    return Hull(np.empty((HULL_CAPACITY, 2)), np.empty((HULL_CAPACITY, 2)))


@njit(cache=True)
def line_hull_sizes(acc: np.ndarray, base: int) -> tuple[int, int]:
    """Points in use on the upper and the lower side of the hull.

    Examples
    --------
    >>> line_hull_sizes(np.zeros(LINE_SLOTS), 0)
    (0, 0)
    """
    return int(acc[base + _N_UP]), int(acc[base + _N_LO])


@njit(cache=True)
def _grown(side: np.ndarray, n: int) -> np.ndarray:
    bigger = np.empty((2 * side.shape[0], 2))
    bigger[:n] = side[:n]
    return bigger


@njit(cache=True, inline="always")
def line_reserve(acc: np.ndarray, base: int, hull: Hull) -> Hull:
    """Room for one more point: ``hull`` itself, or a copy with a full side doubled.

    Call it before every :func:`line_add` and carry on with what it returns.

    Examples
    --------
    >>> acc = np.zeros(LINE_SLOTS)
    >>> acc[11] = HULL_CAPACITY  # the upper side is full
    >>> line_reserve(acc, 0, new_hull()).upper.shape
    (128, 2)
    """
    n_up, n_lo = int(acc[base + _N_UP]), int(acc[base + _N_LO])
    if n_up < hull.upper.shape[0] and n_lo < hull.lower.shape[0]:
        return hull
    upper = _grown(hull.upper, n_up) if n_up >= hull.upper.shape[0] else hull.upper
    lower = _grown(hull.lower, n_lo) if n_lo >= hull.lower.shape[0] else hull.lower
    return Hull(upper, lower)


@njit(cache=True, inline="always")
def _push(side: np.ndarray, n: int, t: float, x: float, sign: float) -> int:
    """Append (t, x) to a monotone chain of ``n`` points; the new size, or -1 if full.

    ``sign`` +1 keeps an upper hull (pops left turns and collinear points),
    -1 a lower one.
    """
    while n >= 2:
        t1, x1 = side[n - 2, 0], side[n - 2, 1]
        cross = (side[n - 1, 0] - t1) * (x - x1) - (side[n - 1, 1] - x1) * (t - t1)
        if sign * cross < 0.0:
            break
        n -= 1
    if n >= side.shape[0]:
        return -1
    side[n, 0] = t
    side[n, 1] = x
    return n + 1


@njit(cache=True, inline="always")
def _sum(acc: np.ndarray, i: int, v: float) -> None:
    """``acc[i] += v``, the rounding error kept in ``acc[i + 1]`` (Knuth's two-sum)."""
    s = acc[i] + v
    back = s - acc[i]
    acc[i + 1] += (acc[i] - (s - back)) + (v - back)
    acc[i] = s


@njit(cache=True, inline="always")
def line_add(acc: np.ndarray, base: int, t: float, x: float, hull: Hull) -> None:
    """Account for point (t, x) (t non-decreasing) in the line fit and the hulls.

    Examples
    --------
    >>> acc, hull = np.zeros(LINE_SLOTS), new_hull()
    >>> for t, x in [(0.0, 0.0), (1.0, 2.0), (2.0, 2.0), (3.0, 0.0)]:
    ...     hull = line_reserve(acc, 0, hull)
    ...     line_add(acc, 0, t, x, hull)
    >>> float(line_ptp(acc, 0, hull))
    2.0
    """
    if acc[base + _N] == 0.0:
        acc[base + _T0] = t
        acc[base + _X0] = x
    tr = t - acc[base + _T0]
    xr = x - acc[base + _X0]
    _sum(acc, base + _S_T, tr)
    _sum(acc, base + _S_X, xr)
    _sum(acc, base + _S_TT, tr * tr)
    _sum(acc, base + _S_TX, tr * xr)
    acc[base + _N] += 1.0
    if math.isfinite(tr) and math.isfinite(xr):  # otherwise the fit is NaN anyway
        n_up = _push(hull.upper, int(acc[base + _N_UP]), tr, xr, 1.0)
        n_lo = _push(hull.lower, int(acc[base + _N_LO]), tr, xr, -1.0)
        if n_up < 0 or n_lo < 0:  # line_reserve was not called
            acc[base + _OVERFLOW] = 1.0
        else:
            acc[base + _N_UP] = n_up
            acc[base + _N_LO] = n_lo


@njit(cache=True)
def line_ptp(acc: np.ndarray, base: int, hull: Hull) -> float:
    """Peak-to-peak of the residuals of the fitted line (0 below 2 points, NaN if not finite)."""
    n = acc[base + _N]
    if n < 2.0:
        return 0.0
    s_t = acc[base + _S_T] + acc[base + _S_T + 1]
    s_x = acc[base + _S_X] + acc[base + _S_X + 1]
    mean_t, mean_x = s_t / n, s_x / n
    s_tt = (acc[base + _S_TT] + acc[base + _S_TT + 1]) - mean_t * s_t  # centred: Σ(t' - mean)²
    s_tx = (acc[base + _S_TX] + acc[base + _S_TX + 1]) - mean_t * s_x
    if not math.isfinite(mean_x + s_tt + s_tx) or acc[base + _OVERFLOW] != 0.0:
        return math.nan
    slope = s_tx / s_tt if s_tt > 0.0 else 0.0
    hi = -math.inf
    for i in range(int(acc[base + _N_UP])):
        hi = max(hi, (hull.upper[i, 1] - mean_x) - slope * (hull.upper[i, 0] - mean_t))
    lo = math.inf
    for i in range(int(acc[base + _N_LO])):
        lo = min(lo, (hull.lower[i, 1] - mean_x) - slope * (hull.lower[i, 0] - mean_t))
    return hi - lo
