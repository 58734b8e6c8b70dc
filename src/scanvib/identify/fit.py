"""Stage 4 of :mod:`scanvib.identify.pipeline`: refine all five plant ratios by simulation.

The dead zone makes the head's motion hinge on where it came to rest in the
band after each excitation, so a simulation of a whole log from rest is a
very rugged function of the parameters: a 0.5 % change of k_s/m_s changes
which cycles stick, and the runs drift apart after a few seconds. The fit
therefore uses *multiple shooting*. The log is cut into segments that start
at a strong peak of the head acceleration (every :data:`HORIZON` s or two
mode periods) and last at most :data:`MAX_SEGMENT` s. Each segment is
simulated (:func:`scanvib.identify.segments.shoot`, from the drive speed the
encoder measured) from its own initial relative state (x̃_s, x̃̇_s), a free
parameter of the fit. At a peak the first guess comes from the data: a
local sine fit gives f and ḟ, and Eqs. (2)-(3) give
x̃̇_s = -(ḟ + (c_s/m_s)x̃̈_s)/(k_s/m_s) and x̃_s = -(f + d·sign f + (c_s/m_s)x̃̇_s)/(k_s/m_s);
inside long segments it comes from simulating on from there.

The residual, over every unsaturated sample, is

    (rel_meas - (γ·f_sim - ẍ_t,sim + o)) / σ_rel   and   (ẋ_meas - ẋ_sim) / σ_vel

(the speed on every :data:`VEL_STRIDE`-th sample). rel_meas is the relative
acceleration with the offsets removed and the drive accelerometer
scale-corrected (stage 1); f_sim = ẍ_t + x̃̈_s is the head's own
acceleration, γ = 1 + s_head the head accelerometer's gain and o a residual
offset per log; σ is each channel's noise (the relative acceleration's
spread at standstill; the stage-1 residual of the encoder).

The states enter by *variable projection* (:class:`Problem`): for every
outer parameter vector, θ = (b_t/m_t, c_t/m_t, k_s/m_s, c_s/m_s, d), γ and
o, the states of all segments are fitted first (Levenberg-Marquardt per
segment, all segments in one simulation; between rounds each segment also
tries the end state of its fitted predecessor, which repairs starts guessed
in the wrong basin). ``scipy.optimize.least_squares`` (trust region,
bounds) then works on the outer parameters only, with the Kaufman Jacobian
(forward differences for θ, exact for γ and o, each column with its
projection on the row's segment states removed).

The covariance of θ is built on that Jacobian (so it accounts for the
unknown states). The residual is far from white: the encoder's quantization
and the sensors' filtering correlate it over many samples, and the model's
own small errors at the dead zone's switches repeat with every cycle. A
plain s²(JᵀJ)⁻¹, even with the effective-sample correction of
:func:`scanvib.identify.base.effective_n`, then understates the spread of b_t/m_t
and c_t/m_t several times (on 60 seeded synthetic rigs its 95 % intervals
held the truth in 30 % and 20 % of the draws). The covariance is therefore the
cluster-robust sandwich with one cluster per shooting segment
(:func:`scanvib.identify.covariance.cluster_covariance`), floored by the plain
one. The intervals that :func:`scanvib.identify.pipeline.identify` reports add a
model-error term on top.

The head gain γ has no independent early estimate; its half-width is
t_ν(0.975)·se, ν the Satterthwaite degrees of freedom of its cluster-robust
variance (few segments, the largest swings, carry it: median ν = 6 on 60
seeded rigs, where 1.96·se held the truth in 51 of 60 draws), with the
error of the stage-1 drive scale ŝ_d added in quadrature through
∂γ̂/∂ŝ_d (:func:`scanvib.identify.covariance.drive_scale_sensitivity`; a small term). The head offset
does not enter γ: the fitted offset o absorbs it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from scanvib.identify.base import (
    Z95,
    Calibration,
    Estimate,
    effective_n,
    gram_solve,
    satterthwaite_dof,
)
from scanvib.identify.covariance import cluster_covariance, drive_scale_sensitivity
from scanvib.identify.logs import Log
from scanvib.identify.segments import NAMES, Prepared, noise_sigma, prepare, simulate_segments

__all__ = [
    "D_GRID",
    "N_GLOBAL",
    "N_THETA",
    "VEL_STRIDE",
    "FitResult",
    "Problem",
    "refine",
    "starting_points",
]

N_THETA = len(NAMES)
#: θ, then the head gain γ.
N_GLOBAL = N_THETA + 1
#: Start values of d (× the 99.9th percentile of |rel_acc|) when stage 3 has none.
D_GRID = (0.0, 0.05, 0.1, 0.2, 0.35)
#: Every n-th sample enters the speed residual.
VEL_STRIDE = 4


class Problem:
    """Shooting residual with the segment states projected out (variable projection).

    The outer parameters y are θ (:data:`NAMES`), γ and one offset per log,
    scaled to O(1) by :attr:`scale`. For each y the states of every segment
    are fitted first (:meth:`fit_states`: a Levenberg-Marquardt step per
    segment, all segments in one simulation since they do not interact),
    so the outer residual is that of the best states. Its Jacobian is the
    Kaufman one: the outer columns with their projection on each segment's
    two state columns removed. States are held as (k₀·x̃_s, √k₀·x̃̇_s), m/s².
    """

    def __init__(self, preps: list[Prepared], sigma_rel: float, sigma_vel: float, ks0: float,
                 n_sub: int) -> None:  # fmt: skip
        self.preps, self.sigma_rel, self.sigma_vel = preps, sigma_rel, sigma_vel
        self.ks0, self.n_sub, self.evaluations = ks0, n_sub, 0
        self.units = np.array([ks0, math.sqrt(ks0)])
        self.states = [p.guess * self.units for p in preps]
        self.n_y = N_GLOBAL + len(preps)
        self.scale = np.ones(self.n_y)
        self.rows = []
        for p in preps:
            rel = np.flatnonzero(p.mask)
            seg = p.segment_of[rel]
            bounds = np.flatnonzero(np.diff(np.concatenate([[-1], seg])))  # first row per segment
            self.rows.append((rel, rel[::VEL_STRIDE], seg, bounds))
        self.best = math.inf
        self._last: tuple[np.ndarray, list, list] | None = None

    def unpack(self, y: np.ndarray) -> tuple[dict[str, float], float, np.ndarray]:
        z = y * self.scale
        return {n: float(z[i]) for i, n in enumerate(NAMES)}, float(z[N_THETA]), z[N_GLOBAL:]

    def pack(self, values: dict[str, float], gain: float, offsets: Any) -> np.ndarray:
        return np.array([values[n] for n in NAMES] + [gain, *offsets]) / self.scale

    def simulate(self, values: dict[str, float], states: list[np.ndarray]) -> list[tuple]:
        self.evaluations += len(self.preps)
        out = []
        for p, s in zip(self.preps, states, strict=True):
            head, drive, vel, _, final = simulate_segments(p, values, s / self.units, self.n_sub)
            out.append((head, drive, vel, final * self.units))
        return out

    def parts(self, y: np.ndarray, sims: list[tuple]) -> list[tuple[np.ndarray, np.ndarray]]:
        """(relative-acceleration residual, speed residual) per log, noise-weighted."""
        _, gain, offsets = self.unpack(y)
        out = []
        for (head, drive, vel, _), prep, o, (rel, vrows, _, _) in zip(
            sims, self.preps, offsets, self.rows, strict=True
        ):
            model = gain * head[rel] - drive[rel] + o
            out.append(((prep.measured[rel] - model) / self.sigma_rel,
                        (prep.log.drive_vel[vrows] - vel[vrows]) / self.sigma_vel))  # fmt: skip
        return out

    def _state_jac(self, y: np.ndarray, states: list, base: list) -> list[np.ndarray]:
        """d(rel residual)/d(state) per log: rows × 2 (each row's own segment)."""
        values = self.unpack(y)[0]
        cols = [np.zeros((r[0].size, 2)) for r in self.rows]
        for which in (0, 1):
            steps = [1e-6 * np.maximum(1.0, np.abs(s[:, which])) for s in states]
            moved = []
            for s, st in zip(states, steps, strict=True):
                m = s.copy()
                m[:, which] += st
                moved.append(m)
            new = self.parts(y, self.simulate(values, moved))
            for n, (r_new, r_old, st, rows) in enumerate(zip(new, base, steps, self.rows,
                                                            strict=True)):  # fmt: skip
                cols[n][:, which] = (r_new[0] - r_old[0]) / st[rows[2]]
        return cols

    def _lm(self, y: np.ndarray, states: list, base: list, iterations: int) -> tuple[list, list]:
        """Levenberg-Marquardt on every segment's two states at once."""
        lam = [np.full(s.shape[0], 1e-3) for s in states]
        for _ in range(iterations):
            J = self._state_jac(y, states, base)
            trial = []
            for s, Jn, (r, _), lm, (_, _, _, b) in zip(states, J, base, lam, self.rows,
                                                       strict=True):  # fmt: skip
                a11 = np.add.reduceat(Jn[:, 0] ** 2, b)
                a12 = np.add.reduceat(Jn[:, 0] * Jn[:, 1], b)
                a22 = np.add.reduceat(Jn[:, 1] ** 2, b)
                g1, g2 = np.add.reduceat(Jn[:, 0] * r, b), np.add.reduceat(Jn[:, 1] * r, b)
                d11, d22 = a11 * (1 + lm) + 1e-12, a22 * (1 + lm) + 1e-12
                det = d11 * d22 - a12 * a12
                step = np.column_stack([-(d22 * g1 - a12 * g2) / det, -(d11 * g2 - a12 * g1) / det])
                trial.append(s + step)
            states, base, gained = self._accept(y, states, base, trial, lam)
            if gained <= 1e-6 * sum(float(r @ r) for r, _ in base):
                break
        return states, base

    def _accept(self, y: np.ndarray, states: list, base: list, trial: list,
                lam: list | None = None) -> tuple[list, list, float]:  # fmt: skip
        """Keep, per segment, whichever of ``states`` and ``trial`` fits better."""
        new = self.parts(y, self.simulate(self.unpack(y)[0], trial))
        gained, states = 0.0, [s.copy() for s in states]
        for n, (old_r, new_r, (_, _, _, b)) in enumerate(zip(base, new, self.rows, strict=True)):
            c_old = np.add.reduceat(old_r[0] ** 2, b)
            c_new = np.add.reduceat(new_r[0] ** 2, b)
            ok = c_new < c_old
            states[n][ok] = trial[n][ok]
            if lam is not None:
                lam[n] = np.where(ok, lam[n] / 3.0, lam[n] * 4.0)
            gained += float(np.sum((c_old - c_new)[ok]))
        return states, self.parts(y, self.simulate(self.unpack(y)[0], states)), gained

    def fit_states(self, y: np.ndarray, states: list, iterations: int = 6,
                   sweeps: int = 3) -> tuple[list, list]:  # fmt: skip
        """Best segment states at y, from ``states``; returns (states, residual parts).

        Between rounds of :meth:`_lm`, each segment also tries to start where
        the fitted previous segment ends (continuity), which repairs segments
        whose own start was guessed in the wrong basin.
        """
        values = self.unpack(y)[0]
        states = [s.copy() for s in states]
        base = self.parts(y, self.simulate(values, states))
        for sweep in range(sweeps):
            states, base = self._lm(y, states, base, iterations)
            if sweep == sweeps - 1:
                break
            finals = [sim[3] for sim in self.simulate(values, states)]
            trial = []
            for s, f in zip(states, finals, strict=True):
                t = s.copy()
                t[1:] = f[:-1]
                trial.append(t)
            states, base, gained = self._accept(y, states, base, trial)
            if gained <= 1e-6 * sum(float(r @ r) for r, _ in base):
                break
        return states, base

    def residual(self, y: np.ndarray) -> np.ndarray:
        states, parts = self.fit_states(y, self.states)
        r = np.concatenate([np.concatenate(p) for p in parts])
        cost = float(r @ r)
        if cost < self.best:  # warm start the next fits from the best states seen
            self.best, self.states = cost, states
        self._last = (y.copy(), states, parts)
        return r

    def jac(self, y: np.ndarray, rel_step: float = 1e-6) -> np.ndarray:
        """Kaufman variable-projection Jacobian of :meth:`residual` (dense).

        ``rel_step`` is the forward-difference step of θ relative to its scale.
        """
        if self._last is None or not np.array_equal(self._last[0], y):
            self.residual(y)
        assert self._last is not None
        _, states, base = self._last
        values = self.unpack(y)[0]
        sims = self.simulate(values, states)
        r0 = np.concatenate([np.concatenate(p) for p in base])
        cols = []
        for i in range(N_THETA):
            yi = y.copy()
            step = rel_step * max(1.0, abs(y[i]))
            yi[i] += step
            new = self.parts(yi, self.simulate(self.unpack(yi)[0], states))
            cols.append((np.concatenate([np.concatenate(p) for p in new]) - r0) / step)
        J = np.zeros((r0.size, self.n_y))
        J[:, :N_THETA] = np.column_stack(cols)
        Js = self._state_jac(y, states, base)
        start = 0
        for n, ((head, *_), (rel, vrows, _, b)) in enumerate(zip(sims, self.rows, strict=True)):
            m = rel.size
            J[start : start + m, N_THETA] = -head[rel] * self.scale[N_THETA] / self.sigma_rel
            J[start : start + m, N_GLOBAL + n] = -self.scale[N_GLOBAL + n] / self.sigma_rel
            block, S = J[start : start + m], Js[n]
            # Remove from every outer column its least-squares fit by the row's segment states.
            gram = (np.add.reduceat(S[:, 0] ** 2, b), np.add.reduceat(S[:, 0] * S[:, 1], b),
                    np.add.reduceat(S[:, 1] ** 2, b))  # fmt: skip
            seg = np.repeat(np.arange(b.size), np.diff(np.append(b, m)))
            for c in range(self.n_y):
                g1 = np.add.reduceat(S[:, 0] * block[:, c], b)
                g2 = np.add.reduceat(S[:, 1] * block[:, c], b)
                c1, c2 = gram_solve(*gram, g1, g2)
                block[:, c] -= S[:, 0] * c1[seg] + S[:, 1] * c2[seg]
            start += m + vrows.size
        return J


@dataclass(frozen=True)
class FitResult:
    """Result of the refinement.

    Attributes
    ----------
    theta : dict
        Estimate per ratio (:data:`NAMES`), 95 % intervals.
    gain : Estimate
        Head accelerometer gain γ = 1 + s_head.
    offsets : list of float
        Residual offset of the relative acceleration per log, m/s².
    rms, r2, nrmse : float
        RMS of the relative-acceleration residual (m/s²), coefficient of
        determination, RMS residual over the RMS of the signal.
    sigma_rel : float
        Noise of the relative acceleration used as its weight, m/s².
    evaluations, iterations : int
        Simulations of one log, and trust-region iterations.
    segments : int
        Shooting segments over all logs.
    model, measured, masks : list of numpy.ndarray
        Fitted and measured relative acceleration and the samples used, per log.
    start : dict
        Starting point.
    message : str
        The optimiser's termination message.
    clusters : int
        Shooting segments that carried residual rows (the clusters of the
        robust covariance).
    gain_fit_half_width : float
        The fit's own 95 % half-width of γ: t_ν(0.975) times its standard
        error, ν = ``gain_dof``; ``gain`` adds the error that the stage-1
        drive scale passes on to it.
    gain_dof : float
        Satterthwaite degrees of freedom ν of γ's cluster-robust variance
        (:func:`scanvib.identify.base.satterthwaite_dof`).
    drive_scale_sensitivity : tuple of float
        ∂γ̂/∂ŝ_d per log (:func:`drive_scale_sensitivity`).
    """

    theta: dict[str, Estimate]
    gain: Estimate
    offsets: list[float]
    rms: float
    r2: float
    nrmse: float
    sigma_rel: float
    evaluations: int
    iterations: int
    segments: int
    model: list[np.ndarray]
    measured: list[np.ndarray]
    masks: list[np.ndarray]
    start: dict[str, float]
    message: str
    clusters: int = 0
    gain_fit_half_width: float = math.nan
    gain_dof: float = math.inf
    drive_scale_sensitivity: tuple[float, ...] = ()


def refine(
    logs: list[Log], cals: list[Calibration], stills: list[np.ndarray], start: dict[str, float],
    f_mode: float, delay: int = 0, sigma_vel: float = 1e-5, max_wh: float = 0.1,
    max_nfev: int = 40, on_evaluation: Callable[[], None] | None = None,
) -> FitResult:  # fmt: skip
    """Fit θ, γ, the offsets and the segment states to the logs (module docstring).

    Parameters
    ----------
    logs, cals, stills : list
        The logs, their calibrations and standstill masks (stage 1).
    start : dict
        Starting ratios: ``bt_mt``, ``ct_mt``, ``ks_ms`` and, if stage 3 had
        them, ``cs_ms`` and ``d`` (else d starts from the best of a grid).
    f_mode : float
        Head mode frequency for the segmentation, Hz.
    delay : int
        Input delay found in stage 1, samples.
    sigma_vel : float
        Noise of the encoder speed, m/s (stage-1 residual).
    max_wh : float
        Largest ω·dt of an RK4 step (ω = √(k_s/m_s)); sets the sub-steps.
    max_nfev : int
        Largest number of residual evaluations of ``least_squares``.
    on_evaluation : callable, optional
        Called after each evaluation of the residual: one per starting point
        (:func:`starting_points`), then one per ``least_squares`` evaluation
        (a progress bar counts them).
    """
    ks0 = start["ks_ms"]
    n_sub = max(1, math.ceil(math.sqrt(ks0) * max(log.period for log in logs) / max_wh))
    noise = [
        noise_sigma(log, cal, s, f_mode) for log, cal, s in zip(logs, cals, stills, strict=True)
    ]
    sigma_rel = math.sqrt(float(np.mean(np.square(noise))))
    vmax = max(float(np.max(np.abs(log.drive_vel))) for log in logs)
    sigma_rel, sigma_vel = max(sigma_rel, 1e-6), max(sigma_vel, 1e-7 * vmax, 1e-12)
    peak = max(float(np.percentile(np.abs(c.head(g) - c.drive(g)), 99.9))
               for g, c in zip(logs, cals, strict=True))  # fmt: skip
    tick = on_evaluation or (lambda: None)
    best = None
    for values in starting_points(start, peak):
        preps = [prepare(log, cal, delay, f_mode, values, n_sub)
                 for log, cal in zip(logs, cals, strict=True)]  # fmt: skip
        problem = Problem(preps, sigma_rel, sigma_vel, ks0, n_sub)
        y0 = problem.pack(values, 1.0, np.zeros(len(logs)))
        r = problem.residual(y0)
        tick()
        if best is None or r @ r < best[0]:
            best = (float(r @ r), values, problem)
    assert best is not None
    _, v0, problem = best
    problem.scale = np.array([v0["bt_mt"], max(v0["ct_mt"], 0.05), v0["ks_ms"],
                              max(v0["cs_ms"], 0.2), max(v0["d"], 0.05 * peak, 1e-3), 1.0]
                             + [0.1] * len(logs))  # fmt: skip
    problem._last = None
    y0 = problem.pack(v0, 1.0, np.zeros(len(logs)))
    lower = np.full(problem.n_y, -np.inf)
    upper = np.full(problem.n_y, np.inf)
    lower[:N_GLOBAL] = [1e-9, 0.0, 1e-9, 0.0, 0.0, 0.5]
    upper[N_THETA] = 2.0
    y0 = np.clip(y0, lower, upper)

    def residual(y: np.ndarray) -> np.ndarray:
        r = problem.residual(y)
        tick()
        return r

    fit = least_squares(residual, y0, jac=problem.jac, bounds=(lower, upper),
                        x_scale=1.0, max_nfev=max_nfev)  # fmt: skip
    return _result(problem, fit, v0, cals)


def starting_points(start: dict[str, float], peak: float) -> list[dict[str, float]]:
    """The starting ratios :func:`refine` evaluates before fitting from the best one.

    ``start`` itself when it has ``d`` (stage 3 measured it), else ``start`` with
    each d of :data:`D_GRID` × ``peak`` (the 99.9th percentile of |rel_acc|, m/s²)
    and, if missing, c_s/m_s = 0.1·√(k_s/m_s).

    Examples
    --------
    >>> from scanvib.identify.fit import D_GRID, starting_points
    >>> start = {"bt_mt": 0.55, "ct_mt": 0.55, "ks_ms": 2500.0, "cs_ms": 1.9}
    >>> len(starting_points(start, peak=2.0)) == len(D_GRID)
    True
    >>> starting_points({**start, "d": 0.9}, peak=2.0) == [{**start, "d": 0.9}]
    True
    """
    if "d" in start:
        return [start]
    ks0 = start["ks_ms"]
    return [{"cs_ms": 0.1 * math.sqrt(ks0), **start, "d": share * peak} for share in D_GRID]


def _result(problem: Problem, fit: Any, start: dict[str, float],
            cals: list[Calibration]) -> FitResult:  # fmt: skip
    values, gain, offsets = problem.unpack(fit.x)
    r = problem.residual(fit.x)
    J = problem.jac(fit.x)
    rel = np.concatenate([p[0] for p in problem._last[2]])  # type: ignore[index]
    n_states = 2 * sum(p.starts.size for p in problem.preps)
    s2 = float(r @ r) / max(1.0, r.size - problem.n_y - n_states)
    A = np.linalg.pinv(J.T @ J)
    cov_iid = A * s2 * rel.size / effective_n(rel)
    cov_rob, clusters, scores = cluster_covariance(problem, J, r, A, VEL_STRIDE)
    # The larger of the two per parameter: the robust one is the honest one, the other a floor
    # for when there are too few segments for it.
    var = np.maximum(np.diag(cov_iid), np.diag(cov_rob))
    se = np.sqrt(np.maximum(var, 0.0)) * problem.scale
    # γ's variance rests on a few segments (the large swings): Student's t at its
    # Satterthwaite degrees of freedom instead of the normal quantile.
    dof = satterthwaite_dof(scores @ A[:, N_THETA])
    gain_fit_hw = float(stats.t.ppf(0.975, dof)) * float(se[N_THETA])
    # γ̂ also carries the error of the stage-1 drive scale ŝ_d it was fitted against.
    moves = drive_scale_sensitivity(problem, J, A, cals)[N_THETA]
    scale_se = np.array([c.drive_scale_se for c in cals])
    gain_hw = math.hypot(gain_fit_hw, Z95 * float(np.linalg.norm(moves * scale_se)))
    method = "multiple-shooting simulation of rel_acc fitted to the measured (least_squares)"
    theta = {n: Estimate(values[n], Z95 * float(se[i]), method) for i, n in enumerate(NAMES)}
    model, measured, masks = [], [], []
    sims = problem.simulate(values, problem._last[1])  # type: ignore[index]
    for (head, drive, *_), prep, o in zip(sims, problem.preps, offsets, strict=True):
        model.append(gain * head - drive + o)
        measured.append(prep.measured)
        masks.append(prep.mask)
    res = np.concatenate([(m - s)[k] for m, s, k in zip(measured, model, masks, strict=True)])
    meas = np.concatenate([m[k] for m, k in zip(measured, masks, strict=True)])
    rms = float(np.sqrt(np.mean(res**2)))
    centred = meas - meas.mean()
    return FitResult(
        theta=theta, gain=Estimate(gain, gain_hw, "fitted; t at its Satterthwaite dof, with "
                                   "the drive scale's error"),
        offsets=[float(o) for o in offsets], rms=rms,
        r2=1.0 - float(res @ res) / float(centred @ centred),
        nrmse=rms / float(np.sqrt(np.mean(meas**2))), sigma_rel=problem.sigma_rel,
        evaluations=problem.evaluations, iterations=int(fit.nfev),
        segments=sum(p.starts.size for p in problem.preps), model=model, measured=measured,
        masks=masks, start=start, message=str(fit.message),
        clusters=clusters, gain_fit_half_width=gain_fit_hw, gain_dof=dof,
        drive_scale_sensitivity=tuple(float(m) for m in moves),
    )  # fmt: skip
