"""Continuous plant, sampled controller: the hybrid simulation kernel.

Between two controller samples t_k = k·h the motor input is held (zero-order
hold) and the plant of Eqs. (1)-(3) is integrated with RK4 sub-steps of at
most ``simulation.dt``. At each sample the kernel

1. reads the sensors at t_k (the accelerometers see the acceleration under
   the input held over the previous interval),
2. calls :func:`scanvib.discrete.sampled.controller_step` for u[k],
3. applies u[k], or u[k-1] with one sample of computation delay.

The plant state is y = [x_t, ẋ_t, x̃_s, x̃̇_s]; outputs have the columns of
:data:`scanvib.model.loop.COLUMNS`, where ``err_vel``, ``err_acc``, ``ref_vel`` and
``ref_acc`` are the controller's values held since the last sample.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from scanvib.config.params import Config
from scanvib.discrete.sample_rate import has_feedback, spectral_radius
from scanvib.discrete.sampled import (
    CATD,
    CQ1,
    CQ2,
    CU,
    CVTD,
    H_FAULT,
    M_ACC,
    M_CMD,
    M_HEAD,
    M_VEL,
    N_CTRL,
    N_HEALTH,
    N_MEAS,
    DiscreteDesign,
    controller_step,
    design_from_config,
    substeps,
)
from scanvib.errors import SAMPLED_UNSTABLE, RunFailedError, diverged
from scanvib.model.controller import error_signals
from scanvib.model.loop import N_OUT, P_ALPHA, P_BT, P_CT, P_T, head_own_acceleration, pack
from scanvib.model.plant import drive_acceleration, relative_acceleration
from scanvib.rig import sensors
from scanvib.rig.scan import speed_command
from scanvib.rig.sensors import quantize, read_accelerometer
from scanvib.rig.surface import disturbance_table, lookup
from scanvib.sim.budget import check_run
from scanvib.sim.preflight import substep_refusal
from scanvib.sim.results import SimulationResult

N_PLANT = 4
#: Columns of the per-sample record: time, the controller's raw readings, its output.
SAMPLE_COLUMNS = ("t", "drive_vel", "drive_acc", "head_acc", "command", "u")


@njit(cache=True)
def plant_rates(
    y: np.ndarray, u: float, p: np.ndarray, surf: np.ndarray, x0: float, dx: float,
    dy: np.ndarray,
) -> float:  # fmt: skip
    """dy/dt of the plant under input u; returns the relative acceleration.

    The surface disturbance is looked up at the head's absolute position
    x_t + x̃_s in the table ``surf`` (uniform grid from ``x0``, step ``dx``).
    """
    acc = drive_acceleration(y[1], u, p[P_BT], p[P_CT])  # Eq. (1)
    a_d = lookup(y[0] + y[2], x0, dx, surf)
    f = head_own_acceleration(y[2], y[3], y[1], a_d, p)  # Eqs. (2)-(3)
    rel = relative_acceleration(f, acc)  # Eq. (2)
    dy[0] = y[1]
    dy[1] = acc
    dy[2] = y[3]
    dy[3] = rel
    return rel


@njit(cache=True)
def _plant_rk4(
    y: np.ndarray, u: float, p: np.ndarray, surf: np.ndarray, x0: float, dx: float,
    dt: float, work: np.ndarray,
) -> None:  # fmt: skip
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    plant_rates(y, u, p, surf, x0, dx, k1)
    for m in range(N_PLANT):
        tmp[m] = y[m] + 0.5 * dt * k1[m]
    plant_rates(tmp, u, p, surf, x0, dx, k2)
    for m in range(N_PLANT):
        tmp[m] = y[m] + 0.5 * dt * k2[m]
    plant_rates(tmp, u, p, surf, x0, dx, k3)
    for m in range(N_PLANT):
        tmp[m] = y[m] + dt * k3[m]
    plant_rates(tmp, u, p, surf, x0, dx, k4)
    for m in range(N_PLANT):
        y[m] += dt / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m])


@njit(cache=True)
def _sample_sensors(
    t: float, true_acc: np.ndarray, sensed: bool, acc: np.ndarray, noise: np.ndarray,
    index: np.ndarray, held: np.ndarray, at_sample: bool,
) -> None:  # fmt: skip
    """Update each accelerometer's held reading if one of its samples is due.

    Sample j of a sensor with its own period falls at j·period; computing that
    time afresh (not by adding periods) keeps its clock from drifting against
    the controller's over long runs.
    """
    for i in range(2):
        period = acc[i, 4]
        due = at_sample if period == 0.0 else t >= (index[i] - 1e-9) * period
        if not due:
            continue
        if sensed:
            j = min(index[i], noise.shape[1] - 1)
            held[i] = read_accelerometer(
                true_acc[i], noise[i, j], acc[i, 0], acc[i, 1], acc[i, 2], acc[i, 3]
            )
        else:
            held[i] = true_acc[i]
        index[i] += 1


@njit(cache=True)
def hybrid_kernel(
    p: np.ndarray, Ad: np.ndarray, Bd: np.ndarray, Cu: np.ndarray, h: float,
    u_max: float, rate_max: float, anti_windup: bool, u0: float, delay: bool,
    command: np.ndarray, n_sub: int, bound: float,
    sensed: bool, acc: np.ndarray, noise: np.ndarray, enc_res: float, offsets: np.ndarray,
    surf: np.ndarray, x0: float, dx: float,
    Du: np.ndarray, Fu: np.ndarray, spike: float, stuck: int, clip: np.ndarray, recover: int,
    monitor: bool, fault: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:  # fmt: skip
    """Simulate ``command.size`` controller samples of the hybrid loop.

    Parameters
    ----------
    p : numpy.ndarray
        Packed plant/controller parameters (:func:`scanvib.model.loop.pack`).
    Ad, Bd, Cu, h, u_max, rate_max, anti_windup
        The discrete design (:class:`scanvib.discrete.sampled.DiscreteDesign`).
    u0 : float
        Initial controller output (passive input, or 0).
    delay : bool
        Apply u[k-1] over [t_k, t_k+1) instead of u[k].
    command : numpy.ndarray
        Speed command V_cmd at each sample, m/s.
    n_sub : int
        RK4 sub-steps per sample.
    bound : float
        Divergence bound on |state|.
    sensed, acc, noise, enc_res, offsets
        The sensor model (:class:`scanvib.rig.sensors.SensorModel`).
    surf, x0, dx
        Surface disturbance table (:class:`scanvib.rig.surface.SurfaceTable`).
    Du, Fu, spike, stuck, clip, recover, monitor
        Feedthrough, fault fallback and fault detection of the design.
    fault : numpy.ndarray
        Injected fault [kind code, signal code, first sample, end sample,
        magnitude] (see :func:`fault_vector`).

    Returns
    -------
    out : numpy.ndarray
        Output rows (every sub-step), shape (n_rows, N_OUT).
    flags : numpy.ndarray
        1 where the controller's fault fallback was active, per row.
    samples : numpy.ndarray
        Per controller sample: the raw readings the controller got and its
        output, columns :data:`SAMPLE_COLUMNS`, shape (n, 6).
    fail : int
        -1 on success, else the sample index at which the state left the bound.
    """
    n = command.size
    out = np.empty((n * n_sub + 1, N_OUT))
    flags = np.zeros(n * n_sub + 1, dtype=np.int8)
    samples = np.zeros((n, 6))
    health = np.zeros(N_HEALTH)
    raw = np.zeros(3)
    frozen = np.zeros(3)
    kind, signal, k0, k1, size = int(fault[0]), int(fault[1]), fault[2], fault[3], fault[4]
    y = np.zeros(N_PLANT)
    c = np.zeros(N_CTRL)
    c[CU] = u0
    m = np.zeros(N_MEAS)
    tmp = np.zeros(N_CTRL + N_MEAS)
    work = np.zeros((5, N_PLANT))
    dy = np.zeros(N_PLANT)
    true_acc = np.zeros(2)
    held = np.zeros(2)
    index = np.zeros(2, dtype=np.int64)
    u_applied = u0
    u_prev = u0
    alpha, T = p[P_ALPHA], p[P_T]
    dt = h / n_sub
    row = 0
    err_vel = err_acc = 0.0
    for k in range(n):
        for s in range(n_sub):
            t = (k * n_sub + s) * dt
            rel = plant_rates(y, u_applied, p, surf, x0, dx, dy)
            true_acc[0] = dy[1]  # drive accelerometer
            true_acc[1] = dy[1] + rel  # head accelerometer: ẍ_t + x̃̈_s
            _sample_sensors(t, true_acc, sensed, acc, noise, index, held, s == 0)
            if s == 0:
                # 1. measurements at t_k, under the input held over the last interval
                raw[0] = quantize(y[1], enc_res) if sensed else y[1]
                raw[1] = held[0]
                raw[2] = held[1]
                if k == k0:
                    frozen[:] = raw
                if kind != NO_FAULT and k0 <= k < k1:
                    raw[signal] = _inject(kind, raw[signal], frozen[signal], size, k - k0)
                m[M_VEL] = raw[0]
                m[M_ACC] = raw[1]
                m[M_HEAD] = raw[2]
                m[M_CMD] = command[k]
                err_vel, err_acc = error_signals(
                    m[M_VEL], m[M_ACC] - offsets[0], c[CQ1], c[CQ2], c[CVTD], c[CATD], alpha, T
                )
                v_td, a_td = c[CVTD], c[CATD]
                # 2. controller, 3. hold
                u_k = controller_step(
                    c, m, u_prev, Ad, Bd, Cu, Du, Fu, h, u_max, rate_max, anti_windup, spike,
                    stuck, clip, recover, monitor, offsets, health, tmp,
                )  # fmt: skip
                u_applied = u_prev if delay else u_k
                u_prev = u_k
                samples[k, 0] = k * h
                samples[k, 1:5] = m
                samples[k, 5] = u_k
                rel = plant_rates(y, u_applied, p, surf, x0, dx, dy)
            _record(out[row], t, y, dy[1], rel, u_applied, v_td, a_td, err_vel, err_acc)
            flags[row] = 1 if health[H_FAULT] != 0.0 else 0
            row += 1
            _plant_rk4(y, u_applied, p, surf, x0, dx, dt, work)
        for j in range(N_PLANT):
            if not abs(y[j]) <= bound:
                return out[:row], flags[:row], samples[: k + 1], k
    rel = plant_rates(y, u_applied, p, surf, x0, dx, dy)
    _record(out[row], n * h, y, dy[1], rel, u_applied, c[CVTD], c[CATD], err_vel, err_acc)
    flags[row] = flags[row - 1] if row > 0 else 0
    return out[: row + 1], flags[: row + 1], samples, -1


NO_FAULT, DROPOUT, NAN, STUCK, SPIKE = 0, 1, 2, 3, 4
FAULT_CODES = {"none": NO_FAULT, "dropout": DROPOUT, "nan": NAN, "stuck": STUCK, "spike": SPIKE}
#: Index of each signal in the kernel's raw readings [ẋ_t, drive acc, head acc].
SIGNAL_CODES = {"drive_vel": 0, "drive_acc": 1, "head_acc": 2}


@njit(cache=True)
def _inject(kind: int, value: float, frozen: float, size: float, j: int) -> float:
    """The reading of a failing sensor, ``j`` samples into the fault."""
    if kind == DROPOUT:
        return np.nan if j % 2 == 0 else value
    if kind == NAN:
        return np.nan
    if kind == STUCK:
        return frozen
    if kind == SPIKE:
        return value + size if j == 0 else value
    return value


def fault_vector(config: Config, rate: float) -> np.ndarray:
    """The injected fault of ``config`` in the kernel's form, at ``rate`` samples/s."""
    f = config.faults
    k0 = round(f.start * rate)
    k1 = k0 + max(1, round(f.duration * rate))
    return np.array([FAULT_CODES[f.kind], SIGNAL_CODES[f.signal], k0, k1, f.magnitude])


@njit(cache=True)
def _record(
    row: np.ndarray, t: float, y: np.ndarray, acc: float, rel: float, u: float,
    v_td: float, a_td: float, err_vel: float, err_acc: float,
) -> None:  # fmt: skip
    row[0] = t
    row[1] = y[0]
    row[2] = y[1]
    row[3] = acc
    row[4] = y[2]
    row[5] = y[3]
    row[6] = rel
    row[7] = u
    row[8] = v_td
    row[9] = a_td
    row[10] = err_vel
    row[11] = err_acc


def simulate_sampled(
    config: Config, design: DiscreteDesign | None = None, *, check_loop: bool = True
) -> SimulationResult:
    """Simulate the loop with the controller sampled at ``controller.sample_rate``.

    The run covers ``round(duration · f_s)`` samples; the plant is integrated
    with ``ceil(h/dt)`` RK4 sub-steps per sample and every ``save_every``-th
    sub-step is kept. ``design`` replaces the controller that ``config``
    describes, e.g. one designed on a nominal plant while ``config`` holds the
    true one (model mismatch).

    Raises
    ------
    ParameterError
        If the run is too large, or the RK4 sub-step too large for the plant.
    SimulationError
        If the sampled loop is unstable (at t = 0, see :func:`run_design`) or
        the run diverges; the message names the time.
    """
    d = design_from_config(config) if design is None else design
    n = max(1, round(config.simulation.duration / d.period))
    check_run(config)  # before the command (n samples) is built
    return run_design(config, d, speed_command(config, 1.0 / d.period, n), check_loop=check_loop)


def run_design(
    config: Config, d: DiscreteDesign, command: np.ndarray, *, check_loop: bool = True
) -> SimulationResult:
    """Simulate the plant of ``config`` under any discrete controller ``d``.

    Before the run: its cost (:func:`scanvib.sim.budget.check_run`), the plant's
    RK4 sub-step (:func:`scanvib.sim.simulate.substep_refusal`) and, for a design
    with feedback (:func:`scanvib.discrete.sample_rate.has_feedback`), the spectral radius
    of the sampled linear loop of this plant under this design: ≥ 1 is a
    failed run at t = 0 (:data:`scanvib.errors.SAMPLED_UNSTABLE`). This is
    the exact stability rule for any discrete design, the paper's, a baseline
    (:mod:`scanvib.discrete.baselines`) or one designed on another plant; a design
    without feedback (passive, open-loop input) leaves the plant to itself.

    Parameters
    ----------
    config : Config
        Plant, sensors, surface, faults and simulation settings (its
        ``[controller]`` section only matters through ``d`` and ``delay``).
    d : DiscreteDesign
        The controller: the paper's (:func:`scanvib.discrete.sampled.design`) or a
        baseline (:mod:`scanvib.discrete.baselines`).
    command : numpy.ndarray
        Speed command at each controller sample, m/s (its length sets the run).
    check_loop : bool
        Apply the sub-step and loop-stability rules (off only to study instability).
    """
    ctrl, sim = config.controller, config.simulation
    check_run(config)
    if check_loop:
        refused = substep_refusal(config, d.period)
        if refused is not None:
            raise refused
        if has_feedback(d) and not (rho := spectral_radius(config, d, ctrl.delay)) < 1.0:
            raise RunFailedError(
                f"run failed at t = 0 s: the sampled loop is unstable (spectral radius "
                f"{rho:.6g} of the linearised plant under this controller at "
                f"{1.0 / d.period:g} Hz), so the run would diverge; allowed: a controller "
                "and sample rate whose sampled loop has spectral radius < 1",
                0.0,
                SAMPLED_UNSTABLE,
            )
    sens = sensors.build(config.sensors, 1.0 / d.period, command.size * d.period)
    table = disturbance_table(config.surface)
    out, flags, samples, fail = hybrid_kernel(
        pack(config), d.Ad, d.Bd, d.Cu, d.period, d.u_max, d.rate_max, d.anti_windup,
        d.initial_u, ctrl.delay, command, substeps(d.period, sim.dt), sim.divergence_bound,
        sens.enabled, sens.acc, sens.noise, sens.encoder_resolution, sens.offsets,
        table.accel, table.x0, table.dx, d.Du, d.Fu, d.spike, d.stuck, d.clip, d.recover,
        d.monitor,
        fault_vector(config, 1.0 / d.period),
    )  # fmt: skip
    if fail >= 0:
        raise diverged(fail * d.period)
    keep = np.arange(0, out.shape[0], sim.save_every)
    if keep[-1] != out.shape[0] - 1:
        keep = np.append(keep, out.shape[0] - 1)
    return SimulationResult(config=config, data=out[keep], fault=flags[keep], samples=samples)
