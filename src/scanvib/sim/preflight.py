"""Runs whose outcome is known before they start: refused or failed at once.

A run is refused or failed *before* it starts when its outcome is already
known (:func:`preflight`), so a runaway design can never be reported as a
success just because it had not yet reached ``simulation.divergence_bound``:

1. **Unstable loop** (exit 3, :class:`RunFailedError`, ``time = 0``). The loop is
   linearised exactly (:func:`loop_jacobian`: the compiled right-hand side
   :func:`scanvib.model.loop.rhs` evaluated at unit vectors, with the friction law
   replaced by its linear part: f = g for the dead zone and Coulomb laws,
   f = g − f_v ẋ_s for ``viscous_coulomb``; the same matrix as
   :func:`scanvib.analysis.stability.closed_loop_poles` for those). With a feedback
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
4. **A saturation no run can reach** (exit 2, ``actuator.u_max``): a sampled run holds
   its input for a sample; a held |u| above :func:`saturation_limit` takes the drive
   past the divergence bound within that sample, so a larger ``u_max`` could clip only
   in a run that diverges: it cannot take effect and is refused (``inf`` is no limit).
5. **Sampled controllers**: the sample-rate rule of
   :func:`scanvib.discrete.sample_rate.check_sample_rate` (exit 2, ``controller.sample_rate``)
   and, for any discrete design, the spectral radius of the sampled loop
   (:func:`scanvib.sim.hybrid.run_design`).

Every other growth is caught by the divergence bound during the run. The
batch kernel screens each run with the same rule in compiled code
(:func:`screen_run`: characteristic polynomial, Routh-Hurwitz, and a Fujiwara
bound on the poles for the RK4 step); a run it cannot decide with a clear
margin is decided by :func:`preflight` exactly as a single run, so batch and
single runs always agree.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from scanvib.config.params import Config
from scanvib.discrete import rig_design
from scanvib.discrete.sample_rate import sampled_rule_failure
from scanvib.discrete.sampled import substeps
from scanvib.errors import (
    OK,
    RUNAWAY,
    STEP,
    UNSTABLE,
    RunFailedError,
    RunRefusedError,
)
from scanvib.model.loop import (
    ATD,
    LOOP_DTYPE,
    N_STATES,
    Q1,
    Q2,
    UC,
    V_T,
    VS,
    VTD,
    XS,
    pack,
    rhs,
)
from scanvib.model.plant import VISCOUS_COULOMB

__all__ = [
    "loop_jacobian",
    "loop_poles",
    "preflight",
    "rk4_gain",
    "saturation_limit",
    "saturation_refusal",
    "screen_run",
    "step_refusal",
    "substep_refusal",
]


#: States of :func:`loop_jacobian`: the loop [ẋ_t, x̃_s, x̃̇_s, q₁, q₂, u_c], then the reference.
LOOP_STATES = np.array([V_T, XS, VS, Q1, Q2, UC, VTD, ATD], dtype=np.int64)
N_LOOP = 6  # loop states of a feedback controller (a passive one: 5, u_c is constant)
N_JAC = LOOP_STATES.size


@njit(cache=True)
def loop_jacobian(p: Any, J: np.ndarray) -> None:
    """The linear part of the closed loop over :data:`LOOP_STATES`, into ``J`` (8 × 8).

    :func:`scanvib.model.loop.rhs` with V_d = 0 and the friction law replaced by its
    linear part (see the module docstring) is linear in the state, so its value
    at each unit vector is a column. x_t is left out: nothing depends on it.
    ``p`` is the run's parameter record (:func:`scanvib.model.loop.pack`).
    """
    linear = np.empty(1, LOOP_DTYPE)  # the linear part's parameters: a modified copy of p
    linear[0] = p
    q = linear[0]
    q.speed = 0.0
    if not q.linear and q.friction == VISCOUS_COULOMB and q.friction_viscous > 0.0:
        q.friction_coulomb = 0.0  # the Coulomb term is bounded: not part of the linear loop
        q.stick_velocity = 0.0  # no stick band: f = g - f_v ẋ_s everywhere
    else:
        q.linear = True
    y = np.zeros(N_STATES)
    dy = np.zeros(N_STATES)
    for j in range(N_JAC):
        y[:] = 0.0
        y[LOOP_STATES[j]] = 1.0
        rhs(y, linear[0], dy)
        for i in range(N_JAC):
            J[i, j] = dy[LOOP_STATES[i]]


def loop_poles(config: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(loop, reference, plant) poles of the linearised run, in rad/s.

    ``loop``: the closed loop (a passive design: plant and estimator, u_c held;
    the rig controller: :func:`scanvib.discrete.rig_design.closed_loop_poles`, its
    own reference included); ``reference``: the filter of Eq. (10); ``plant``:
    [ẋ_t, x̃_s, x̃̇_s] at held u.
    """
    J = np.empty((N_JAC, N_JAC))
    loop_jacobian(pack(config), J)
    n = N_LOOP - 1 if config.controller.kind == "passive" else N_LOOP
    loop = (
        rig_design.closed_loop_poles(config)
        if config.controller.kind == "rig"
        else np.linalg.eigvals(J[:n, :n])
    )
    return (
        loop,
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
    """:func:`step_refusal` for the plant's RK4 sub-steps of a sampled run at ``period`` s.

    Also refused: an accelerometer that samples faster than the sub-steps. The
    kernel reads a sensor at most once per sub-step, so its readings would
    come at the sub-step rate with the noise of the faster rate. And an
    ``actuator.u_max`` no run can reach (:func:`saturation_refusal`).
    """
    refused = saturation_refusal(config, period)
    if refused is not None:
        return refused
    dt = config.simulation.dt
    substep = period / substeps(period, dt)
    if config.sensors.enabled:
        for name in ("drive_acc_rate", "head_acc_rate"):
            rate = getattr(config.sensors, name)
            if rate * substep > 1.0 + 1e-9:
                return RunRefusedError(
                    f"sensors.{name} = {rate:g} Hz is faster than the plant's RK4 sub-steps "
                    f"({1.0 / substep:g} per s at simulation.dt = {dt:g} s), so its samples "
                    f"cannot be taken; allowed: <= {1.0 / substep:g} Hz (or a smaller "
                    "simulation.dt)",
                    STEP,
                )
    if plant_poles is None:
        plant_poles = loop_poles(config)[2]
    return step_refusal(dt, plant_poles, substep, "the plant")


def saturation_limit(config: Config, period: float) -> float:
    """The largest ``actuator.u_max`` a sampled run can reach without diverging, 3 digits.

    The input is held over each sample period h; under it the drive obeys
    Eq. (1), v̇ = b·u − c·v (b = b_t/m_t, c = c_t/m_t, no coupling to the
    head), so a sample spent at |u| = U ends with
    |v(h)| ≥ b·U·g(h) − |v(0)|, g(h) = (1 − e^{−c·h})/c (h for c = 0). The kernel
    stops a run whose state leaves the divergence bound B at a sample's end,
    so once b·U·g(h) > 2B, a sample with |u| = U ends the run as diverged. The
    saturation acts only in a sample with |u| = u_max: above this limit it
    could act only in a run that diverges, the same run as with no limit.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> saturation_limit(PRESETS["mems"], 1e-3)  # 2·1e6 / (0.55 · g(1 ms))
    3640000000.0
    """
    b, c = config.plant.bt_mt, config.plant.ct_mt
    gain = period if c * period < 1e-12 else -math.expm1(-c * period) / c
    return float(f"{2.0 * config.simulation.divergence_bound / (b * gain):.3g}")


def saturation_refusal(config: Config, period: float) -> RunRefusedError | None:
    """The refusal of an ``actuator.u_max`` over :func:`saturation_limit` (it cannot take
    effect: the run is that of ``u_max = inf``), else None.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> mems = PRESETS["mems"]
    >>> saturation_refusal(mems, 1e-3) is None  # u_max = 0.3
    True
    >>> print(saturation_refusal(mems.with_values("actuator", u_max=1e30), 1e-3))
    ... # doctest: +ELLIPSIS
    actuator.u_max = 1e+30 cannot take effect: ...; allowed: actuator.u_max <= 3.64e+09, ...
    """
    u_max = config.actuator.u_max
    if not math.isfinite(u_max):
        return None
    limit = saturation_limit(config, period)
    if u_max <= limit:
        return None
    sim, plant = config.simulation, config.plant
    return RunRefusedError(
        f"actuator.u_max = {u_max:g} cannot take effect: an input held at |u| above "
        f"{limit:g} for one sample ({period:g} s) takes the drive velocity past "
        f"simulation.divergence_bound = {sim.divergence_bound:g} (Eq. 1, plant.bt_mt = "
        f"{plant.bt_mt:g}, plant.ct_mt = {plant.ct_mt:g}), so the saturation could act only "
        f"in a run that diverges; allowed: actuator.u_max <= {limit:g}, or inf (no "
        "saturation)",
        STEP,
    )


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
def screen_run(p: Any, dt: float) -> int:
    """The pre-run rule of :func:`preflight` for a continuous RK4 run, in compiled code.

    Returns :data:`OK`, :data:`UNSTABLE` or :data:`RUNAWAY` when the verdict is
    clear, and -1 when it is too close to call in floating point (or the step
    may be too large), for :func:`preflight` to decide exactly.
    """
    J = np.empty((N_JAC, N_JAC))
    loop_jacobian(p, J)
    passive = p.passive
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
        if p.ct_mt == 0.0 and p.passive_input != 0.0:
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
    w, xi = p.omega, p.xi
    ref = w * (xi + math.sqrt(xi * xi - 1.0)) if xi > 1.0 else w
    if max(bound, ref) * dt > 2.5:
        return -1
    return OK
