"""Periodic-orbit search on the simulator: settle a seeded orbit and read its cycle.

The search integrates the simulator's own loop from a chosen state, not from
rest: the continuous loop with :func:`scanvib.model.loop.rhs` and the RK4 step
of :mod:`scanvib.sim.runge_kutta` at ``simulation.dt``; a sampled controller
with the rig loop's plant (:func:`scanvib.sim.rig_loop.plant_rates`, RK4
sub-steps of at most ``simulation.dt``) and the design's compiled step
(:func:`scanvib.discrete.controller.controller_step`) on ideal readings, as the
rig kernel does them (measurements at t_k under the input held over the
previous interval, optional one-sample delay), on a flat plate. From a seed
with a settled reference (v_td = V_d) the loop is autonomous; from rest
(:func:`scanvib.model.loop.initial_state`) it is the simulator's own run.

The seed (:func:`seed_state`) is the steady scan of the linear loop plus a
deviation: the describing function's orbit at phase 0 when there is one, else
a strip stretched to twice the dead band (g = 2d). From it the orbit is
integrated in chunks of :data:`CHUNK` s, at most ``max_duration`` s. The
Poincaré section is g = −(k_s/m_s)x̃_s − (c_s/m_s)x̃̇_s crossing upwards
through zero (hysteresis ±d/2): between two crossings lies one cycle, with its
period and the half peak-to-peak of e = ẋ_t − v_td and of x̃_s. The search
stops when :data:`SETTLED_CYCLES` cycles in a row change period and amplitude
by less than :data:`TOLERANCE` (relative), when the loop comes to rest (over a
chunk, x̃_s moves by less than 0.1% of the dead band and e by less than the
amplitude floor: no cycle), or when the state diverges.

Cost: one RK4 step per ``simulation.dt`` of orbit time, about 0.05-0.1 s of
computing per 10 s of orbit at dt = 0.1 ms (measured on the paper's design, both
loops), after the kernels' one-off compilation (10-30 s, then cached).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from scanvib.config.params import Config
from scanvib.discrete.controller import ControllerState, controller_step, new_state
from scanvib.discrete.sampled import (
    CATD,
    CQ1,
    CQ2,
    CU,
    CVTD,
    DesignRecord,
    design_discrete,
    substeps,
)
from scanvib.model.linear import closed_loop_model
from scanvib.model.loop import ATD, N_STATES, Q1, Q2, UC, V_T, VS, VTD, XS, pack, rhs
from scanvib.rig.surface import SurfaceTable
from scanvib.sim.limit_cycle import AMP_FLOOR
from scanvib.sim.rig_loop import N_PLANT, PlantInput, plant_rates
from scanvib.sim.runge_kutta import RK4, rk_step, scratch

__all__ = [
    "CHUNK",
    "SETTLED_CYCLES",
    "TOLERANCE",
    "OrbitResult",
    "continuous_chunk",
    "sampled_chunk",
    "search_orbit",
    "seed_state",
]

#: Orbit time integrated between two looks at the cycles, s.
CHUNK = 4.0
#: Cycles in a row that must agree to call the orbit settled.
SETTLED_CYCLES = 3
#: Largest relative change of period and amplitude between settled cycles.
TOLERANCE = 1e-3

_FLAT = SurfaceTable(0.0, 1.0, np.zeros(2), np.zeros(2))


class OrbitResult(NamedTuple):
    """What the search found (:func:`search_orbit`).

    Attributes
    ----------
    sustained : bool
        A cycle that settled (or kept its amplitude to the end of the budget)
        with an amplitude of e of at least ``floor`` (and above 0).
    settled : bool
        The last :data:`SETTLED_CYCLES` cycles agree to :data:`TOLERANCE`.
    frequency_hz, amplitude, rel_pos_amplitude : float
        Of the last cycle: 1/period (Hz), half peak-to-peak of ẋ_t − v_td (m/s)
        and of x̃_s (m); NaN unless sustained.
    cycles : int
        Cycles counted.
    duration : float
        Orbit time integrated, s.
    diverged : bool
        The state left 10⁶ (the loop is unstable): no cycle.
    """

    sustained: bool
    settled: bool
    frequency_hz: float
    amplitude: float
    rel_pos_amplitude: float
    cycles: int
    duration: float
    diverged: bool = False


@njit(cache=True)
def continuous_chunk(y: np.ndarray, p: Any, dt: float, trace: np.ndarray) -> bool:
    """Advance the continuous loop ``y`` (in place) by ``len(trace)`` RK4 steps of ``dt``.

    Row i of ``trace`` gets (e = ẋ_t − v_td, g, x̃_s) after step i + 1. Returns
    False if the state diverged (left 10⁶).
    """
    work = scratch(RK4, N_STATES)
    for i in range(trace.shape[0]):
        if not rk_step(rhs, y, p, dt, RK4, work, 1e6, N_STATES):
            return False
        trace[i, 0] = y[V_T] - y[VTD]
        trace[i, 1] = -p.ks_ms * y[XS] - p.cs_ms * y[VS]
        trace[i, 2] = y[XS]
    return True


@njit(cache=True)
def sampled_chunk(
    y: np.ndarray, state: ControllerState, design: DesignRecord, p: Any, surface: SurfaceTable,
    hold: np.ndarray, n_sub: int, delay: bool, command: float, trace: np.ndarray,
) -> bool:  # fmt: skip
    """Advance the plant ``y`` and controller ``state`` by ``len(trace) // n_sub`` samples.

    ``hold`` = [u applied, u of the last sample] is updated; row i of ``trace``
    gets (e, g, x̃_s) after sub-step i + 1 (e against the controller's v_td).
    """
    rk = scratch(RK4, N_PLANT)
    m = np.zeros(4)
    dt = design.h / n_sub
    for k in range(trace.shape[0] // n_sub):
        dy = rk[0]
        rel = plant_rates(y, PlantInput(hold[0], p, surface), dy)
        m[0], m[1], m[2], m[3] = y[V_T], dy[V_T], dy[V_T] + rel, command
        v_td = state.c[CVTD]
        u_k = controller_step(design, state, m, hold[1])
        hold[0] = hold[1] if delay else u_k
        hold[1] = u_k
        for s in range(n_sub):
            rk_step(plant_rates, y, PlantInput(hold[0], p, surface), dt, RK4, rk, math.inf,
                    N_PLANT)  # fmt: skip
            r = k * n_sub + s
            trace[r, 0] = y[V_T] - v_td
            trace[r, 1] = -p.ks_ms * y[XS] - p.cs_ms * y[VS]
            trace[r, 2] = y[XS]
        for i in range(N_PLANT):
            if not abs(y[i]) <= 1e6:
                return False
    return True


def seed_state(config: Config, deviation: np.ndarray | None = None) -> np.ndarray:
    """The steady scan of the linear loop plus ``deviation``, as a loop state (9,).

    ``deviation`` is over the states of :func:`scanvib.model.linear.closed_loop_model`
    ([ẋ_t, x̃_s, x̃̇_s, q₁, q₂, u_c], passive: the first three); default: the strip
    stretched to g = 2d (x̃_s = −2d/(k_s/m_s)).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> y = seed_state(PRESETS["paper"], np.zeros(6))
    >>> round(float(y[1]), 6), float(y[7])  # ẋ_t = V_d − 1.7e-4 m/s (no integral action)
    (0.049829, 0.05)
    """
    m = closed_loop_model(config)
    speed = config.reference.speed
    r = np.zeros(len(m.inputs))
    r[m.inputs.index("ref_vel")] = speed
    x = np.linalg.solve(m.A, -m.B @ r) if m.A.shape[0] else np.zeros(0)
    y = np.zeros(N_STATES)
    y[VTD], y[ATD] = speed, 0.0
    if config.controller.kind == "passive":
        y[UC] = config.passive_input
        y[V_T] = config.plant.bt_mt * config.passive_input / config.plant.ct_mt
    if deviation is None:
        deviation = np.zeros(len(m.states))
        deviation[m.states.index("rel_pos")] = -2.0 * config.plant.d / config.plant.ks_ms
    names = {"drive_vel": V_T, "rel_pos": XS, "rel_vel": VS, "estimator_q1": Q1,
             "estimator_q2": Q2, "controller_u": UC}  # fmt: skip
    for i, name in enumerate(m.states):
        y[names[name]] += x[i] + deviation[i]
    return y


def _cycles(trace: np.ndarray, dt: float, band: float) -> tuple[np.ndarray, np.ndarray]:
    """Upward crossings of g through 0 (hysteresis ±band): times (s) and their row indices."""
    g = trace[:, 1]
    side = np.where(g > band, 1, np.where(g < -band, -1, 0))
    nz = np.nonzero(side)[0]
    if nz.size < 2:
        return np.zeros(0), np.zeros(0, dtype=int)
    s = side[nz]
    up = nz[1:][(s[1:] > 0) & (s[:-1] < 0)]  # first row above +band after being below −band
    # time of the zero crossing just before: last row with g <= 0 before ``up``
    rows, times = [], []
    for i in up:
        j = i
        while j > 0 and g[j - 1] > 0.0:
            j -= 1
        if j == 0:
            continue
        g0, g1 = g[j - 1], g[j]
        times.append((j + g0 / (g0 - g1)) * dt)
        rows.append(j)
    return np.asarray(times), np.asarray(rows, dtype=int)


def _stepper(config: Config, y: np.ndarray) -> tuple[Any, float]:
    """A function advancing the orbit by ``n`` steps into a trace, and the step (s)."""
    p = pack(config)
    dt = config.simulation.dt
    if config.controller.sample_rate <= 0:

        def step(trace: np.ndarray) -> bool:
            return bool(continuous_chunk(y, p, dt, trace))

        return step, dt
    design = dataclasses.replace(design_discrete(config), monitor=False)
    record = design.record()
    n_sub = substeps(design.period, dt)
    state = new_state(design)
    c = state.c
    c[CQ1], c[CQ2], c[CU], c[CVTD], c[CATD] = y[Q1], y[Q2], y[UC], y[VTD], y[ATD]
    plant = np.ascontiguousarray(y[:N_PLANT])
    hold = np.array([y[UC], y[UC]])
    delay = bool(config.controller.delay)
    speed = float(config.reference.speed)

    def step_sampled(trace: np.ndarray) -> bool:
        return bool(sampled_chunk(plant, state, record, p, _FLAT, hold, n_sub, delay, speed,
                                  trace))  # fmt: skip

    return step_sampled, design.period / n_sub


def search_orbit(
    config: Config, seed: np.ndarray, *, max_duration: float = 40.0, floor: float | None = None
) -> OrbitResult:
    """Integrate the loop from ``seed`` until its cycle settles or dies (module docstring).

    Parameters
    ----------
    config : Config
        The design (the sampled loop if ``controller.sample_rate`` > 0).
    seed : numpy.ndarray
        Initial loop state (9,), e.g. :func:`seed_state`.
    max_duration : float
        Budget of orbit time, s.
    floor : float, optional
        Least amplitude of e of a sustained cycle, m/s (default: the detector's,
        :data:`scanvib.sim.limit_cycle.AMP_FLOOR` · |V_d|).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> passive = PRESETS["paper"].with_values("controller", kind="passive")
    >>> r = search_orbit(passive, seed_state(passive), max_duration=8.0)
    >>> r.sustained, r.amplitude  # the strip bounces, but the drive never feels it
    (False, nan)
    """
    if floor is None:
        floor = AMP_FLOOR * abs(config.reference.speed)
    y = np.array(seed, dtype=float)
    step, dt = _stepper(config, y)
    n_chunk = max(1, round(CHUNK / dt))
    parts: list[np.ndarray] = []
    band = 0.5 * config.plant.d
    done = 0.0
    times = np.zeros(0)
    rows = np.zeros(0, dtype=int)
    ok = True
    while done < max_duration - 1e-9:
        trace = np.empty((n_chunk, 3))
        ok = step(trace)
        parts.append(trace)
        done += n_chunk * dt
        full = np.concatenate(parts)
        times, rows = _cycles(full, dt, band)
        if not ok:
            break
        if _at_rest(trace, config, floor):  # the orbit died into the dead band
            break
        if rows.size >= SETTLED_CYCLES + 2 and _settled(full, times, rows):
            break
    full = np.concatenate(parts)
    if not ok:
        nan = math.nan
        return OrbitResult(False, False, nan, nan, nan, 0, done, True)
    return _result(full, times, rows, done, floor)


def _at_rest(trace: np.ndarray, config: Config, floor: float) -> bool:
    """Whether the loop stood still over ``trace``: x̃_s moved less than 0.1% of the dead
    band d/(k_s/m_s), and e by less than ``floor`` (or 1e-6 V_d)."""
    band = config.plant.d / config.plant.ks_ms
    e_tol = max(floor, 1e-6 * abs(config.reference.speed))
    return bool(np.ptp(trace[:, 2]) < 1e-3 * band and np.ptp(trace[:, 0]) < e_tol)


def _cycle_table(full: np.ndarray, times: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Per cycle: period (s), half peak-to-peak of e (m/s) and of x̃_s (m)."""
    out = []
    for k in range(1, rows.size):
        seg = full[rows[k - 1] : rows[k]]
        out.append((times[k] - times[k - 1], 0.5 * np.ptp(seg[:, 0]), 0.5 * np.ptp(seg[:, 2])))
    return np.asarray(out).reshape(-1, 3)


def _settled(full: np.ndarray, times: np.ndarray, rows: np.ndarray) -> bool:
    table = _cycle_table(full, times, rows)[-(SETTLED_CYCLES + 1) :]
    scale = np.maximum(np.abs(table[1:, :2]), 1e-300)
    change = np.abs(np.diff(table[:, :2], axis=0)) / scale
    return bool(np.all(change <= TOLERANCE) and np.all(table[:, 1] > 0.0))


def _result(
    full: np.ndarray, times: np.ndarray, rows: np.ndarray, done: float, floor: float
) -> OrbitResult:
    table = _cycle_table(full, times, rows)
    nan = math.nan
    dt = done / full.shape[0]
    # alive: the last section crossing lies within two of the last periods of the end
    alive = table.shape[0] > 0 and (full.shape[0] - rows[-1]) * dt <= 2.0 * table[-1, 0]
    if not alive:
        return OrbitResult(False, False, nan, nan, nan, int(table.shape[0]), done)
    settled = table.shape[0] >= SETTLED_CYCLES + 1 and _settled(full, times, rows)
    period, amp, rel = table[-1]
    kept = settled or (table.shape[0] >= 2 and table[-1, 1] >= 0.8 * table[-2, 1])
    if not (kept and amp >= floor and amp > 0.0):
        return OrbitResult(False, bool(settled), nan, nan, nan, int(table.shape[0]), done)
    return OrbitResult(True, bool(settled), 1.0 / period, float(amp), float(rel),
                       int(table.shape[0]), done)  # fmt: skip
