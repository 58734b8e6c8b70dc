"""Stage 1 of the identification: the drive, Eq. (1), from the encoder.

The integral of Eq. (1), ẋ_t(t) - ẋ_t(t₀) = -(c_t/m_t)∫ẋ_t dt + (b_t/m_t)∫u dt,
is linear in the two ratios and free of any accelerometer error; it is solved
by least squares over all logs (a free constant per log), with the input delay
(0-3 samples) picked by the smallest residual. Eq. (1) with an offset term is
then fitted to the drive accelerometer to calibrate it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scanvib.identify.base import DELAYS, Z95, Calibration, Estimate, IdentifyError, cumtrapz, ols
from scanvib.identify.logs import Log

__all__ = ["DriveFit", "fit_drive", "shift", "standstill"]


@dataclass(frozen=True)
class DriveFit:
    """Result of stage 1."""

    bt_mt: Estimate
    ct_mt: Estimate
    delay: int
    rms: float
    calibrations: list[Calibration] = field(default_factory=list)
    acc_fit: dict[str, float] = field(default_factory=dict)


def shift(u: np.ndarray, delay: int) -> np.ndarray:
    """u delayed by ``delay`` samples (the first value repeated)."""
    if delay == 0:
        return u
    return np.concatenate([np.full(delay, u[0]), u[:-delay]])


def _drive_design(logs: list[Log], delay: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ẋ(t_k) - ẋ(t_0) = -c∫ẋ + b∫u + const_log, stacked over the logs."""
    blocks, ys = [], []
    for i, log in enumerate(logs):
        h = log.period
        v = log.drive_vel
        iu = np.concatenate([[0.0], np.cumsum(shift(log.u, delay)[:-1]) * h])  # held input
        cols = np.zeros((log.n, 2 + len(logs)))
        cols[:, 0] = -cumtrapz(v, h)
        cols[:, 1] = iu
        cols[:, 2 + i] = 1.0
        blocks.append(cols)
        ys.append(v - v[0])
    return np.vstack(blocks), np.concatenate(ys)


def standstill(log: Log, min_samples: int = 50) -> np.ndarray:
    """Mask of the leading standstill: the samples before u first leaves 0.

    The last one is left out (its reading may already see the first input);
    fewer than ``min_samples`` samples count as no standstill.
    """
    moving = log.u != 0.0
    first = int(np.argmax(moving)) if moving.any() else log.n
    mask = np.zeros(log.n, dtype=bool)
    if first >= min_samples:
        mask[: first - 1] = True
    return mask


def fit_drive(logs: list[Log]) -> DriveFit:
    """Stage 1: b_t/m_t and c_t/m_t from the encoder, then the drive accelerometer's calibration.

    Raises
    ------
    IdentifyError
        If the drive never moved, or u and ẋ_t are too collinear to separate.
    """
    if all(np.ptp(log.drive_vel) == 0.0 for log in logs):
        raise IdentifyError(
            "the drive never moved in the logs; play a test plan (scanvib testplan)"
        )
    best = None
    for delay in DELAYS:
        X, y = _drive_design(logs, delay)
        beta, se, res = ols(X, y)
        rms = float(np.sqrt(np.mean(res**2)))
        if best is None or rms < best[0]:
            best = (rms, delay, beta, se)
    rms, delay, beta, se = best  # type: ignore[misc]
    ct, bt = float(beta[0]), float(beta[1])
    if not (bt > 0.0 and ct >= -3 * se[0] and se[1] < 0.2 * abs(bt)):
        raise IdentifyError(
            f"Eq. (1) does not fit the logs (b_t/m_t = {bt:.4g} ± {Z95 * se[1]:.2g}, "
            f"c_t/m_t = {ct:.4g}); check the units of u and drive_vel"
        )
    calibrations, acc_fit = [], {}
    for log in logs:
        # Accelerometer form: the reading at t_k sees the input of the previous sample.
        u_prev = shift(log.u, delay + 1)
        X = np.column_stack([-log.drive_vel, u_prev, np.ones(log.n)])
        coef, coef_se, _ = ols(X, log.drive_acc)
        scale = float(coef[1] / bt - 1.0)
        # s = b_acc/b_t - 1: the accelerometer fit and the encoder fit see independent noise.
        scale_se = float(np.hypot(coef_se[1] / bt, coef[1] * se[1] / bt**2))
        still = standstill(log)
        head_offset = float(np.mean(log.head_acc[still])) if still.any() else 0.0
        calibrations.append(Calibration(float(coef[2]), head_offset, scale, int(still.sum()),
                                        scale_se))  # fmt: skip
        acc_fit = {"ct_mt_acc": float(coef[0]), "bt_mt_acc": float(coef[1]),
                   "offset": float(coef[2]), "bt_mt_acc_se": float(coef_se[1])}  # fmt: skip
    method = "integral of Eq. (1) on the encoder, least squares"
    return DriveFit(
        bt_mt=Estimate(bt, Z95 * float(se[1]), method),
        ct_mt=Estimate(max(ct, 0.0), Z95 * float(se[0]), method),
        delay=delay, rms=rms, calibrations=calibrations, acc_fit=acc_fit,
    )  # fmt: skip
