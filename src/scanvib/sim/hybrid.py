"""Continuous plant, sampled controller: the hybrid simulation kernel.

Between two controller samples t_k = k·h the motor input is held (zero-order
hold) and the plant of Eqs. (1)-(3) is integrated with RK4 sub-steps
(:func:`scanvib.sim.runge_kutta.rk_step`) of at most ``simulation.dt``. At
each sample the kernel

1. reads the sensors at t_k (the accelerometers see the acceleration under
   the input held over the previous interval),
2. calls :func:`scanvib.discrete.controller.controller_step` for u[k],
3. applies u[k], or u[k-1] with one sample of computation delay.

The plant state is y = [x_t, ẋ_t, x̃_s, x̃̇_s] (the first four states of
:mod:`scanvib.model.loop`); outputs have the columns of
:data:`scanvib.model.loop.COLUMNS`, where ``err_vel``, ``err_acc``,
``ref_vel`` and ``ref_acc`` are the controller's values held since the last
sample. Of the sub-step rows the kernel keeps those that
:func:`scanvib.model.loop.is_saved` selects (every ``save_every``-th and the
last), as the continuous kernel does with its steps.

The kernel takes records: the loop parameters (:func:`scanvib.model.loop.pack`),
the design (:class:`~scanvib.discrete.sampled.DesignRecord`), the sensors
(:class:`~scanvib.rig.sensors.SensorModel`), the surface
(:class:`~scanvib.rig.surface.SurfaceTable`), the injected fault
(:class:`FaultRecord`), the run (:class:`HybridRun`), the controller's state
(:class:`~scanvib.discrete.controller.ControllerState`) and the output buffers
(:class:`HybridOutputs`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from scanvib.config.params import Config
from scanvib.discrete.controller import ControllerState, controller_step, new_state
from scanvib.discrete.sample_rate import has_feedback, spectral_radius
from scanvib.discrete.sampled import (
    CATD,
    CQ1,
    CQ2,
    CVTD,
    M_ACC,
    M_CMD,
    M_HEAD,
    M_VEL,
    N_MEAS,
    DesignRecord,
    DiscreteDesign,
    design_discrete,
    substeps,
)
from scanvib.errors import SAMPLED_UNSTABLE, RunFailedError, diverged
from scanvib.model.controller import error_signals
from scanvib.model.loop import (
    N_OUT,
    V_T,
    VS,
    X_T,
    XS,
    head_own_acceleration,
    is_saved,
    n_saved,
    pack,
    write_row,
)
from scanvib.model.plant import drive_acceleration, relative_acceleration
from scanvib.rig import sensors
from scanvib.rig.scan import speed_command
from scanvib.rig.sensors import SensorModel, quantize, read_accelerometer
from scanvib.rig.surface import SurfaceTable, disturbance_table, lookup
from scanvib.sim.budget import check_run
from scanvib.sim.preflight import substep_refusal
from scanvib.sim.results import SimulationResult
from scanvib.sim.runge_kutta import RK4, rk_step, scratch

__all__ = [
    "FAULT_CODES",
    "N_PLANT",
    "SAMPLE_COLUMNS",
    "SIGNAL_CODES",
    "FaultRecord",
    "HybridOutputs",
    "HybridRun",
    "PlantInput",
    "fault_record",
    "hybrid_kernel",
    "plant_rates",
    "run_design",
    "simulate_sampled",
]

N_PLANT = 4
#: Columns of the per-sample record: time, the controller's raw readings, its output.
SAMPLE_COLUMNS = ("t", "drive_vel", "drive_acc", "head_acc", "command", "u")

NO_FAULT, DROPOUT, NAN, STUCK, SPIKE = 0, 1, 2, 3, 4
FAULT_CODES = {"none": NO_FAULT, "dropout": DROPOUT, "nan": NAN, "stuck": STUCK, "spike": SPIKE}
#: Index of each signal in the kernel's raw readings [ẋ_t, drive acc, head acc].
SIGNAL_CODES = {"drive_vel": 0, "drive_acc": 1, "head_acc": 2}


class PlantInput(NamedTuple):
    """What the plant's rates depend on besides its state: the held input, parameters, plate.

    Attributes
    ----------
    u : float
        Motor input held over the sub-step, input units.
    p : numpy.void
        Loop parameters (:func:`scanvib.model.loop.pack`).
    surface : SurfaceTable
        The plate's disturbance table.
    """

    u: float
    p: Any
    surface: SurfaceTable


class FaultRecord(NamedTuple):
    """An injected sensor fault in samples (:func:`fault_record`).

    Attributes
    ----------
    kind, signal : int
        Codes of :data:`FAULT_CODES` and :data:`SIGNAL_CODES`.
    start, end : int
        The fault acts on samples start ≤ k < end.
    magnitude : float
        Size of a spike, in the signal's unit.
    """

    kind: int
    signal: int
    start: int
    end: int
    magnitude: float


class HybridRun(NamedTuple):
    """The settings of one hybrid run.

    Attributes
    ----------
    command : numpy.ndarray
        Speed command V_cmd at each controller sample, m/s (its length sets the run).
    n_sub : int
        RK4 sub-steps per sample.
    bound : float
        Divergence bound on |state|.
    delay : bool
        Apply u[k-1] over [t_k, t_k+1) instead of u[k].
    save_every : int
        Keep every n-th sub-step row (and the last).
    """

    command: np.ndarray
    n_sub: int
    bound: float
    delay: bool
    save_every: int


class HybridOutputs(NamedTuple):
    """The buffers the hybrid kernel fills (:meth:`allocate`).

    Attributes
    ----------
    rows : numpy.ndarray
        The kept output rows, shape (n_saved, N_OUT), columns :data:`scanvib.model.loop.COLUMNS`.
    flags : numpy.ndarray
        1 where the controller's fault fallback was active, per kept row (int8).
    samples : numpy.ndarray
        Per controller sample: the raw readings the controller got and its
        output, columns :data:`SAMPLE_COLUMNS`, shape (n, 6).
    """

    rows: np.ndarray
    flags: np.ndarray
    samples: np.ndarray

    @classmethod
    def allocate(cls, run: HybridRun) -> HybridOutputs:
        """Buffers for ``run``: every kept sub-step row and every sample."""
        n = run.command.size
        kept = n_saved(n * run.n_sub, run.save_every)
        return cls(np.empty((kept, N_OUT)), np.zeros(kept, dtype=np.int8), np.zeros((n, 6)))


@njit(cache=True)
def plant_rates(y: np.ndarray, inp: PlantInput, dy: np.ndarray) -> float:
    """dy/dt of the plant under the held input; returns the relative acceleration.

    The surface disturbance is looked up at the head's absolute position
    x_t + x̃_s in the table ``inp.surface``.
    """
    p, table = inp.p, inp.surface
    acc = drive_acceleration(y[V_T], inp.u, p.bt_mt, p.ct_mt)  # Eq. (1)
    a_d = lookup(y[X_T] + y[XS], table.x0, table.dx, table.accel)
    f = head_own_acceleration(y[XS], y[VS], y[V_T], a_d, p)  # Eqs. (2)-(3)
    rel = relative_acceleration(f, acc)  # Eq. (2)
    dy[X_T] = y[V_T]
    dy[V_T] = acc
    dy[XS] = y[VS]
    dy[VS] = rel
    return rel


@njit(cache=True)
def _sample_sensors(
    t: float, true_acc: np.ndarray, model: SensorModel, index: np.ndarray, held: np.ndarray,
    at_sample: bool,
) -> None:  # fmt: skip
    """Update each accelerometer's held reading if one of its samples is due.

    Sample j of a sensor with its own period falls at j·period; computing that
    time afresh (not by adding periods) keeps its clock from drifting against
    the controller's over long runs.
    """
    noise = model.noise
    for i in range(2):
        a = model.accel[i]
        period = a.period
        due = at_sample if period == 0.0 else t >= (index[i] - 1e-9) * period
        if not due:
            continue
        if model.enabled:
            j = min(index[i], noise.shape[1] - 1)
            held[i] = read_accelerometer(
                true_acc[i], noise[i, j], a.bias, a.scale, a.lsb, a.full_range
            )
        else:
            held[i] = true_acc[i]
        index[i] += 1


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


@njit(cache=True)
def hybrid_kernel(
    p: Any, design: DesignRecord, model: SensorModel, surface: SurfaceTable, fault: FaultRecord,
    run: HybridRun, state: ControllerState, out: HybridOutputs,
) -> tuple[int, int]:  # fmt: skip
    """Simulate ``run.command.size`` controller samples of the hybrid loop.

    Parameters
    ----------
    p : numpy.void
        Loop parameters (:func:`scanvib.model.loop.pack`).
    design : DesignRecord
        The discrete controller (:meth:`scanvib.discrete.sampled.DiscreteDesign.record`).
    model : SensorModel
        The sensors (:func:`scanvib.rig.sensors.build`).
    surface : SurfaceTable
        The plate's disturbance table.
    fault : FaultRecord
        The injected fault (:func:`fault_record`).
    run : HybridRun
        Command, sub-steps, divergence bound, delay, output stride.
    state : ControllerState
        The controller's state at reset (:func:`scanvib.discrete.controller.new_state`;
        its offsets are the sensors' calibration); updated.
    out : HybridOutputs
        Filled: the kept rows and their flags, and every sample.

    Returns
    -------
    rows : int
        Rows written to ``out.rows``.
    fail : int
        -1 on success, else the sample index at which the state left the bound.
    """
    n, n_sub, command = run.command.size, run.n_sub, run.command
    c, offsets, health = state.c, state.offsets, state.health
    raw = np.zeros(3)
    frozen = np.zeros(3)
    m = np.zeros(N_MEAS)
    y = np.zeros(N_PLANT)
    work = scratch(RK4, N_PLANT)
    dy = np.zeros(N_PLANT)
    true_acc = np.zeros(2)
    held = np.zeros(2)
    index = np.zeros(2, dtype=np.int64)
    u_applied = design.initial_u
    u_prev = design.initial_u
    dt = design.h / n_sub
    last = n * n_sub
    j = 0
    flag = 0
    v_td = a_td = err_vel = err_acc = 0.0
    for k in range(n):
        for s in range(n_sub):
            r = k * n_sub + s
            t = r * dt
            rel = plant_rates(y, PlantInput(u_applied, p, surface), dy)
            true_acc[0] = dy[V_T]  # drive accelerometer
            true_acc[1] = dy[V_T] + rel  # head accelerometer: ẍ_t + x̃̈_s
            _sample_sensors(t, true_acc, model, index, held, s == 0)
            if s == 0:
                # 1. measurements at t_k, under the input held over the last interval
                raw[0] = quantize(y[V_T], model.encoder_resolution) if model.enabled else y[V_T]
                raw[1] = held[0]
                raw[2] = held[1]
                if k == fault.start:
                    frozen[:] = raw
                if fault.kind != NO_FAULT and fault.start <= k < fault.end:
                    raw[fault.signal] = _inject(
                        fault.kind, raw[fault.signal], frozen[fault.signal], fault.magnitude,
                        k - fault.start,
                    )  # fmt: skip
                m[M_VEL] = raw[0]
                m[M_ACC] = raw[1]
                m[M_HEAD] = raw[2]
                m[M_CMD] = command[k]
                err_vel, err_acc = error_signals(
                    m[M_VEL], m[M_ACC] - offsets[0], c[CQ1], c[CQ2], c[CVTD], c[CATD],
                    p.alpha, p.T,
                )  # fmt: skip
                v_td, a_td = c[CVTD], c[CATD]
                # 2. controller, 3. hold
                u_k = controller_step(design, state, m, u_prev)
                u_applied = u_prev if run.delay else u_k
                u_prev = u_k
                out.samples[k, 0] = k * design.h
                out.samples[k, 1:5] = m
                out.samples[k, 5] = u_k
                flag = 1 if health[0].fault else 0
                rel = plant_rates(y, PlantInput(u_applied, p, surface), dy)
            if is_saved(r, last, run.save_every):
                write_row(out.rows[j], t, y, u_applied, dy[V_T], rel, (v_td, a_td),
                          (err_vel, err_acc))  # fmt: skip
                out.flags[j] = flag
                j += 1
            inp = PlantInput(u_applied, p, surface)
            rk_step(plant_rates, y, inp, dt, RK4, work, math.inf, N_PLANT)
        for i in range(N_PLANT):
            if not abs(y[i]) <= run.bound:
                return j, k
    rel = plant_rates(y, PlantInput(u_applied, p, surface), dy)
    write_row(out.rows[j], n * design.h, y, u_applied, dy[V_T], rel, (c[CVTD], c[CATD]),
              (err_vel, err_acc))  # fmt: skip
    out.flags[j] = flag
    return j + 1, -1


def fault_record(config: Config, rate: float) -> FaultRecord:
    """The injected fault of ``config`` in samples at ``rate`` samples/s.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> config = PRESETS["mems"].with_values("faults", kind="nan", start=1.5, duration=0.1)
    >>> fault_record(config, 1000.0)
    FaultRecord(kind=2, signal=2, start=1500, end=1600, magnitude=50.0)
    """
    f = config.faults
    k0 = round(f.start * rate)
    k1 = k0 + max(1, round(f.duration * rate))
    return FaultRecord(FAULT_CODES[f.kind], SIGNAL_CODES[f.signal], k0, k1, float(f.magnitude))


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

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> config = PRESETS["mems"].with_values("simulation", duration=1.2, window_start=1.0)
    >>> result = simulate_sampled(config)
    >>> result.samples.shape, result.data.shape
    ((1200, 6), (12001, 12))
    """
    d = design_discrete(config) if design is None else design
    n = max(1, round(config.simulation.duration / d.period))
    check_run(config)  # before the command (n samples) is built
    return run_design(config, d, speed_command(config, 1.0 / d.period, n), check_loop=check_loop)


def run_design(
    config: Config, d: DiscreteDesign, command: np.ndarray, *, check_loop: bool = True
) -> SimulationResult:
    """Simulate the plant of ``config`` under any discrete controller ``d``.

    Before the run: its cost (:func:`scanvib.sim.budget.check_run`), the plant's
    RK4 sub-step (:func:`scanvib.sim.preflight.substep_refusal`) and, for a design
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
        The controller: the paper's (:func:`scanvib.discrete.sampled.design_discrete`)
        or a baseline (:mod:`scanvib.discrete.baselines`).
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
    run = HybridRun(
        command=np.ascontiguousarray(command, dtype=np.float64),
        n_sub=substeps(d.period, sim.dt),
        bound=float(sim.divergence_bound),
        delay=bool(ctrl.delay),
        save_every=int(sim.save_every),
    )
    state = new_state(d)
    state.offsets[:] = sens.offsets
    out = HybridOutputs.allocate(run)
    p, fault = pack(config), fault_record(config, 1.0 / d.period)
    table = disturbance_table(config.surface)
    _rows, fail = hybrid_kernel(p, d.record(), sens, table, fault, run, state, out)
    if fail >= 0:
        raise diverged(fail * d.period)
    return SimulationResult(config=config, data=out.rows, fault=out.flags, samples=out.samples)
