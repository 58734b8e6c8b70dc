"""The segment simulator of the identification fit (:mod:`scanvib.identify.fit`).

It integrates the open-loop plant of Eqs. (1)-(3) (dead-zone law, flat
plate) over segments of a log, each from its own initial state, under the
logged input held over each sample, and reads it the way the sampled kernel
(:func:`scanvib.sim.hybrid.hybrid_kernel`) reads its sensors: at t_k, under the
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

import numpy as np
from numba import njit

from scanvib.identify.base import Calibration, lowpass
from scanvib.identify.logs import Log
from scanvib.identify.spring import clipped_mask, lobes
from scanvib.model.loop import N_PARAMS, P_BT, P_CS, P_CT, P_D, P_KS
from scanvib.model.plant import drive_acceleration, relative_acceleration, spring_acceleration

#: Plant ratios, in the order of :func:`pack_plant`.
NAMES = ("bt_mt", "ct_mt", "ks_ms", "cs_ms", "d")
#: Spacing of the segment starts at peaks, s (at least two mode periods).
HORIZON = 0.3
#: Longest segment, s (at least three mode periods).
MAX_SEGMENT = 1.0


def pack_plant(values: dict[str, float]) -> np.ndarray:
    """Parameter vector of :func:`scanvib.model.loop.pack` carrying only the plant ratios."""
    p = np.zeros(N_PARAMS)
    for index, name in zip((P_BT, P_CT, P_KS, P_CS, P_D), NAMES, strict=True):
        p[index] = values[name]
    return p


@njit(cache=True, inline="always")
def rates(
    vel: float, xs: float, vs: float, u: float, bt: float, ct: float, ks: float, cs: float,
    d: float, regime: int,
) -> tuple[float, float]:  # fmt: skip
    """(ẍ_t, x̃̈_s) of Eqs. (1)-(3) on one branch of the dead zone.

    ``regime`` 1: g > d (f = g - d); -1: g < -d (f = g + d); 0: stuck (f = 0).
    This is :func:`scanvib.model.plant.deadzone` with the branch given rather than
    picked by g, so that a branch can be followed up to its boundary.
    """
    acc = drive_acceleration(vel, u, bt, ct)  # Eq. (1)
    f = 0.0
    if regime != 0:
        f = spring_acceleration(xs, vs, ks, cs) - regime * d  # Eq. (3), sliding
    return acc, relative_acceleration(f, acc)  # Eq. (2)


@njit(cache=True, inline="always")
def _rk4(
    v: float, x: float, w: float, u: float, dt: float, bt: float, ct: float, ks: float,
    cs: float, d: float, r: int,
) -> tuple[float, float, float]:  # fmt: skip
    """One classical RK4 step of (ẋ_t, x̃_s, x̃̇_s) on branch r."""
    a1, r1 = rates(v, x, w, u, bt, ct, ks, cs, d, r)
    w2 = w + 0.5 * dt * r1
    a2, r2 = rates(v + 0.5 * dt * a1, x + 0.5 * dt * w, w2, u, bt, ct, ks, cs, d, r)
    w3 = w + 0.5 * dt * r2
    a3, r3 = rates(v + 0.5 * dt * a2, x + 0.5 * dt * w2, w3, u, bt, ct, ks, cs, d, r)
    w4 = w + dt * r3
    a4, r4 = rates(v + dt * a3, x + dt * w3, w4, u, bt, ct, ks, cs, d, r)
    return (v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
            x + dt / 6.0 * (w + 2.0 * w2 + 2.0 * w3 + w4),
            w + dt / 6.0 * (r1 + 2.0 * r2 + 2.0 * r3 + r4))  # fmt: skip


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
def step(
    v: float, x: float, w: float, r: int, u: float, dt: float, bt: float, ct: float,
    ks: float, cs: float, d: float,
) -> tuple[float, float, float, int]:  # fmt: skip
    """Advance dt on branch r, stopping at each switch of the dead zone.

    g over a step is the cubic Hermite interpolant of its values and slopes
    at both ends (current branch). The step leaves the branch at the first
    point where that cubic does: the end, or an interior extremum (a graze
    that returns within the step). The crossing before it is found by
    bisection; the step is redone up to it and continued on the new branch
    (at most eight switches per step).
    """
    left = dt
    for _ in range(8):
        v1, x1, w1 = _rk4(v, x, w, u, left, bt, ct, ks, cs, d, r)
        g0, g1 = -ks * x - cs * w, -ks * x1 - cs * w1
        _, s0 = rates(v, x, w, u, bt, ct, ks, cs, d, r)
        _, s1 = rates(v1, x1, w1, u, bt, ct, ks, cs, d, r)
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
            return v1, x1, w1, r
        pb = _hermite(bad, g0, m0, g1, m1)
        b = (d if pb > d else -d) if r == 0 else (d if r == 1 else -d)
        lo, hi = 0.0, bad
        for _ in range(40):
            th = 0.5 * (lo + hi)
            if _outside(_hermite(th, g0, m0, g1, m1), r, d, 0.0) > 0.0:
                hi = th
            else:
                lo = th
        v, x, w = _rk4(v, x, w, u, hi * left, bt, ct, ks, cs, d, r)
        left -= hi * left
        r = 0 if r != 0 else (1 if b > 0.0 else -1)
        if left <= 1e-15 * dt:
            break
    return v, x, w, r


@njit(cache=True)
def shoot(
    p: np.ndarray, u: np.ndarray, starts: np.ndarray, ends: np.ndarray, y0: np.ndarray,
    h: float, n_sub: int, head: np.ndarray, drive: np.ndarray, vel: np.ndarray,
    state: np.ndarray, final: np.ndarray,
) -> int:  # fmt: skip
    """Simulate each segment [starts[j], ends[j]) from y0[j] = (ẋ_t, x̃_s, x̃̇_s).

    Parameters
    ----------
    p : numpy.ndarray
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
    head, drive, vel : numpy.ndarray
        Out: per sample k, the head's own acceleration f (m/s²), the drive
        acceleration (m/s²) and speed (m/s) at t_k, under u[k-1].
    state : numpy.ndarray
        Out: (x̃_s, x̃̇_s) at t_k, shape (n, 2).
    final : numpy.ndarray
        Out: (x̃_s, x̃̇_s) at the end of each segment, shape (n_segments, 2).

    Returns
    -------
    int
        -1, or the sample at which a state left a generous bound.
    """
    bt, ct, ks, cs, d = p[P_BT], p[P_CT], p[P_KS], p[P_CS], p[P_D]
    dt = h / n_sub
    for j in range(starts.size):
        v, x, w = y0[j, 0], y0[j, 1], y0[j, 2]
        r = regime_of(-ks * x - cs * w, d)
        for k in range(starts[j], ends[j]):
            a, rel = rates(v, x, w, u[k - 1] if k > 0 else 0.0, bt, ct, ks, cs, d, r)
            drive[k] = a
            head[k] = a + rel
            vel[k] = v
            state[k, 0] = x
            state[k, 1] = w
            for _ in range(n_sub):
                v, x, w, r = step(v, x, w, r, u[k], dt, bt, ct, ks, cs, d)
            if not (abs(x) < 1e3 and abs(w) < 1e6):
                return k
        final[j, 0] = x
        final[j, 1] = w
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
    head, drive, vel, state = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, 2))
    final = np.zeros((starts.size, 2))
    y0 = np.column_stack([prep.log.drive_vel[starts], states])
    fail = shoot(pack_plant(values), prep.u, starts, ends, np.ascontiguousarray(y0),
                 prep.log.period, n_sub, head, drive, vel, state, final)  # fmt: skip
    if fail >= 0:
        head[:] = 1e3
    return head, drive, vel, state, final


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
