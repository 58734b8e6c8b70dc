"""The prepared runs of a sampled batch as a few stacked arrays, and each run read back from them.

The batch kernel of :mod:`scanvib.sim.rig_batch` takes its runs as arrays, one
row per run, rather than as a list of records: a numba typed list would be
compiled afresh in every process for its element type (about 1.5 s of start-up),
while arrays go straight into the cached kernel. :func:`stack_cases` stacks
the records of each run (:class:`~scanvib.sim.rig_loop.HybridCase`, built by
:func:`scanvib.sim.hybrid.hybrid_case` exactly as for a single run);
:func:`case_at` gives run ``r``'s record back inside the kernel, as views of
its rows, so the kernel runs every run on the very records a single run uses.

Fields of varying length (a plate's table, a shaper's taps, a kept
trajectory) are concatenated, with offsets; runs on the same plate share its
table.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numba import njit

from scanvib.discrete.controller import HEALTH_DTYPE, ControllerState
from scanvib.discrete.sampled import DesignRecord
from scanvib.model.loop import N_OUT
from scanvib.rig.scan import CommandSpec
from scanvib.rig.sensors import ACCEL_DTYPE, SensorModel
from scanvib.rig.surface import SurfaceTable
from scanvib.sim.metrics import N_METRICS, MetricWindow
from scanvib.sim.rig_loop import FaultRecord, HybridCase, HybridOutputs, HybridRun

__all__ = ["SampledOutputs", "SampledTables", "case_at", "outputs_at", "stack_cases"]

_DESIGN = np.dtype(
    [("h", "f8"), ("u_max", "f8"), ("rate_max", "f8"), ("spike", "f8"), ("initial_u", "f8"),
     ("stuck", "i8"), ("recover", "i8"), ("anti_windup", "?"), ("monitor", "?")],
    align=True,
)  # fmt: skip
_SENSORS = np.dtype([("enabled", "?"), ("encoder_resolution", "f8")], align=True)
_FAULT = np.dtype(
    [("kind", "i8"), ("signal", "i8"), ("start", "i8"), ("end", "i8"), ("magnitude", "f8")],
    align=True,
)
_COMMAND = np.dtype(
    [("rate", "f8"), ("speed", "f8"), ("raster", "?"), ("n_seg", "i8"), ("lines", "i8")],
    align=True,
)
_RUN = np.dtype(
    [("n", "i8"), ("n_sub", "i8"), ("bound", "f8"), ("delay", "?"), ("save_every", "i8")],
    align=True,
)


class SampledTables(NamedTuple):
    """Every run's records, one row per run (``plate_*`` and ``taps_*`` concatenated).

    Attributes
    ----------
    params : numpy.ndarray
        (N,) loop parameters (:data:`scanvib.model.loop.LOOP_DTYPE`).
    Ad, Bd, Cu, Du, Fu, clip : numpy.ndarray
        The designs' arrays, stacked: (N, 6, 6), (N, 6, 4), (N, 6), (N, 4), (N, 6), (N, 2).
    design : numpy.ndarray
        (N,) the designs' scalars.
    sensors, accel, keys, sigma, offsets : numpy.ndarray
        The sensors: (N,) scalars, (N, 2) accelerometer constants, noise keys
        (uint64), noise standard deviations and calibrated offsets.
    plate : numpy.ndarray
        (N,) int64: the plate of each run, an index into the next four.
    plate_x0, plate_dx, plate_offset, plate_accel : numpy.ndarray
        Each plate's first point and spacing (P,), where its table starts
        (P + 1,) in the concatenated tables (M,).
    fault : numpy.ndarray
        (N,) injected faults.
    command, seg_dur, seg_speed : numpy.ndarray
        (N,) command scalars, (N, 4) raster segments.
    taps_offset, lags, weights : numpy.ndarray
        Where each run's shaper taps start (N + 1,), the concatenated taps.
    run : numpy.ndarray
        (N,) stepping of each run.
    c0, health, work : numpy.ndarray
        Controller state at reset (N, 6), fault monitors (N,) and scratch (N, 10).
    """

    params: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    Cu: np.ndarray
    Du: np.ndarray
    Fu: np.ndarray
    clip: np.ndarray
    design: np.ndarray
    sensors: np.ndarray
    accel: np.ndarray
    keys: np.ndarray
    sigma: np.ndarray
    offsets: np.ndarray
    plate: np.ndarray
    plate_x0: np.ndarray
    plate_dx: np.ndarray
    plate_offset: np.ndarray
    plate_accel: np.ndarray
    fault: np.ndarray
    command: np.ndarray
    seg_dur: np.ndarray
    seg_speed: np.ndarray
    taps_offset: np.ndarray
    lags: np.ndarray
    weights: np.ndarray
    run: np.ndarray
    c0: np.ndarray
    health: np.ndarray
    work: np.ndarray


class SampledOutputs(NamedTuple):
    """Where every run writes (:func:`outputs_at`).

    Attributes
    ----------
    metrics : numpy.ndarray
        (N, N_METRICS).
    rows, flags : numpy.ndarray
        Every kept trajectory, one after the other: (T, N_OUT) and (T,) int8
        (T = 0 when none is kept).
    rows_offset : numpy.ndarray
        (N + 1,) where each run's rows start.
    window : numpy.ndarray
        (N, 4): each run's metric window (start, tail start, speed, distance).
    """

    metrics: np.ndarray
    rows: np.ndarray
    flags: np.ndarray
    rows_offset: np.ndarray
    window: np.ndarray


def _stack(values: Sequence[object], dtype: np.dtype | None = None) -> np.ndarray:
    return np.ascontiguousarray(np.array(values, dtype=dtype))


def _records(rows: Sequence[tuple[object, ...]], dtype: np.dtype) -> np.ndarray:
    table = np.zeros(len(rows), dtype)
    for i, row in enumerate(rows):
        table[i] = row
    return table


def stack_cases(
    cases: Sequence[HybridCase],
    plates: Sequence[SurfaceTable],
    plate_of: Sequence[int],
    windows: Sequence[MetricWindow],
    kept: Sequence[int],
) -> tuple[SampledTables, SampledOutputs]:
    """The records of prepared runs as tables, and their output buffers.

    Run i runs on ``plates[plate_of[i]]``, is measured over ``windows[i]`` and
    keeps ``kept[i]`` output rows (0: metrics only).
    """
    d = [c.design for c in cases]
    s = [c.sensors for c in cases]
    cm = [c.command for c in cases]
    taps = np.zeros(len(cases) + 1, dtype=np.int64)
    taps[1:] = np.cumsum([c.lags.size for c in cm])
    starts = np.zeros(len(plates) + 1, dtype=np.int64)
    starts[1:] = np.cumsum([p.accel.size for p in plates])
    rows_at = np.zeros(len(cases) + 1, dtype=np.int64)
    rows_at[1:] = np.cumsum(kept)
    tables = SampledTables(
        params=np.concatenate([c.params for c in cases]),
        Ad=_stack([x.Ad for x in d]), Bd=_stack([x.Bd for x in d]),
        Cu=_stack([x.Cu for x in d]), Du=_stack([x.Du for x in d]),
        Fu=_stack([x.Fu for x in d]), clip=_stack([x.clip for x in d]),
        design=_records([(x.h, x.u_max, x.rate_max, x.spike, x.initial_u, x.stuck, x.recover,
                          x.anti_windup, x.monitor) for x in d], _DESIGN),
        sensors=_records([(x.enabled, x.encoder_resolution) for x in s], _SENSORS),
        accel=_stack([x.accel for x in s], ACCEL_DTYPE),
        keys=_stack([x.keys for x in s], np.uint64), sigma=_stack([x.sigma for x in s]),
        offsets=_stack([c.state.offsets for c in cases]),
        plate=_stack(plate_of, np.int64),
        plate_x0=_stack([p.x0 for p in plates]), plate_dx=_stack([p.dx for p in plates]),
        plate_offset=starts, plate_accel=np.concatenate([p.accel for p in plates]),
        fault=_records([tuple(c.fault) for c in cases], _FAULT),
        command=_records([(x.rate, x.speed, x.raster, x.n_seg, x.lines) for x in cm], _COMMAND),
        seg_dur=_stack([x.seg_dur for x in cm]), seg_speed=_stack([x.seg_speed for x in cm]),
        taps_offset=taps,
        lags=np.concatenate([np.zeros(0, np.int64), *[x.lags for x in cm]]),
        weights=np.concatenate([np.zeros(0), *[x.weights for x in cm]]),
        run=_records([tuple(c.run) for c in cases], _RUN),
        c0=_stack([c.state.c for c in cases]),
        health=np.zeros(len(cases), HEALTH_DTYPE),
        work=np.zeros((len(cases), cases[0].state.work.size)),
    )  # fmt: skip
    outs = SampledOutputs(
        metrics=np.full((len(cases), N_METRICS), np.nan),
        rows=np.empty((int(rows_at[-1]), N_OUT)),
        flags=np.zeros(int(rows_at[-1]), dtype=np.int8),
        rows_offset=rows_at,
        window=_stack([tuple(w) for w in windows]),
    )
    return tables, outs


@njit(cache=True)
def case_at(t: SampledTables, r: int) -> HybridCase:
    """Run ``r``'s records, as views of its rows (its controller state starts from ``c0``)."""
    ds = t.design[r]
    design = DesignRecord(
        t.Ad[r], t.Bd[r], t.Cu[r], t.Du[r], t.Fu[r], t.clip[r], ds.h, ds.u_max, ds.rate_max,
        ds.spike, ds.initial_u, ds.stuck, ds.recover, ds.anti_windup, ds.monitor,
    )  # fmt: skip
    ss = t.sensors[r]
    sensors = SensorModel(
        ss.enabled, t.accel[r], t.keys[r], t.sigma[r], ss.encoder_resolution, t.offsets[r]
    )
    k = t.plate[r]
    table = t.plate_accel[t.plate_offset[k] : t.plate_offset[k + 1]]
    surface = SurfaceTable(t.plate_x0[k], t.plate_dx[k], table, table)
    f = t.fault[r]
    fault = FaultRecord(f.kind, f.signal, f.start, f.end, f.magnitude)
    cs = t.command[r]
    a, b = t.taps_offset[r], t.taps_offset[r + 1]
    command = CommandSpec(
        np.empty(0), cs.rate, cs.speed, cs.raster, t.seg_dur[r], t.seg_speed[r], cs.n_seg,
        cs.lines, t.lags[a:b], t.weights[a:b],
    )  # fmt: skip
    rs = t.run[r]
    run = HybridRun(rs.n, rs.n_sub, rs.bound, rs.delay, rs.save_every)
    state = ControllerState(t.c0[r], t.health[r : r + 1], t.offsets[r], t.work[r])
    return HybridCase(t.params[r : r + 1], design, sensors, surface, fault, command, run, state)


@njit(cache=True)
def outputs_at(o: SampledOutputs, r: int) -> HybridOutputs:
    """Run ``r``'s outputs: its metric row and, if kept, its slice of the rows."""
    a, b = o.rows_offset[r], o.rows_offset[r + 1]
    w = o.window[r]
    samples = np.zeros((0, 6))
    return HybridOutputs(o.rows[a:b], o.flags[a:b], samples, o.metrics[r],
                         MetricWindow(w[0], w[1], w[2], w[3]))  # fmt: skip
