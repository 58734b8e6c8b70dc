"""What the identification stages share: estimates, calibrations, least squares, filters.

An :class:`Estimate` is a value with its 95 % interval half-width; a
:class:`Calibration` holds one log's accelerometer offsets and scale error
(stage 1 of :func:`scanvib.identify.pipeline.identify`). :func:`ols` is linear
least squares whose standard errors are widened for correlated residuals
(:func:`effective_n`); :func:`gram_solve` and :func:`satterthwaite_dof` serve
the covariance of the refinement (:mod:`scanvib.identify.fit`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal
from scipy.integrate import cumulative_trapezoid

from scanvib.errors import ScanvibError
from scanvib.identify.logs import Log

__all__ = [
    "DELAYS",
    "RANK_TOL",
    "Z95",
    "Calibration",
    "Estimate",
    "IdentifyError",
    "cumtrapz",
    "effective_n",
    "gram_solve",
    "lowpass",
    "ols",
    "satterthwaite_dof",
]

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
#: Input delays tried, samples.
DELAYS = (0, 1, 2, 3)


class IdentifyError(ScanvibError):
    """The logs do not carry enough information for a stage (one line; exit 2)."""


@dataclass(frozen=True)
class Estimate:
    """A parameter estimate with its 95 % interval half-width (``nan``: unknown)."""

    value: float
    half_width: float = math.nan
    method: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: value, 95 % interval [lo, hi] and the method that gave it."""
        lo, hi = self.value - self.half_width, self.value + self.half_width
        return {"value": self.value, "ci95": [lo, hi], "method": self.method}


@dataclass(frozen=True)
class Calibration:
    """Accelerometer offsets and the drive accelerometer's scale error, per log.

    Attributes
    ----------
    drive_offset, head_offset : float
        Offsets, m/s² (drive: from the Eq. (1) fit; head: mean at standstill).
    drive_scale : float
        Scale error s of the drive accelerometer (reading = (1+s)·true + o).
    standstill : int
        Number of standstill samples the head offset was taken from.
    drive_scale_se : float
        Standard error of ``drive_scale`` (its least-squares fit and that of
        b_t/m_t it is divided by); 0 when unknown.
    """

    drive_offset: float
    head_offset: float
    drive_scale: float
    standstill: int
    drive_scale_se: float = 0.0

    def head(self, log: Log) -> np.ndarray:
        """The head accelerometer with its offset removed, m/s²."""
        return log.head_acc - self.head_offset

    def drive(self, log: Log) -> np.ndarray:
        """The drive accelerometer corrected for offset and scale, m/s²."""
        return (log.drive_acc - self.drive_offset) / (1.0 + self.drive_scale)


def effective_n(residual: np.ndarray) -> float:
    """Effective number of independent residuals, n(1-ρ)/(1+ρ) with ρ the lag-one correlation."""
    r = residual - residual.mean()
    denom = float(r @ r)
    rho = float(r[1:] @ r[:-1]) / denom if denom > 0 else 0.0
    rho = min(max(rho, 0.0), 0.999)
    return max(2.0, r.size * (1.0 - rho) / (1.0 + rho))


def ols(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares y ≈ X β: (β, standard errors, residual) with the effective-n correction."""
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ beta
    n_eff = effective_n(res)
    dof = max(1.0, n_eff - X.shape[1])
    sigma2 = float(res @ res) / res.size * n_eff / dof
    # Correlated residuals carry n_eff samples' worth of information, not n.
    cov = np.linalg.pinv(X.T @ X) * sigma2 * res.size / n_eff
    return beta, np.sqrt(np.maximum(np.diag(cov), 0.0)), res


def cumtrapz(y: np.ndarray, h: float) -> np.ndarray:
    """Running trapezoidal integral of ``y`` sampled every ``h`` s, starting at 0."""
    return cumulative_trapezoid(y, dx=h, initial=0.0)


def lowpass(x: np.ndarray, cutoff: float, rate: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass at ``cutoff`` Hz (at most 0.45·``rate``)."""
    sos = signal.butter(4, min(cutoff, 0.45 * rate), fs=rate, output="sos")
    return signal.sosfiltfilt(sos, x)


#: Relative size of det(G) below which a segment's 2 × 2 state Gram matrix G counts as rank 1.
RANK_TOL = 1e-9


def gram_solve(
    a11: np.ndarray, a12: np.ndarray, a22: np.ndarray, g1: np.ndarray, g2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-norm least-squares solution c of G·c = g, G = [[a11, a12], [a12, a22]], per segment.

    G = SᵀS is the Gram matrix of a segment's two state columns S and g = Sᵀx,
    so S·c is the projection of x on the columns, which the Kaufman Jacobian
    of :mod:`scanvib.identify.fit` removes. A segment whose states move only
    one row, or none (the head stuck in the dead zone from the segment's
    start), has a singular G: it is then solved with the pseudo-inverse,
    G⁺ = G/tr(G)² for rank 1 and 0 for rank 0, instead of dividing by
    det(G) = 0.

    Parameters
    ----------
    a11, a12, a22 : numpy.ndarray
        Entries of G per segment (SᵀS, the units of the states' residual columns squared).
    g1, g2 : numpy.ndarray
        Sᵀx per segment.

    Returns
    -------
    c1, c2 : numpy.ndarray
        The coefficients of the two state columns, finite.

    Examples
    --------
    >>> import numpy as np
    >>> from scanvib.identify.base import gram_solve
    >>> one = np.ones(1)
    >>> [float(c[0]) for c in gram_solve(2 * one, one, one, 3 * one, 2 * one)]  # full rank
    [1.0, 1.0]
    >>> [float(c[0]) for c in gram_solve(one, 2 * one, 4 * one, one, 2 * one)]  # S = [1, 2]
    [0.2, 0.4]
    >>> [float(c[0]) for c in gram_solve(0 * one, 0 * one, 0 * one, 0 * one, 0 * one)]
    [0.0, 0.0]
    """
    det = a11 * a22 - a12 * a12
    full = det > RANK_TOL * a11 * a22
    d = np.where(full, det, 1.0)
    trace2 = (a11 + a22) ** 2
    t = np.where(trace2 > 0.0, trace2, 1.0)
    rank1 = ~full & (trace2 > 0.0)
    c1 = np.where(full, (a22 * g1 - a12 * g2) / d, np.where(rank1, (a11 * g1 + a12 * g2) / t, 0.0))
    c2 = np.where(full, (a11 * g2 - a12 * g1) / d, np.where(rank1, (a12 * g1 + a22 * g2) / t, 0.0))
    return c1, c2


def satterthwaite_dof(influence: np.ndarray) -> float:
    """Satterthwaite degrees of freedom ν = (Σ ψ_c²)² / Σ ψ_c⁴ of a cluster-robust variance.

    The sandwich variance of one parameter is Σ_c ψ_c², ψ_c = (A·g_c) the
    shift of that parameter that cluster c's score g_c makes (A = (JᵀJ)⁻¹).
    Each term is one cluster's draw, so the variance is itself uncertain,
    and the more so the fewer clusters carry it: matching a scaled χ²_ν to
    the sum (ψ_c² as independent, with variance ∝ ψ_c⁴) gives ν, between 1
    (one cluster carries it all) and C (all alike). The interval then uses
    Student's t_ν quantile (Bell & McCaffrey 2002; Imbens & Kolesár 2016).
    For the head gain γ on 60 seeded synthetic rigs ν had median 6 (1.8 to
    14), although the logs had 24 to 61 segments: the head's large swings
    carry the gain.

    Parameters
    ----------
    influence : numpy.ndarray
        ψ_c per cluster (any unit).

    Returns
    -------
    float
        ν, at least 1 (``inf`` without any nonzero ψ_c).

    Examples
    --------
    >>> import numpy as np
    >>> from scanvib.identify.base import satterthwaite_dof
    >>> satterthwaite_dof(np.array([1.0, -1.0, 1.0, 1.0]))  # four alike
    4.0
    >>> round(satterthwaite_dof(np.array([10.0, 0.1, 0.1])), 3)  # one dominates
    1.0
    """
    psi2 = np.square(np.asarray(influence, dtype=float))
    total = float(psi2.sum())
    if total == 0.0:
        return math.inf
    return max(1.0, total**2 / float(psi2 @ psi2))
