"""Closed-loop simulation: a compiled fixed-step RK4 kernel and a reference path.

``solver = "rk4"`` (default) integrates :func:`scanvib.loop.rhs` with the
classical fourth-order Runge-Kutta method in a numba kernel. The default step
(0.5 ms) keeps the error in x̃_s of the paper's 3 s run far below 1e-4 of its
peak; ``tests/test_simulate.py`` measures it against the reference path.

``solver = "reference"`` integrates the same right-hand side with SciPy's
``solve_ivp`` (DOP853, ``reference_rtol``); it is slow but independent of the
fixed step, and serves as a cross-check.

Failed runs
-----------
A run is refused or failed *before* it starts when its outcome is already
known (:func:`preflight`), so a runaway design can never be reported as a
success just because it had not yet reached ``simulation.divergence_bound``:

1. **Unstable loop** (exit 3, :class:`RunFailedError`, ``time = 0``). The loop is
   linearised exactly (:func:`loop_jacobian`: the compiled right-hand side
   :func:`scanvib.loop.rhs` evaluated at unit vectors, with the friction law
   replaced by its linear part: f = g for the dead zone and Coulomb laws,
   f = g − f_v ẋ_s for ``viscous_coulomb``; the same matrix as
   :func:`scanvib.analysis.closed_loop_poles` for those). With a feedback
   controller the run fails if a closed-loop pole has Re p ≥ 0. Why this
   implies divergence of the *nonlinear* plant: every friction law differs
   from its linear part by a bounded term, |f − f_lin| ≤ w̄ (w̄ = d for the
   dead zone, max(f_s + f_v v_stick, f_k) for the others), which enters the
   linear loop like a bounded disturbance w. The component z = l·x of the
   state along an unstable mode (left eigenvector l, Re λ = σ ≥ 0) obeys
   ż = λz + (l·b)w + (l·b_r)r, so d|z|/dt ≥ σ|z| − |l·b|w̄ − |l·b_r||r|: once
   |z| passes (|l·b|w̄ + |l·b_r||r|)/σ it grows at least like e^{σt} — at
   large amplitude the dead zone is negligible. Conversely, a stable linear
   loop driven by the bounded w and the bounded reference stays bounded, so
   the rule is exact in both directions up to that threshold
   (``tests/test_failed_runs.py`` checks it on long simulations). Input
   saturation would turn the growth into a limit cycle at ±u_max, which is
   no better a result, so the rule ignores it.
2. **Passive design / open-loop input**: no loop, so the plant alone decides.
   Its linear part is a passive mechanical system (c_t/m_t, c_s/m_s,
   f_v ≥ 0), stable or marginal, except one case: with c_t/m_t = 0 a
   non-zero constant input accelerates the drive forever (ẋ_t = (b_t/m_t)u·t),
   which is a failed run.
3. **Numerical divergence** (exit 2, :class:`RunRefusedError`, the field
   ``simulation.dt``): RK4 maps a linear mode λ to R(λ·dt) = 1 + z + z²/2 +
   z³/6 + z⁴/24 per step, so the run is refused when a stable pole has
   |R(λ·dt)| ≥ 1 (the step would make a stable loop blow up): the loop and
   reference poles for the continuous kernel, the plant's for the RK4
   sub-steps of a sampled run.
4. **Sampled controllers**: the sample-rate rule of
   :func:`scanvib.sampled.check_sample_rate` (exit 2, ``controller.sample_rate``)
   and, for any discrete design, the spectral radius of the sampled loop
   (:func:`scanvib.hybrid.run_design`).

Every other growth is caught by the divergence bound during the run. The
batch kernel screens each run with the same rule in compiled code
(:func:`screen_run`: characteristic polynomial, Routh-Hurwitz, and a Fujiwara
bound on the poles for the RK4 step); a run it cannot decide with a clear
margin is decided by :func:`preflight` exactly as a single run, so batch and
single runs always agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numba.core import cgutils
from numba.extending import intrinsic

from .budget import check_run
from .errors import ParameterError, SimulationError, diverged
from .loop import (
    ATD,
    COLUMNS,
    N_OUT,
    N_STATES,
    P_CT,
    P_FC,
    P_FRICTION,
    P_FV,
    P_LINEAR,
    P_OMEGA,
    P_PASSIVE,
    P_UPASS,
    P_VD,
    P_VSTICK,
    P_XI,
    Q1,
    Q2,
    UC,
    V_T,
    VS,
    VTD,
    XS,
    initial_state,
    output_row,
    pack,
    rhs,
)
from .params import Config
from .plant import VISCOUS_COULOMB


@dataclass(frozen=True)
class SimulationResult:
    """Output of one simulation.

    Attributes
    ----------
    config : Config
        The configuration that produced it.
    data : numpy.ndarray
        Shape (n_samples, 12); columns are :data:`scanvib.loop.COLUMNS`, SI units.
    fault : numpy.ndarray or None
        Sampled controller only: 1 where the sensor-fault fallback was active.
    samples : numpy.ndarray or None
        Sampled controller only: per sample, the raw readings the controller
        got and its output (:data:`scanvib.hybrid.SAMPLE_COLUMNS`).
    """

    config: Config
    data: np.ndarray
    fault: np.ndarray | None = None
    samples: np.ndarray | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        """A column by name, e.g. ``result["rel_acc"]``."""
        return self.data[:, COLUMNS.index(name)]

    @property
    def t(self) -> np.ndarray:
        """Sample times, in s."""
        return self.data[:, 0]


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
    batch kernels of :mod:`scanvib.batch`, so both produce the same bits.

    Parameters
    ----------
    y : numpy.ndarray
        State, length ``N_STATES``; overwritten with the state at t + dt.
    p : numpy.ndarray
        Packed parameter vector (:func:`scanvib.loop.pack`).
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
        Packed parameter vector (:func:`scanvib.loop.pack`).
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

    :func:`scanvib.batch.simulate_many` runs exactly these configurations in
    its compiled batch kernel and hands every other one to :func:`simulate`,
    so a new simulation path must be excluded here to keep batch results
    equal to single runs.
    """
    return config.controller.sample_rate <= 0 and config.simulation.solver == "rk4"


# ---------------------------------------------------------------- failed runs

#: Reason codes of a failed run (``BatchResult.reason``); 0: the run finished.
OK, DIVERGED, UNSTABLE, RUNAWAY, STEP, SAMPLE_RATE, SAMPLED_UNSTABLE = range(7)
#: Short name of each reason code.
REASON_NAMES = ("", "diverged", "unstable", "runaway", "step", "sample_rate", "sampled_unstable")
#: States of :func:`loop_jacobian`: the loop [ẋ_t, x̃_s, x̃̇_s, q₁, q₂, u_c], then the reference.
LOOP_STATES = np.array([V_T, XS, VS, Q1, Q2, UC, VTD, ATD], dtype=np.int64)
N_LOOP = 6  # loop states of a feedback controller (a passive one: 5, u_c is constant)
N_JAC = LOOP_STATES.size


class RunFailedError(SimulationError):
    """A run that fails or would fail (exit 3); ``reason`` is a code of :data:`REASON_NAMES`."""

    def __init__(self, message: str, time: float, reason: int) -> None:
        super().__init__(message, time=time)
        self.reason = reason


class RunRefusedError(ParameterError):
    """A run refused for a setting that cannot work (exit 2); ``reason`` as for a failure."""

    def __init__(self, message: str, reason: int) -> None:
        super().__init__(message)
        self.reason = reason


@njit(cache=True)
def loop_jacobian(p: np.ndarray, J: np.ndarray) -> None:
    """The linear part of the closed loop over :data:`LOOP_STATES`, into ``J`` (8 × 8).

    :func:`scanvib.loop.rhs` with V_d = 0 and the friction law replaced by its
    linear part (see the module docstring) is linear in the state, so its value
    at each unit vector is a column. x_t is left out: nothing depends on it.
    """
    q = p.copy()
    q[P_VD] = 0.0
    if q[P_LINEAR] == 0.0 and q[P_FRICTION] == VISCOUS_COULOMB and q[P_FV] > 0.0:
        q[P_FC] = 0.0  # the Coulomb term is bounded: not part of the linear loop
        q[P_VSTICK] = 0.0  # no stick band: f = g - f_v ẋ_s everywhere
    else:
        q[P_LINEAR] = 1.0
    y = np.zeros(N_STATES)
    dy = np.zeros(N_STATES)
    for j in range(N_JAC):
        y[:] = 0.0
        y[LOOP_STATES[j]] = 1.0
        rhs(y, q, dy)
        for i in range(N_JAC):
            J[i, j] = dy[LOOP_STATES[i]]


def loop_poles(config: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(loop, reference, plant) poles of the linearised run, in rad/s.

    ``loop``: the closed loop (a passive design: plant and estimator, u_c held);
    ``reference``: the filter of Eq. (10); ``plant``: [ẋ_t, x̃_s, x̃̇_s] at held u.
    """
    J = np.empty((N_JAC, N_JAC))
    loop_jacobian(pack(config), J)
    n = N_LOOP - 1 if config.controller.kind == "passive" else N_LOOP
    return (
        np.linalg.eigvals(J[:n, :n]),
        np.linalg.eigvals(J[N_LOOP:, N_LOOP:]),
        np.linalg.eigvals(J[:3, :3]),
    )


def rk4_gain(z: np.ndarray) -> np.ndarray:
    """|R(z)| of classical RK4, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 (per step on mode e^{λt})."""
    z = np.asarray(z, dtype=complex)
    return np.abs(1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0))))


def _step_unstable(poles: np.ndarray, dt: float) -> bool:
    """Whether RK4 at ``dt`` turns a stable (or marginal) pole into a growing one."""
    stable = poles.real < 0.0
    gain = rk4_gain(poles * dt)
    return bool(np.any(gain[stable] >= 1.0) or np.any(gain[~stable] > 1.0 + 1e-12))


def _largest_step(poles: np.ndarray, dt: float) -> float:
    """About the largest RK4 step (≤ dt) that keeps every pole's mode from growing."""
    lo, hi = 0.0, dt
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _step_unstable(poles, mid) else (mid, hi)
    return lo


def _pole_text(p: complex) -> str:
    return f"{p.real:.4g} {'+' if p.imag >= 0 else '-'} {abs(p.imag):.4g}j 1/s"


def preflight(config: Config) -> RunFailedError | RunRefusedError | None:
    """The failure (or refusal) of a run decided before it starts, else None.

    The rules are in the module docstring. The checks cost well under a
    millisecond (a sampled run's rate rule about one), far less than a run.
    """
    ctrl, plant, sim = config.controller, config.plant, config.simulation
    loop, ref, plant_poles = loop_poles(config)
    if ctrl.kind == "passive":
        if plant.ct_mt == 0.0 and config.passive_input != 0.0:
            return RunFailedError(
                f"run failed at t = 0 s: with plant.ct_mt = 0 the passive input u = "
                f"{config.passive_input:g} accelerates the drive without bound (no drive "
                "damping, no feedback); allowed: plant.ct_mt > 0 or a feedback controller",
                0.0,
                RUNAWAY,
            )
    elif not (worst := loop[np.argmax(loop.real)]).real < 0.0:
        return RunFailedError(
            f"run failed at t = 0 s: the closed loop is unstable (pole {_pole_text(worst)} "
            "by linear analysis, as scanvib analyze reports), so the run would diverge; "
            "allowed: a design whose closed-loop poles all have Re p < 0",
            0.0,
            UNSTABLE,
        )
    if ctrl.sample_rate > 0:
        from .sampled import sampled_rule_failure  # the sampled module imports this one

        refused = sampled_rule_failure(config)
        if refused is not None:
            return refused
        return substep_refusal(config, 1.0 / ctrl.sample_rate, plant_poles)
    if sim.solver == "rk4":
        return step_refusal(sim.dt, np.concatenate([loop, ref]), sim.dt, "the closed loop")
    return None


def step_refusal(dt: float, poles: np.ndarray, step: float, what: str) -> RunRefusedError | None:
    """The refusal of ``simulation.dt = dt`` if an RK4 ``step`` makes a stable pole grow."""
    if not _step_unstable(poles, step):
        return None
    fastest = poles[np.argmax(np.abs(poles))]
    largest = _largest_step(poles, step)
    return RunRefusedError(
        f"simulation.dt = {dt:g} s is too large for the design: an RK4 step of {step:.4g} s "
        f"makes a stable mode of {what} grow (pole {_pole_text(fastest)}, |R(λ·dt)| = "
        f"{float(np.max(rk4_gain(poles * step))):.4g}), so the run would diverge numerically; "
        f"allowed: <= {largest:.4g} s",
        STEP,
    )


def substep_refusal(
    config: Config, period: float, plant_poles: np.ndarray | None = None
) -> RunRefusedError | None:
    """:func:`step_refusal` for the plant's RK4 sub-steps of a sampled run at ``period`` s."""
    from .hybrid import substeps  # the hybrid module imports this one

    if plant_poles is None:
        plant_poles = loop_poles(config)[2]
    dt = config.simulation.dt
    return step_refusal(dt, plant_poles, period / substeps(period, dt), "the plant")


@njit(cache=True)
def _charpoly(A: np.ndarray, n: int, c: np.ndarray) -> None:
    """Monic characteristic polynomial of A[:n, :n] (Faddeev-LeVerrier): c[k] of s^(n-k)."""
    M = np.zeros((n, n))
    AM = np.zeros((n, n))
    c[0] = 1.0
    for k in range(1, n + 1):
        for i in range(n):
            M[i, i] += c[k - 1]
        tr = 0.0
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for m in range(n):
                    acc += A[i, m] * M[m, j]
                AM[i, j] = acc
            tr += AM[i, i]
        c[k] = -tr / k
        for i in range(n):
            for j in range(n):
                M[i, j] = AM[i, j]


@njit(cache=True)
def _routh(c: np.ndarray, n: int, margin: float) -> int:
    """Routh-Hurwitz on s^n + c1 s^(n-1) + ... + cn: 1 stable, -1 unstable, 0 too close to say.

    The polynomial should be scaled so that its roots are of order one; an
    element of the first column within ``margin`` of its row's largest is "too close".
    """
    width = n // 2 + 1
    prev = np.zeros(width + 1)
    cur = np.zeros(width + 1)
    for j in range(width):
        if 2 * j <= n:
            prev[j] = c[2 * j]
        if 2 * j + 1 <= n:
            cur[j] = c[2 * j + 1]
    verdict = 1
    for _ in range(n):
        size = 0.0
        for j in range(width):
            size = max(size, abs(cur[j]))
        if not abs(cur[0]) > margin * size or size == 0.0:
            return 0
        if cur[0] < 0.0:
            verdict = -1
        nxt = np.zeros(width + 1)
        for j in range(width):
            nxt[j] = (cur[0] * prev[j + 1] - prev[0] * cur[j + 1]) / cur[0]
        prev, cur = cur, nxt
    return verdict


@njit(cache=True)
def screen_run(p: np.ndarray, dt: float) -> int:
    """The pre-run rule of :func:`preflight` for a continuous RK4 run, in compiled code.

    Returns :data:`OK`, :data:`UNSTABLE` or :data:`RUNAWAY` when the verdict is
    clear, and -1 when it is too close to call in floating point (or the step
    may be too large), for :func:`preflight` to decide exactly.
    """
    J = np.empty((N_JAC, N_JAC))
    loop_jacobian(p, J)
    passive = p[P_PASSIVE] != 0.0
    n = N_LOOP - 1 if passive else N_LOOP
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(J[i, j]))
    if not (scale > 0.0 and math.isfinite(scale)):
        return -1
    A = J[:n, :n] / scale
    c = np.empty(n + 1)
    _charpoly(A, n, c)
    # Rescale the roots to order one: r is the geometric mean of their moduli.
    r = abs(c[n]) ** (1.0 / n) if c[n] != 0.0 else 1.0
    for k in range(1, n + 1):
        c[k] /= r**k
    scale *= r
    if passive:
        if p[P_CT] == 0.0 and p[P_UPASS] != 0.0:
            return RUNAWAY
    else:
        verdict = _routh(c, n, 1e-6)
        if verdict == 0:
            return -1
        if verdict < 0:
            return UNSTABLE
    # Fujiwara's bound on the largest |pole|, then the RK4 half-disk |z| <= 2.5 (|R| <= 1).
    bound = 0.0
    for k in range(1, n + 1):
        a = abs(c[k]) / (2.0 if k == n else 1.0)
        bound = max(bound, a ** (1.0 / k))
    bound = 2.0 * bound * scale
    w, xi = p[P_OMEGA], p[P_XI]
    ref = w * (xi + math.sqrt(xi * xi - 1.0)) if xi > 1.0 else w
    if max(bound, ref) * dt > 2.5:
        return -1
    return OK


def simulate(config: Config, *, check_loop: bool = True) -> SimulationResult:
    """Simulate the closed loop described by ``config``.

    With ``controller.sample_rate > 0`` the controller is sampled and the run
    goes through :func:`scanvib.hybrid.simulate_sampled` (sensors, actuator
    limits, surface, raster and faults apply there); otherwise Eq. (17) is
    integrated as an ODE together with the plant.

    Before anything is allocated the run's cost is checked
    (:func:`scanvib.budget.check_run`) and so is its outcome (:func:`preflight`).

    Parameters
    ----------
    config : Config
        Plant, controller, reference and simulation parameters.
    check_loop : bool
        Apply the failed-run rules of :func:`preflight` (default). Only a study
        of instability itself (e.g. measuring the growth rate of an unstable
        design) turns them off; the cost check and the divergence bound stay.

    Returns
    -------
    SimulationResult
        One row per output sample (see :data:`scanvib.loop.COLUMNS`).

    Raises
    ------
    ParameterError
        If the run is too large for this machine, or a setting cannot work
        (:class:`RunRefusedError`: a step or a sample rate the design cannot use).
    SimulationError
        If the run fails (:class:`RunFailedError`: an unstable loop, at t = 0) or
        diverges; the message names the time.
    """
    check_run(config)
    if check_loop and (failure := preflight(config)) is not None:
        raise failure
    if config.controller.sample_rate > 0:
        from .hybrid import simulate_sampled  # the hybrid module imports this one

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
