"""Continuous plant, sampled controller: the compiled rig loop (the hybrid kernel).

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
(:class:`HybridOutputs`). :mod:`scanvib.sim.hybrid` prepares the records of a
run (:func:`scanvib.sim.hybrid.hybrid_case`) and runs it.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from scanvib.discrete.controller import ControllerState, controller_step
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
)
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
    write_row,
)
from scanvib.model.plant import drive_acceleration, relative_acceleration
from scanvib.rig.scan import CommandSpec, command_at, command_scratch
from scanvib.rig.sensors import SensorModel, accel_noise, quantize, read_accelerometer
from scanvib.rig.surface import SurfaceTable, lookup
from scanvib.sim.borrowing import borrow
from scanvib.sim.metrics import (
    N_ACC,
    Hull,
    MetricWindow,
    metrics_add,
    metrics_finish,
    metrics_reserve,
    metrics_start,
    new_hull,
)
from scanvib.sim.runge_kutta import RK4, rk_step, scratch

__all__ = [
    "FAULT_CODES",
    "N_PLANT",
    "SAMPLE_COLUMNS",
    "SIGNAL_CODES",
    "FaultRecord",
    "HybridCase",
    "HybridOutputs",
    "HybridRun",
    "PlantInput",
    "hybrid_kernel",
    "plant_rates",
    "run_case",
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
    n : int
        Controller samples (the run covers n·h).
    n_sub : int
        RK4 sub-steps per sample.
    bound : float
        Divergence bound on |state|.
    delay : bool
        Apply u[k-1] over [t_k, t_k+1) instead of u[k].
    save_every : int
        Keep every n-th sub-step row (and the last).
    """

    n: int
    n_sub: int
    bound: float
    delay: bool
    save_every: int


class HybridOutputs(NamedTuple):
    """What the hybrid kernel writes (:meth:`allocate`); an empty buffer is not written.

    Attributes
    ----------
    rows : numpy.ndarray
        The kept output rows, shape (n_saved, N_OUT), columns
        :data:`scanvib.model.loop.COLUMNS`; shape (0, N_OUT): not kept.
    flags : numpy.ndarray
        1 where the controller's fault fallback was active, per kept row (int8).
    samples : numpy.ndarray
        Per controller sample: the raw readings the controller got and its
        output, columns :data:`SAMPLE_COLUMNS`, shape (n, 6); (0, 6): not kept.
    metrics : numpy.ndarray
        Shape (N_METRICS,): the run's metrics (:mod:`scanvib.sim.metrics`),
        accumulated over the kept rows as they are made; shape (0,): none.
    window : MetricWindow
        The scan window of the metrics.
    """

    rows: np.ndarray
    flags: np.ndarray
    samples: np.ndarray
    metrics: np.ndarray
    window: MetricWindow

    @classmethod
    def allocate(cls, run: HybridRun, window: MetricWindow) -> HybridOutputs:
        """Buffers for a single run: every kept sub-step row and every sample, no metrics
        (:func:`scanvib.sim.metrics.compute_metrics` takes them from the rows; a batch
        builds its own outputs, :func:`scanvib.sim.rig_tables.outputs_at`)."""
        kept = n_saved(run.n * run.n_sub, run.save_every)
        return cls(
            np.empty((kept, N_OUT)), np.zeros(kept, dtype=np.int8), np.zeros((run.n, 6)),
            np.empty(0), window,
        )  # fmt: skip


@njit(cache=True, inline="always")  # hot: five calls per sub-step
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


@njit(cache=True, inline="always")  # hot: once per sub-step
def _sample_sensors(
    t: float, true_acc: np.ndarray, model: SensorModel, index: np.ndarray, held: np.ndarray,
    at_sample: bool,
) -> None:  # fmt: skip
    """Update each accelerometer's held reading if one of its samples is due.

    Sample j of a sensor with its own period falls at j·period; computing that
    time afresh (not by adding periods) keeps its clock from drifting against
    the controller's over long runs.
    """
    for i in range(2):
        a = model.accel[i]
        period = a.period
        due = at_sample if period == 0.0 else t >= (index[i] - 1e-9) * period
        if not due:
            continue
        if model.enabled:
            held[i] = read_accelerometer(
                true_acc[i], accel_noise(model, i, index[i]), a.bias, a.scale, a.lsb,
                a.full_range,
            )  # fmt: skip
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


class _Work(NamedTuple):
    """The scratch of one hybrid run (allocated by :func:`hybrid_kernel`, borrowed by its loop)."""

    raw: np.ndarray
    frozen: np.ndarray
    m: np.ndarray
    y: np.ndarray
    rk: np.ndarray
    true_acc: np.ndarray
    held: np.ndarray
    index: np.ndarray
    command: np.ndarray
    row: np.ndarray
    acc: np.ndarray
    hull: Hull


@njit(cache=True, inline="always")
def _keep_row(out: HybridOutputs, j: int, scratch_row: np.ndarray) -> np.ndarray:
    """Where kept row ``j`` goes: ``out.rows[j]``, or a scratch row when rows are not kept."""
    return out.rows[j] if out.rows.shape[0] > 0 else scratch_row


@njit(cache=True)
def hybrid_kernel(
    p: Any, design: DesignRecord, model: SensorModel, surface: SurfaceTable, fault: FaultRecord,
    cmd: CommandSpec, run: HybridRun, state: ControllerState, out: HybridOutputs,
) -> tuple[int, int]:  # fmt: skip
    """Simulate ``run.n`` controller samples of the hybrid loop.

    Parameters
    ----------
    p : numpy.void
        Loop parameters (:func:`scanvib.model.loop.pack`).
    design : DesignRecord
        The discrete controller (:meth:`scanvib.discrete.sampled.DiscreteDesign.record`).
    model : SensorModel
        The sensors (:func:`scanvib.rig.sensors.build`); their noise is drawn
        sample by sample from the model's seeded streams.
    surface : SurfaceTable
        The plate's disturbance table.
    fault : FaultRecord
        The injected fault (:func:`fault_record`).
    cmd : CommandSpec
        The speed command, generated sample by sample (:func:`scanvib.rig.scan.command_spec`).
    run : HybridRun
        Samples, sub-steps, divergence bound, delay, output stride.
    state : ControllerState
        The controller's state at reset (:func:`scanvib.discrete.controller.new_state`;
        its offsets are the sensors' calibration); updated.
    out : HybridOutputs
        Filled: the kept rows and their flags, every sample, the metrics
        (each only if its buffer is not empty).

    Returns
    -------
    rows : int
        Rows made (kept in ``out.rows`` if it is not empty).
    fail : int
        -1 on success, else the sample index at which the state left the bound.
    """
    work = _Work(
        raw=np.zeros(3), frozen=np.zeros(3), m=np.zeros(N_MEAS), y=np.zeros(N_PLANT),
        rk=scratch(RK4, N_PLANT), true_acc=np.zeros(2), held=np.zeros(2),
        index=np.zeros(2, dtype=np.int64), command=command_scratch(cmd), row=np.empty(N_OUT),
        acc=np.zeros(N_ACC), hull=new_hull(),
    )  # fmt: skip
    return _hybrid_core(p, design, model, surface, fault, cmd, run, state, out, work)


@njit(cache=True)
def _hybrid_core(
    p: Any, design_: DesignRecord, model_: SensorModel, surface_: SurfaceTable,
    fault: FaultRecord, cmd_: CommandSpec, run: HybridRun, state_: ControllerState,
    out_: HybridOutputs, work: _Work,
) -> tuple[int, int]:  # fmt: skip
    """The loop of :func:`hybrid_kernel` on borrowed views of its arrays (no reference counting
    in the hot loop; :mod:`scanvib.sim.borrowing`)."""
    design = DesignRecord(
        borrow(design_.Ad), borrow(design_.Bd), borrow(design_.Cu), borrow(design_.Du),
        borrow(design_.Fu), borrow(design_.clip), design_.h, design_.u_max, design_.rate_max,
        design_.spike, design_.initial_u, design_.stuck, design_.recover, design_.anti_windup,
        design_.monitor,
    )  # fmt: skip
    model = SensorModel(
        model_.enabled, borrow(model_.accel), borrow(model_.keys), borrow(model_.sigma),
        model_.encoder_resolution, borrow(model_.offsets),
    )  # fmt: skip
    surface = SurfaceTable(
        surface_.x0, surface_.dx, borrow(surface_.accel), borrow(surface_.height)
    )
    cmd = CommandSpec(
        borrow(cmd_.given), cmd_.rate, cmd_.speed, cmd_.raster, borrow(cmd_.seg_dur),
        borrow(cmd_.seg_speed), cmd_.n_seg, cmd_.lines, borrow(cmd_.lags), borrow(cmd_.weights),
    )  # fmt: skip
    c, offsets, health = borrow(state_.c), borrow(state_.offsets), borrow(state_.health)
    state = ControllerState(c, health, offsets, borrow(state_.work))
    out = HybridOutputs(
        borrow(out_.rows), borrow(out_.flags), borrow(out_.samples), borrow(out_.metrics),
        out_.window,
    )  # fmt: skip
    raw, frozen, m, y = borrow(work.raw), borrow(work.frozen), borrow(work.m), borrow(work.y)
    rk, true_acc = borrow(work.rk), borrow(work.true_acc)
    dy = rk[0]  # f(y) at the sub-step's start: the first RK stage, evaluated once
    held, index, cmd_scratch = borrow(work.held), borrow(work.index), borrow(work.command)
    scratch_row, acc = borrow(work.row), borrow(work.acc)
    n, n_sub = run.n, run.n_sub
    measure = out.metrics.shape[0] > 0
    samples = out.samples.shape[0] > 0
    hull = Hull(borrow(work.hull.upper), borrow(work.hull.lower))  # a grown hull is owned
    metrics_start(acc)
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
                m[M_CMD] = command_at(cmd, k, cmd_scratch)
                err_vel, err_acc = error_signals(
                    m[M_VEL], m[M_ACC] - offsets[0], c[CQ1], c[CQ2], c[CVTD], c[CATD],
                    p.alpha, p.T,
                )  # fmt: skip
                v_td, a_td = c[CVTD], c[CATD]
                # 2. controller, 3. hold
                u_k = controller_step(design, state, m, u_prev)
                u_applied = u_prev if run.delay else u_k
                u_prev = u_k
                if samples:
                    out.samples[k, 0] = k * design.h
                    out.samples[k, 1:5] = m
                    out.samples[k, 5] = u_k
                flag = 1 if health[0].fault else 0
                rel = plant_rates(y, PlantInput(u_applied, p, surface), dy)
            if is_saved(r, last, run.save_every):
                row = _keep_row(out, j, scratch_row)
                write_row(row, t, y, u_applied, dy[V_T], rel, (v_td, a_td), (err_vel, err_acc))
                if out.flags.shape[0] > 0:
                    out.flags[j] = flag
                if measure:
                    hull = metrics_reserve(acc, hull)
                    metrics_add(acc, row, out.window, hull)
                j += 1
            inp = PlantInput(u_applied, p, surface)
            rk_step(plant_rates, y, inp, dt, RK4, rk, math.inf, N_PLANT, True)
        for i in range(N_PLANT):
            if not abs(y[i]) <= run.bound:
                if measure:
                    out.metrics[:] = math.nan
                return j, k
    rel = plant_rates(y, PlantInput(u_applied, p, surface), dy)
    row = _keep_row(out, j, scratch_row)
    write_row(row, n * design.h, y, u_applied, dy[V_T], rel, (c[CVTD], c[CATD]),
              (err_vel, err_acc))  # fmt: skip
    if out.flags.shape[0] > 0:
        out.flags[j] = flag
    if measure:
        hull = metrics_reserve(acc, hull)
        metrics_add(acc, row, out.window, hull)
        metrics_finish(acc, out.window, hull, out.metrics)
    return j + 1, -1


class HybridCase(NamedTuple):
    """Everything :func:`hybrid_kernel` takes for one run except its outputs (:func:`hybrid_case`).

    Attributes
    ----------
    params : numpy.ndarray
        Shape (1,): the loop parameters (:func:`scanvib.model.loop.pack_table`; a
        table, not a record, so that a numba list can hold the case).
    design : DesignRecord
        The controller.
    sensors : SensorModel
        The sensors, calibrated.
    surface : SurfaceTable
        The plate.
    fault : FaultRecord
        The injected fault.
    command : CommandSpec
        The speed command.
    run : HybridRun
        Samples, sub-steps, bound, delay, output stride.
    state : ControllerState
        The controller's state at reset, with the calibration's offsets.
    """

    params: np.ndarray
    design: DesignRecord
    sensors: SensorModel
    surface: SurfaceTable
    fault: FaultRecord
    command: CommandSpec
    run: HybridRun
    state: ControllerState


@njit(cache=True)
def run_case(case: HybridCase, out: HybridOutputs) -> tuple[int, int]:
    """:func:`hybrid_kernel` on a prepared case; (rows, fail)."""
    return hybrid_kernel(
        case.params[0], case.design, case.sensors, case.surface, case.fault, case.command,
        case.run, case.state, out,
    )  # fmt: skip
