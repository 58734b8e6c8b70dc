"""The covariance of the refined outer parameters (:mod:`scanvib.identify.fit`).

The residual of the multiple-shooting fit is far from white, so its
covariance is the cluster-robust sandwich with one cluster per shooting
segment (:func:`cluster_covariance`, on the rows :func:`segment_ids` names),
and the head gain γ also carries the error of the stage-1 drive scale it was
fitted against (:func:`drive_scale_sensitivity`). ``problem`` is a
:class:`scanvib.identify.fit.Problem`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from scanvib.identify.base import Calibration

__all__ = ["cluster_covariance", "drive_scale_sensitivity", "segment_ids"]


def drive_scale_sensitivity(problem: Any, J: np.ndarray, A: np.ndarray,
                            cals: list[Calibration]) -> np.ndarray:  # fmt: skip
    """How the fitted outer parameters move with each log's stage-1 drive scale ŝ_d.

    The measured relative acceleration is head - (drive_acc - o_d)/(1 + ŝ_d), so
    ∂r/∂ŝ_d = cal.drive/(1 + ŝ_d)/σ_rel on that log's acceleration rows; at the
    optimum the outer parameters follow it by ∂y/∂ŝ_d = -A·Jᵀ·∂r/∂ŝ_d (implicit
    function theorem on the normal equations; J is the Kaufman Jacobian, whose
    columns are already free of the segment states, and A = (JᵀJ)⁻¹).

    Returns
    -------
    numpy.ndarray
        n_y × n_logs, natural units (γ per unit of ŝ_d in row :data:`N_THETA`).

    Examples
    --------
    One parameter, an offset fitted to two rows, drive readings of 2 m/s²:
    raising ŝ_d by δ lowers the corrected drive by 2δ, so the offset rises 2δ.

    >>> from types import SimpleNamespace as NS
    >>> import numpy as np
    >>> from scanvib.identify.base import Calibration
    >>> from scanvib.identify.covariance import drive_scale_sensitivity
    >>> problem = NS(preps=[NS(log=NS(drive_acc=np.array([2.0, 2.0])))], sigma_rel=1.0,
    ...              rows=[(np.arange(2), np.arange(0), None, None)], scale=np.ones(1), n_y=1)
    >>> J = -np.ones((2, 1))
    >>> drive_scale_sensitivity(problem, J, np.linalg.inv(J.T @ J), [Calibration(0, 0, 0, 0)])
    array([[2.]])
    """
    out = np.zeros((problem.n_y, len(cals)))
    start = 0
    for n, (prep, cal, (rel, vrows, _, _)) in enumerate(
        zip(problem.preps, cals, problem.rows, strict=True)
    ):
        column = np.zeros(J.shape[0])
        column[start : start + rel.size] = (
            cal.drive(prep.log)[rel] / (1.0 + cal.drive_scale) / problem.sigma_rel
        )
        out[:, n] = -(A @ (J.T @ column)) * problem.scale
        start += rel.size + vrows.size
    return out


def segment_ids(problem: Any, stride: int) -> np.ndarray:
    """The shooting segment (numbered over all logs) of every row of the outer residual.

    ``stride``: every ``stride``-th sample of a segment has a speed row.
    """
    ids, base = [], 0
    for (_, _, seg, _), p in zip(problem.rows, problem.preps, strict=True):
        ids += [seg + base, seg[::stride] + base]
        base += int(p.starts.size)
    return np.concatenate(ids)


def cluster_covariance(problem: Any, J: np.ndarray, r: np.ndarray, A: np.ndarray,
                       stride: int) -> tuple[np.ndarray, int, np.ndarray]:  # fmt: skip
    """Cluster-robust (sandwich) covariance of the outer parameters, one cluster per segment.

    A·(Σ_c g_c g_cᵀ)·A · C/(C-1) with A = (JᵀJ)⁻¹ (given), g_c = J_cᵀ r_c the
    score of cluster c (the rows of one shooting segment) and C the clusters.
    It needs neither white nor homoscedastic residuals: whatever
    the residual's correlation within a segment (sensor filtering, encoder
    quantization, the model's own error at the dead zone's switches), each
    segment's score J_cᵀ r_c enters as one independent draw. Returns the
    covariance (scaled units), the number C of segments with rows and their
    scores (C × n_y).
    """
    ids = segment_ids(problem, stride)
    scores = np.zeros((int(ids.max()) + 1, J.shape[1]))
    np.add.at(scores, ids, J * r[:, None])
    scores = scores[np.any(scores != 0.0, axis=1)]
    used = scores.shape[0]
    meat = scores.T @ scores * used / max(1, used - 1)
    return A @ meat @ A, used, scores
