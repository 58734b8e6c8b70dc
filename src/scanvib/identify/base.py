"""What the identification stages share: estimates, calibrations, least squares, filters.

An :class:`Estimate` is a value with its 95 % interval half-width; a
:class:`Calibration` holds one log's accelerometer offsets and scale error
(stage 1 of :func:`scanvib.identify.pipeline.identify`). :func:`ols` is linear
least squares whose standard errors are widened for correlated residuals
(:func:`effective_n`).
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
    "Z95",
    "Calibration",
    "Estimate",
    "IdentifyError",
    "cumtrapz",
    "effective_n",
    "lowpass",
    "ols",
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
    """

    drive_offset: float
    head_offset: float
    drive_scale: float
    standstill: int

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
