"""Closed-loop simulation: a compiled fixed-step RK4 kernel and a reference path.

``solver = "rk4"`` (default) integrates :func:`scanvib.model.loop.rhs` with the
classical fourth-order Runge-Kutta method (:func:`scanvib.sim.runge_kutta.rk_step`
with :data:`~scanvib.sim.runge_kutta.RK4`) in a numba kernel. The default step
``simulation.dt`` = 0.1 ms keeps the error in x̃_s of the paper's 3 s run far
below 1e-4 of its peak; ``tests/sim/test_simulate.py`` measures it against the
reference path.

``solver = "reference"`` integrates the same right-hand side with SciPy's
``solve_ivp`` (DOP853, ``reference_rtol``); it is slow but independent of the
fixed step, and serves as a cross-check.

The kernels take records: the loop parameters (:func:`scanvib.model.loop.pack`)
and the run's stepping (:data:`RUN_DTYPE`, :func:`run_record`).

Failed runs
-----------
A run whose outcome is already known is refused or failed before it starts
(:func:`scanvib.sim.preflight.preflight`: an unstable loop, a runaway passive
input, an RK4 step too large for the loop's poles, a sample rate below the
rule); every other growth is caught by the divergence bound during the run.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import njit

from scanvib.config.params import Config
from scanvib.errors import SimulationError, diverged
from scanvib.model.loop import (
    N_OUT,
    N_STATES,
    initial_state,
    is_saved,
    n_saved,
    output_row,
    pack_table,
    rhs,
    saved_rows,
)
from scanvib.sim.borrowing import borrow
from scanvib.sim.budget import check_run
from scanvib.sim.preflight import preflight
from scanvib.sim.results import SimulationResult
from scanvib.sim.runge_kutta import RK4, rk_step, scratch

__all__ = [
    "RUN_DTYPE",
    "SimulationResult",
    "loop_rates",
    "output_times",
    "rk4_kernel",
    "run_record",
    "run_table",
    "simulate",
    "uses_rk4_kernel",
]

#: The stepping of one run: step (s), number of steps, output stride, divergence
#: bound on |state| and the start of the scan window of the metrics (s).
#: Largest step of the reference solver (DOP853), s.
REFERENCE_MAX_STEP = 1e-2

RUN_DTYPE = np.dtype(
    [
        ("dt", "f8"),
        ("n_steps", "i8"),
        ("save_every", "i8"),
        ("bound", "f8"),
        ("window_start", "f8"),
    ],
    align=True,
)


def run_table(configs: Sequence[Config]) -> np.ndarray:
    """The stepping of configurations (their ``[simulation]`` sections), shape (N,) of
    :data:`RUN_DTYPE`.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> coarse = PRESETS["paper"].with_values("simulation", dt=2e-4)
    >>> run_table([PRESETS["paper"], coarse])["n_steps"]
    array([30000, 15000])
    """
    table = np.zeros(len(configs), RUN_DTYPE)
    table["dt"] = [c.simulation.dt for c in configs]
    table["n_steps"] = [c.simulation.n_steps for c in configs]
    table["save_every"] = [c.simulation.save_every for c in configs]
    table["bound"] = [c.simulation.divergence_bound for c in configs]
    table["window_start"] = [c.simulation.window_start for c in configs]
    return table


def run_record(config: Config) -> np.void:
    """The stepping of one configuration: row 0 of :func:`run_table`.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> run = run_record(PRESETS["paper"])
    >>> float(run["dt"]), int(run["n_steps"]), int(run["save_every"])
    (0.0001, 30000, 1)
    """
    return run_table([config])[0]


@njit(cache=True)
def _integrate(
    y_: np.ndarray, p: Any, run: Any, work_: np.ndarray, out_: np.ndarray
) -> tuple[int, int]:
    """The loop of :func:`rk4_kernel` on borrowed arguments; returns (rows, fail)."""
    y, work, out = borrow(y_), borrow(work_), borrow(out_)
    n_steps, save_every, dt, bound = run.n_steps, run.save_every, run.dt, run.bound
    output_row(0.0, y, p, out[0])
    j = 1
    for i in range(n_steps):
        if not rk_step(rhs, y, p, dt, RK4, work, bound, N_STATES):
            return j, i + 1
        if is_saved(i + 1, n_steps, save_every):
            output_row((i + 1) * dt, y, p, out[j])
            j += 1
    return j, -1


@njit(cache=True)
def rk4_kernel(y0: np.ndarray, p: Any, run: Any) -> tuple[np.ndarray, int]:
    """Fixed-step RK4 integration of the closed loop.

    Parameters
    ----------
    y0 : numpy.ndarray
        Initial state, length ``N_STATES``.
    p : numpy.void
        Loop parameters (:func:`scanvib.model.loop.pack`).
    run : numpy.void
        Step, number of steps, output stride and divergence bound (:func:`run_record`).

    Returns
    -------
    out : numpy.ndarray
        Output rows (:func:`scanvib.model.loop.is_saved`), shape (n_saved, N_OUT).
    fail : int
        -1 on success, else the step index at which the state left the bound.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.model.loop import pack
    >>> config = PRESETS["paper"].with_values("simulation", duration=1.5, window_start=1.0)
    >>> p = pack(config)
    >>> out, fail = rk4_kernel(initial_state(p), p, run_record(config))
    >>> out.shape, fail
    ((15001, 12), -1)
    """
    out = np.empty((n_saved(run.n_steps, run.save_every), N_OUT))
    y = y0.copy()
    work = scratch(RK4, N_STATES)
    j, fail = _integrate(y, p, run, work, out)
    return out[:j], fail


@njit(cache=True)
def loop_rates(y: np.ndarray, params: np.ndarray) -> np.ndarray:
    """dy/dt of the closed loop at state ``y``, as a new array (for SciPy's solvers).

    ``params`` is a one-record table (:func:`scanvib.model.loop.pack_table`):
    called from Python, an array is passed much faster than a record.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.model.loop import ATD, pack_table
    >>> float(loop_rates(np.zeros(N_STATES), pack_table([PRESETS["paper"]]))[ATD])
    6.050000000000001
    """
    dy = np.empty(N_STATES)
    rhs(y, params[0], dy)
    return dy


@njit(cache=True)
def _outputs(t: np.ndarray, ys: np.ndarray, params: np.ndarray) -> np.ndarray:
    out = np.empty((t.size, N_OUT))
    p = params[0]
    for i in range(t.size):
        output_row(t[i], ys[:, i], p, out[i])
    return out


def _diverged(t: float) -> SimulationError:
    """The divergence error; its ``time`` attribute is ``t`` (s), for batch callers."""
    return diverged(t)


def _run_reference(config: Config, params: np.ndarray, t_out: np.ndarray) -> np.ndarray:
    """Integrate with SciPy DOP853 and evaluate the outputs at ``t_out``."""
    from scipy.integrate import solve_ivp  # lazy: importing it costs ~0.7 s of start-up

    sim = config.simulation
    bound = sim.divergence_bound

    def escape(_t: float, y: np.ndarray) -> float:
        return bound - float(np.max(np.abs(y)))

    escape.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(
        lambda _t, y: loop_rates(y, params),
        (0.0, float(t_out[-1])),
        initial_state(params[0]),
        method="DOP853",
        t_eval=t_out,
        rtol=sim.reference_rtol,
        atol=sim.reference_rtol * 1e-3,
        # DOP853's error estimate lets its steps grow to ~0.1 s on the slow reference
        # transient and under-resolve it (1.7e-5 of the peak at rtol 1e-10); the cap
        # keeps the error at the rtol (tests/model/test_independent.py)
        max_step=REFERENCE_MAX_STEP,
        events=escape,
    )
    if sol.status == 1 or not np.all(np.isfinite(sol.y)):
        t_fail = sol.t_events[0][0] if sol.t_events and sol.t_events[0].size else sol.t[-1]
        raise _diverged(float(t_fail))
    if sol.status != 0:
        raise SimulationError(f"reference solver failed: {sol.message}")
    return _outputs(sol.t, np.ascontiguousarray(sol.y), params)


def output_times(config: Config) -> np.ndarray:
    """The sample times of a run: every ``save_every``-th step, plus the last (s).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> config = PRESETS["paper"].with_values("simulation", save_every=7)
    >>> output_times(config)[-3:]
    array([2.9988, 2.9995, 3.    ])
    """
    sim = config.simulation
    return saved_rows(sim.n_steps, sim.save_every) * sim.dt


def uses_rk4_kernel(config: Config) -> bool:
    """Whether :func:`simulate` runs ``config`` through :func:`rk4_kernel`.

    :func:`scanvib.sim.batch.simulate_many` runs these configurations in its
    continuous batch kernel (:mod:`scanvib.sim.ode_batch`), the sampled ones
    in the rig-loop batch kernel (:mod:`scanvib.sim.rig_batch`) and every other
    one through :func:`simulate`, so a new simulation path must be excluded
    here to keep batch results equal to single runs.
    """
    return config.controller.sample_rate <= 0 and config.simulation.solver == "rk4"


def simulate(config: Config, *, check_loop: bool = True) -> SimulationResult:
    """Simulate the closed loop described by ``config``.

    With ``controller.sample_rate > 0`` the controller is sampled and the run
    goes through :func:`scanvib.sim.hybrid.simulate_sampled` (sensors, actuator
    limits, surface, raster and faults apply there); otherwise Eq. (17) is
    integrated as an ODE together with the plant.

    Before anything is allocated the run's cost is checked
    (:func:`scanvib.sim.budget.check_run`) and so is its outcome
    (:func:`scanvib.sim.preflight.preflight`).

    Parameters
    ----------
    config : Config
        Plant, controller, reference and simulation parameters.
    check_loop : bool
        Apply the failed-run rules of :func:`~scanvib.sim.preflight.preflight` (default).
        Only a study
        of instability itself (e.g. measuring the growth rate of an unstable
        design) turns them off; the cost check and the divergence bound stay.

    Returns
    -------
    SimulationResult
        One row per output sample (see :data:`scanvib.model.loop.COLUMNS`).

    Raises
    ------
    ParameterError
        If the run is too large for this machine, or a setting cannot work
        (:class:`~scanvib.errors.RunRefusedError`: a step or a sample rate
        the design cannot use).
    SimulationError
        If the run fails (:class:`~scanvib.errors.RunFailedError`: an
        unstable loop, at t = 0) or diverges; the message names the time.

    Examples
    --------
    The paper's run, shortened, one row per millisecond:

    >>> from scanvib.config.params import PRESETS
    >>> config = PRESETS["paper"].with_values("simulation", duration=1.5, window_start=1.0)
    >>> result = simulate(config.with_values("simulation", save_every=10))
    >>> result.data.shape
    (1501, 12)
    >>> bool(abs(result["drive_vel"][-1] - 0.05) < 1e-3)  # at V_d = 0.05 m/s
    True
    """
    check_run(config)
    if check_loop and (failure := preflight(config)) is not None:
        raise failure
    if config.controller.sample_rate > 0:
        from scanvib.sim.hybrid import (
            simulate_sampled,  # lazy: only sampled runs need the hybrid kernel
        )

        # preflight() has applied every rule of run_design already (one design, one rule).
        return simulate_sampled(config, check_loop=False)
    params = pack_table([config])
    if not uses_rk4_kernel(config):
        data = _run_reference(config, params, output_times(config))
    else:
        p = params[0]
        data, fail = rk4_kernel(initial_state(p), p, run_record(config))
        if fail >= 0:
            raise _diverged(fail * config.simulation.dt)
    return SimulationResult(config=config, data=data)
