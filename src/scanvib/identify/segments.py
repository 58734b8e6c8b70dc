"""The segment simulator of the identification fit (:mod:`scanvib.identify.fit`).

It integrates the open-loop plant of Eqs. (1)-(3) (dead-zone law, flat
plate) over segments of a log, each from its own initial state, under the
logged input held over each sample, and reads it the way the sampled kernel
(:func:`scanvib.sim.rig_loop.hybrid_kernel`) reads its sensors: at t_k, under the
input of the previous sample. The right-hand side is built from the scalar
functions of :mod:`scanvib.model.plant`.

Unlike the simulator's fixed-step RK4, every step stops at the instant g
crosses ±d and continues on the other branch of the dead zone
(:func:`step`). With fixed steps across the kink the result jumps by up to
~1 % of the signal as a crossing moves from one RK4 stage to the next, so a
least-squares cost over thousands of crossings is rough at the 1e-4 scale
of d and trust-region steps fail. With the switch located, the solution is
smooth in the parameters and a 1 ms step already agrees with a 0.125 ms one
to 1e-6 m/s² over 5 s (and with the simulator at 10 µs to 1e-7).

:func:`prepare` cuts a log into the shooting segments of
:mod:`scanvib.identify.fit` and guesses their initial states;
:func:`simulate_segments` runs :func:`shoot` over them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from scanvib.identify.base import Calibration, lowpass
from scanvib.identify.logs import Log
from scanvib.identify.spring import clipped_mask, lobes
from scanvib.model.loop import LOOP_DTYPE
from scanvib.model.plant import drive_acceleration, relative_acceleration, spring_acceleration
from scanvib.sim.borrowing import borrow
from scanvib.sim.runge_kutta import RK4, rk_step

__all__ = [
    "HORIZON",
    "MAX_SEGMENT",
    "NAMES",
    "N_Y",
    "Branch",
    "Prepared",
    "SegmentOutputs",
    "branch_rates",
    "noise_sigma",
    "pack_plant",
    "prepare",
    "regime_of",
    "shoot",
    "simulate_segments",
    "step",
]

#: Plant ratios, the fields of :func:`pack_plant` (names of the configuration's keys).
NAMES = ("bt_mt", "ct_mt", "ks_ms", "cs_ms", "d")
#: Spacing of the segment starts at peaks, s (at least two mode periods).
HORIZON = 0.3
#: Longest segment, s (at least three mode periods).
MAX_SEGMENT = 1.0
#: The state of a segment step, (ẋ_t, x̃_s, x̃̇_s).
N_Y = 3
#: Work rows of :func:`step`: the RK4 stages (RK4.b.size + 1) and a trial state.
_WORK_ROWS = RK4.b.size + 2


def pack_plant(values: dict[str, float]) -> np.void:
    """A loop parameter record (:func:`scanvib.model.loop.pack`) carrying only the plant ratios.

    Examples
    --------
    >>> p = pack_plant({"bt_mt": 0.55, "ct_mt": 0.55, "ks_ms": 2518.0, "cs_ms": 1.88, "d": 0.9})
    >>> float(p["ks_ms"]), float(p["beta"])
    (2518.0, 0.0)
    """
    p = np.zeros((), LOOP_DTYPE)[()]
    for name in NAMES:
        p[name] = values[name]
    return p


class Branch(NamedTuple):
    """The held input and the dead-zone branch a segment step follows.

    Attributes
    ----------
    u : float
        Input held over the step, input units.
    p : numpy.void
        Plant ratios (:func:`pack_plant`).
    regime : int
        1: g > d (f = g - d); -1: g < -d (f = g + d); 0: stuck (f = 0).
    """

    u: float
    p: Any
    regime: int


@njit(cache=True, inline="always")
def branch_rates(vel: float, xs: float, vs: float, br: Branch) -> tuple[float, float]:
    """(ẍ_t, x̃̈_s) of Eqs. (1)-(3) on one branch of the dead zone.

    This is :func:`scanvib.model.plant.deadzone` with the branch given rather than
    picked by g, so that a branch can be followed up to its boundary.
    """
    p = br.p
    acc = drive_acceleration(vel, br.u, p.bt_mt, p.ct_mt)  # Eq. (1)
    f = 0.0
    if br.regime != 0:
        f = spring_acceleration(xs, vs, p.ks_ms, p.cs_ms) - br.regime * p.d  # Eq. (3), sliding
    return acc, relative_acceleration(f, acc)  # Eq. (2)


@njit(cache=True, inline="always")
def _branch_rhs(y: np.ndarray, br: Branch, dy: np.ndarray) -> None:
    """d/dt of (ẋ_t, x̃_s, x̃̇_s) on the branch, for :func:`scanvib.sim.runge_kutta.rk_step`."""
    acc, rel = branch_rates(y[0], y[1], y[2], br)
    dy[0] = acc
    dy[1] = y[2]
    dy[2] = rel


@njit(cache=True, inline="always")
def regime_of(g: float, d: float) -> int:
    """The dead-zone branch of g."""
    return 1 if g > d else (-1 if g < -d else 0)


@njit(cache=True, inline="always")
def _hermite(th: float, g0: float, m0: float, g1: float, m1: float) -> float:
    """Cubic Hermite interpolant on [0, 1] with values g0, g1 and slopes m0, m1."""
    t2 = th * th
    t3 = t2 * th
    return (
        (2.0 * t3 - 3.0 * t2 + 1.0) * g0
        + (t3 - 2.0 * t2 + th) * m0
        + (3.0 * t2 - 2.0 * t3) * g1
        + (t3 - t2) * m1
    )


@njit(cache=True, inline="always")
def _outside(g: float, r: int, d: float, tol: float) -> float:
    """How far g is outside the interval where branch r holds (≤ 0: inside)."""
    if r == 1:
        return d - g - tol
    if r == -1:
        return g + d - tol
    return abs(g) - d - tol


@njit(cache=True)
def step(y_: np.ndarray, r: int, u: float, dt: float, p: Any, work_: np.ndarray) -> int:
    """Advance y = (ẋ_t, x̃_s, x̃̇_s) by dt on branch r, in place, stopping at each switch.

    g over a step is the cubic Hermite interpolant of its values and slopes
    at both ends (current branch). The step leaves the branch at the first
    point where that cubic does: the end, or an interior extremum (a graze
    that returns within the step). The crossing before it is found by
    bisection; the step is redone up to it and continued on the new branch
    (at most eight switches per step). ``work``: scratch of shape (6, 3).
    Returns the branch at the end.
    """
    y, work = borrow(y_), borrow(work_)
    ks, cs, d = p.ks_ms, p.cs_ms, p.d
    rk, trial = work[: _WORK_ROWS - 1], work[_WORK_ROWS - 1]
    left = dt
    for _ in range(8):
        for i in range(N_Y):
            trial[i] = y[i]
        rk_step(_branch_rhs, trial, Branch(u, p, r), left, RK4, rk, math.inf, N_Y)
        x, w, x1, w1 = y[1], y[2], trial[1], trial[2]
        g0, g1 = -ks * x - cs * w, -ks * x1 - cs * w1
        _, s0 = branch_rates(y[0], x, w, Branch(u, p, r))
        _, s1 = branch_rates(trial[0], x1, w1, Branch(u, p, r))
        m0, m1 = (-ks * w - cs * s0) * left, (-ks * w1 - cs * s1) * left
        tol = 1e-12 * (abs(d) + abs(g0) + 1.0)
        bad = 1.0 if _outside(g1, r, d, tol) > 0.0 else 2.0
        # interior extrema: roots of the derivative of the cubic, a quadratic A θ² + B θ + C
        qa = 6.0 * g0 + 3.0 * m0 - 6.0 * g1 + 3.0 * m1
        qb = -6.0 * g0 - 4.0 * m0 + 6.0 * g1 - 2.0 * m1
        qc = m0
        roots = (-1.0, -1.0)
        if abs(qa) > 1e-300:
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                sq = math.sqrt(disc)
                roots = ((-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa))
        elif abs(qb) > 1e-300:
            roots = (-qc / qb, -1.0)
        for th in roots:
            if 0.0 < th < bad and _outside(_hermite(th, g0, m0, g1, m1), r, d, tol) > 0.0:
                bad = th
        if bad > 1.0:
            for i in range(N_Y):
                y[i] = trial[i]
            return r
        pb = _hermite(bad, g0, m0, g1, m1)
        b = (d if pb > d else -d) if r == 0 else (d if r == 1 else -d)
        lo, hi = 0.0, bad
        for _ in range(40):
            th = 0.5 * (lo + hi)
            if _outside(_hermite(th, g0, m0, g1, m1), r, d, 0.0) > 0.0:
                hi = th
            else:
                lo = th
        rk_step(_branch_rhs, y, Branch(u, p, r), hi * left, RK4, rk, math.inf, N_Y)
        left -= hi * left
        r = 0 if r != 0 else (1 if b > 0.0 else -1)
        if left <= 1e-15 * dt:
            break
    return r


class SegmentOutputs(NamedTuple):
    """What :func:`shoot` writes (n samples, n_segments segments).

    Attributes
    ----------
    head, drive, vel : numpy.ndarray
        Per sample k, the head's own acceleration f (m/s²), the drive
        acceleration (m/s²) and speed (m/s) at t_k, under u[k-1].
    state : numpy.ndarray
        (x̃_s, x̃̇_s) at t_k, shape (n, 2), m and m/s.
    final : numpy.ndarray
        (x̃_s, x̃̇_s) at the end of each segment, shape (n_segments, 2).
    """

    head: np.ndarray
    drive: np.ndarray
    vel: np.ndarray
    state: np.ndarray
    final: np.ndarray


@njit(cache=True)
def shoot(
    p: Any, u: np.ndarray, starts: np.ndarray, ends: np.ndarray, y0: np.ndarray, h: float,
    n_sub: int, out: SegmentOutputs,
) -> int:  # fmt: skip
    """Simulate each segment [starts[j], ends[j]) from y0[j] = (ẋ_t, x̃_s, x̃̇_s).

    Parameters
    ----------
    p : numpy.void
        Plant parameters (:func:`pack_plant`).
    u : numpy.ndarray
        Input held over each sample, input units.
    starts, ends : numpy.ndarray
        Sample ranges of the segments (int64).
    y0 : numpy.ndarray
        Initial states, shape (n_segments, 3): m/s, m, m/s.
    h : float
        Sample period, s.
    n_sub : int
        RK4 steps per sample.
    out : SegmentOutputs
        Filled per sample and per segment.

    Returns
    -------
    int
        -1, or the sample at which a state left a generous bound.
    """
    ks, cs, d = p.ks_ms, p.cs_ms, p.d
    head, drive, vel, state, final = out.head, out.drive, out.vel, out.state, out.final
    work = np.empty((_WORK_ROWS, N_Y))
    y = np.empty(N_Y)
    dt = h / n_sub
    for j in range(starts.size):
        y[0], y[1], y[2] = y0[j, 0], y0[j, 1], y0[j, 2]
        r = regime_of(-ks * y[1] - cs * y[2], d)
        for k in range(starts[j], ends[j]):
            a, rel = branch_rates(y[0], y[1], y[2], Branch(u[k - 1] if k > 0 else 0.0, p, r))
            drive[k] = a
            head[k] = a + rel
            vel[k] = y[0]
            state[k, 0] = y[1]
            state[k, 1] = y[2]
            for _ in range(n_sub):
                r = step(y, r, u[k], dt, p, work)
            if not (abs(y[1]) < 1e3 and abs(y[2]) < 1e6):
                return k
        final[j, 0] = y[1]
        final[j, 1] = y[2]
    return -1


@dataclass
class Prepared:
    """One log cut into shooting segments."""

    log: Log
    u: np.ndarray
    measured: np.ndarray
    mask: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    guess: np.ndarray

    @property
    def segment_of(self) -> np.ndarray:
        """Segment index of every sample."""
        return np.searchsorted(self.starts, np.arange(self.log.n), side="right") - 1


def simulate_segments(
    prep: Prepared, values: dict[str, float], states: np.ndarray, n_sub: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run :func:`shoot` over the segments of ``prep`` from ``states`` (x̃_s m, x̃̇_s m/s).

    Returns f, ẍ_t, ẋ_t and (x̃_s, x̃̇_s) per sample and the end state of each
    segment; a run that blew up gives f = 1e3 everywhere.
    """
    starts, ends, n = prep.starts, prep.ends, prep.log.n
    out = SegmentOutputs(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, 2)),
                         np.zeros((starts.size, 2)))  # fmt: skip
    y0 = np.column_stack([prep.log.drive_vel[starts], states])
    fail = shoot(pack_plant(values), prep.u, starts, ends, np.ascontiguousarray(y0),
                 prep.log.period, n_sub, out)  # fmt: skip
    if fail >= 0:
        out.head[:] = 1e3
    return out.head, out.drive, out.vel, out.state, out.final


def prepare(log: Log, cal: Calibration, delay: int, f_mode: float, values: dict[str, float],
            n_sub: int) -> Prepared:  # fmt: skip
    """Cut a log into segments and guess their initial states at ``values`` (module docstring)."""
    u = log.u if delay == 0 else np.concatenate([np.full(delay, log.u[0]), log.u[:-delay]])
    u = np.ascontiguousarray(u)
    f = cal.head(log)
    clip = clipped_mask(log.head_acc) | clipped_mask(log.drive_acc)
    intervals, thr = lobes(f, log.rate, f_mode, clip)
    smooth = lowpass(f, 3.0 * f_mode, log.rate)
    spacing = max(HORIZON, 2.0 / f_mode) * log.rate
    w = 2.0 * math.pi * f_mode
    half = max(2, round(0.15 * log.rate / f_mode))
    ks, cs, d = values["ks_ms"], values["cs_ms"], values["d"]
    starts, guess, last = [0], [(0.0, 0.0)], -math.inf
    for i, j in intervals:
        k = i + int(np.argmax(np.abs(smooth[i:j])))
        if abs(smooth[k]) < 3.0 * thr or k - last < spacing or k < 1:
            continue
        lo, hi = max(i, k - half), min(j, k + half + 1)
        tau = (np.arange(lo, hi) - k) * log.period
        coef, *_ = np.linalg.lstsq(np.column_stack([np.cos(w * tau), np.sin(w * tau)]),
                                   f[lo:hi], rcond=None)  # fmt: skip
        fk, dfk = float(coef[0]), float(coef[1] * w)
        acc = values["bt_mt"] * u[k - 1] - values["ct_mt"] * log.drive_vel[k]
        xd = -(dfk + cs * (fk - acc)) / ks
        starts.append(k)
        guess.append((-(fk + d * math.copysign(1.0, fk) + cs * xd) / ks, xd))
        last = k
    st = np.array(starts, dtype=np.int64)
    prep = Prepared(log, u, cal.head(log) - cal.drive(log), ~clip, st,
                    np.append(st[1:], log.n).astype(np.int64), np.array(guess))  # fmt: skip
    # Split long segments; guess the new starts by simulating on.
    longest = max(MAX_SEGMENT, 3.0 / f_mode) * log.rate
    *_, state, _ = simulate_segments(prep, values, prep.guess, n_sub)
    new_starts, new_guess = [], []
    for a, b, g in zip(prep.starts, prep.ends, prep.guess, strict=True):
        pieces = max(1, math.ceil((b - a) / longest))
        for m in range(pieces):
            k = int(a + round(m * (b - a) / pieces))
            new_starts.append(k)
            new_guess.append(g if m == 0 else state[k])
    prep.starts = np.array(new_starts, dtype=np.int64)
    prep.ends = np.append(prep.starts[1:], log.n).astype(np.int64)
    prep.guess = np.array(new_guess, dtype=float)
    return prep


def noise_sigma(log: Log, cal: Calibration, still: np.ndarray, f_mode: float) -> float:
    """Noise of the relative acceleration, m/s²: its spread at standstill, else above 3·f_mode."""
    rel = cal.head(log) - cal.drive(log)
    if still.sum() >= 200:
        return float(np.std(rel[still]))
    high = rel - lowpass(rel, 3.0 * f_mode, log.rate)
    return 1.4826 * float(np.median(np.abs(high - np.median(high))))
