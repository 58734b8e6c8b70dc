"""Closed-loop simulation: a compiled fixed-step RK4 kernel and a reference path.

``solver = "rk4"`` (default) integrates :func:`scanvib.model.loop.rhs` with the
classical fourth-order Runge-Kutta method in a numba kernel. The default step
(0.5 ms) keeps the error in x̃_s of the paper's 3 s run far below 1e-4 of its
peak; ``tests/test_simulate.py`` measures it against the reference path.

``solver = "reference"`` integrates the same right-hand side with SciPy's
``solve_ivp`` (DOP853, ``reference_rtol``); it is slow but independent of the
fixed step, and serves as a cross-check.

Failed runs
-----------
A run whose outcome is already known is refused or failed before it starts
(:func:`scanvib.sim.preflight.preflight`: an unstable loop, a runaway passive
input, an RK4 step too large for the loop's poles, a sample rate below the
rule); every other growth is caught by the divergence bound during the run.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.core import cgutils
from numba.extending import intrinsic

from scanvib.config.params import Config
from scanvib.errors import SimulationError, diverged
from scanvib.model.loop import (
    N_OUT,
    N_STATES,
    initial_state,
    output_row,
    pack,
    rhs,
)
from scanvib.sim.budget import check_run
from scanvib.sim.preflight import preflight
from scanvib.sim.results import SimulationResult


@intrinsic
def borrow(typingctx, arr):  # type: ignore[no-untyped-def]
    """A view of ``arr`` that numba does not reference-count (compiled code only).

    Every array passed to a numba function, or sliced, costs an atomic
    increment and decrement of its owner's reference count. In the inner RK4
    loop that is dozens of atomic operations per step, which made the kernel
    several times slower than plain C, and in a parallel batch the threads
    would contend for the same counter. A borrowed view has no owner (its
    ``meminfo`` is NULL), so those operations become no-ops.

    It is only safe while the owner stays alive, so borrow the *arguments* of
    a function, whose owners the caller holds for the whole call; never
    return or store a borrowed view.
    """

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        src = context.make_array(arr)(context, builder, value=args[0])
        dst = context.make_array(arr)(context, builder)
        dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
        dst.parent = cgutils.get_null_value(dst.parent.type)
        dst.nitems = src.nitems
        dst.itemsize = src.itemsize
        dst.data = src.data
        dst.shape = src.shape
        dst.strides = src.strides
        return dst._getvalue()

    return arr(arr), codegen


@njit(cache=True, inline="always")  # hot: inlined at numba-IR level
def rk4_step(
    y: np.ndarray,
    p: np.ndarray,
    dt: float,
    k1: np.ndarray,
    k2: np.ndarray,
    k3: np.ndarray,
    k4: np.ndarray,
    tmp: np.ndarray,
    bound: float,
) -> bool:
    """Advance ``y`` in place by one classical RK4 step of the closed loop.

    This is the one copy of the stepping used by :func:`rk4_kernel` and by the
    batch kernels of :mod:`scanvib.sim.batch`, so both produce the same bits.

    Parameters
    ----------
    y : numpy.ndarray
        State, length ``N_STATES``; overwritten with the state at t + dt.
    p : numpy.ndarray
        Packed parameter vector (:func:`scanvib.model.loop.pack`).
    dt : float
        Step, in s.
    k1, k2, k3, k4, tmp : numpy.ndarray
        Scratch vectors of length ``N_STATES``.
    bound : float
        Divergence bound on |state|.

    Returns
    -------
    bool
        ``False`` if a state left the bound or became NaN (``y`` is then
        partly updated and must not be used).
    """
    rhs(y, p, k1)
    for m in range(N_STATES):
        tmp[m] = y[m] + 0.5 * dt * k1[m]
    rhs(tmp, p, k2)
    for m in range(N_STATES):
        tmp[m] = y[m] + 0.5 * dt * k2[m]
    rhs(tmp, p, k3)
    for m in range(N_STATES):
        tmp[m] = y[m] + dt * k3[m]
    rhs(tmp, p, k4)
    for m in range(N_STATES):
        y[m] += dt / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m])
        if not abs(y[m]) <= bound:  # also catches NaN
            return False
    return True


@njit(cache=True)
def n_saved(n_steps: int, save_every: int) -> int:
    """Number of output samples: t = 0, every ``save_every``-th step, and the last."""
    n = n_steps // save_every + 1
    if n_steps % save_every != 0:
        n += 1
    return n


@njit(cache=True, inline="always")  # hot: inlined at numba-IR level
def is_saved(i: int, n_steps: int, save_every: int) -> bool:
    """Whether the state after step ``i`` (0-based) is an output sample."""
    return (i + 1) % save_every == 0 or i + 1 == n_steps


@njit(cache=True)
def _integrate(
    y_: np.ndarray,
    p_: np.ndarray,
    dt: float,
    n_steps: int,
    save_every: int,
    bound: float,
    work_: np.ndarray,
    out_: np.ndarray,
) -> tuple[int, int]:
    """The loop of :func:`rk4_kernel` on borrowed arguments; returns (rows, fail)."""
    y, p, work, out = borrow(y_), borrow(p_), borrow(work_), borrow(out_)
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    output_row(0.0, y, p, out[0])
    j = 1
    for i in range(n_steps):
        if not rk4_step(y, p, dt, k1, k2, k3, k4, tmp, bound):
            return j, i + 1
        if is_saved(i, n_steps, save_every):
            output_row((i + 1) * dt, y, p, out[j])
            j += 1
    return j, -1


@njit(cache=True)
def rk4_kernel(
    y0: np.ndarray, p: np.ndarray, dt: float, n_steps: int, save_every: int, bound: float
) -> tuple[np.ndarray, int]:
    """Fixed-step RK4 integration of the closed loop.

    Parameters
    ----------
    y0 : numpy.ndarray
        Initial state, length ``N_STATES``.
    p : numpy.ndarray
        Packed parameter vector (:func:`scanvib.model.loop.pack`).
    dt : float
        Step, in s.
    n_steps : int
        Number of steps.
    save_every : int
        Keep every n-th step (the first and last sample are always kept).
    bound : float
        Divergence bound on |state|.

    Returns
    -------
    out : numpy.ndarray
        Output rows, shape (n_saved, N_OUT).
    fail : int
        -1 on success, else the step index at which the state left the bound.
    """
    out = np.empty((n_saved(n_steps, save_every), N_OUT))
    y = y0.copy()
    work = np.empty((5, N_STATES))
    j, fail = _integrate(y, p, dt, n_steps, save_every, bound, work, out)
    return out[:j], fail


@njit(cache=True)
def _rhs_array(y: np.ndarray, p: np.ndarray) -> np.ndarray:
    dy = np.empty(N_STATES)
    rhs(y, p, dy)
    return dy


@njit(cache=True)
def _outputs(t: np.ndarray, ys: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = np.empty((t.size, N_OUT))
    for i in range(t.size):
        output_row(t[i], ys[:, i], p, out[i])
    return out


def _diverged(t: float) -> SimulationError:
    """The divergence error; its ``time`` attribute is ``t`` (s), for batch callers."""
    return diverged(t)


def _run_reference(config: Config, p: np.ndarray, t_out: np.ndarray) -> np.ndarray:
    """Integrate with SciPy DOP853 and evaluate the outputs at ``t_out``."""
    from scipy.integrate import solve_ivp  # lazy: importing it costs ~0.7 s of start-up

    sim = config.simulation
    bound = sim.divergence_bound

    def escape(_t: float, y: np.ndarray) -> float:
        return bound - float(np.max(np.abs(y)))

    escape.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(
        lambda _t, y: _rhs_array(y, p),
        (0.0, float(t_out[-1])),
        initial_state(p),
        method="DOP853",
        t_eval=t_out,
        rtol=sim.reference_rtol,
        atol=sim.reference_rtol * 1e-3,
        events=escape,
    )
    if sol.status == 1 or not np.all(np.isfinite(sol.y)):
        t_fail = sol.t_events[0][0] if sol.t_events and sol.t_events[0].size else sol.t[-1]
        raise _diverged(float(t_fail))
    if sol.status != 0:
        raise SimulationError(f"reference solver failed: {sol.message}")
    return _outputs(sol.t, np.ascontiguousarray(sol.y), p)


def output_times(config: Config) -> np.ndarray:
    """The sample times of a run: every ``save_every``-th step, plus the last."""
    sim = config.simulation
    steps = np.arange(0, sim.n_steps + 1, sim.save_every)
    if steps[-1] != sim.n_steps:
        steps = np.append(steps, sim.n_steps)
    return steps * sim.dt


def uses_rk4_kernel(config: Config) -> bool:
    """Whether :func:`simulate` runs ``config`` through :func:`rk4_kernel`.

    :func:`scanvib.sim.batch.simulate_many` runs exactly these configurations in
    its compiled batch kernel and hands every other one to :func:`simulate`,
    so a new simulation path must be excluded here to keep batch results
    equal to single runs.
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
    sim = config.simulation
    p = pack(config)
    if not uses_rk4_kernel(config):
        data = _run_reference(config, p, output_times(config))
    else:
        data, fail = rk4_kernel(
            initial_state(p), p, sim.dt, sim.n_steps, sim.save_every, sim.divergence_bound
        )
        if fail >= 0:
            raise _diverged(fail * sim.dt)
    return SimulationResult(config=config, data=data)
