"""The continuous closed loop of many runs at once: a parallel RK4 kernel over parameter sets.

:func:`scanvib.sim.batch.simulate_many` hands its continuous runs
(``controller.sample_rate = 0``, ``solver = "rk4"``) here. Each run is
integrated by the same step (:func:`scanvib.sim.runge_kutta.rk_step` with
:data:`~scanvib.sim.runge_kutta.RK4`) as :func:`~scanvib.sim.simulate.simulate`,
and its output rows (:func:`scanvib.model.loop.is_saved`) go one at a time
through the same metric accumulator as
:func:`~scanvib.sim.metrics.compute_metrics`, so batch metrics equal
single-run metrics bit for bit. Trajectories are kept only when asked for;
otherwise a run needs a few kB of scratch.

The kernel screens each run in compiled code (:func:`scanvib.sim.preflight.screen_run`)
and marks any run the screen cannot decide with a clear margin (reason -1),
which the caller then runs through :func:`~scanvib.sim.simulate.simulate`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numba import njit, prange

from scanvib.config.params import Config
from scanvib.errors import DIVERGED, OK, RUNAWAY, UNSTABLE
from scanvib.model.loop import N_OUT, N_STATES, initial_state, is_saved, output_row, pack_table, rhs
from scanvib.sim.borrowing import borrow
from scanvib.sim.metrics import (
    N_ACC,
    Hull,
    make_window,
    metrics_add,
    metrics_finish,
    metrics_reserve,
    metrics_start,
    new_hull,
)
from scanvib.sim.preflight import screen_run
from scanvib.sim.runge_kutta import RK4, rk_step
from scanvib.sim.simulate import run_table

__all__ = [
    "KERNEL_TEXT",
    "BatchOutputs",
    "BatchRuns",
    "batch_parallel",
    "batch_serial",
    "run_arrays",
]


class BatchRuns(NamedTuple):
    """The per-run inputs of the batch kernels (:func:`run_arrays`).

    Attributes
    ----------
    params : numpy.ndarray
        Shape (N,), :data:`scanvib.model.loop.LOOP_DTYPE`: each run's loop parameters.
    runs : numpy.ndarray
        Shape (N,), :data:`scanvib.sim.simulate.RUN_DTYPE`: each run's stepping.
    y0 : numpy.ndarray
        Shape (N, N_STATES): each run's initial state.
    """

    params: np.ndarray
    runs: np.ndarray
    y0: np.ndarray


class BatchOutputs(NamedTuple):
    """What the batch kernels write, per run.

    Attributes
    ----------
    metrics : numpy.ndarray
        Shape (N, N_METRICS), columns :data:`scanvib.sim.metrics.METRIC_NAMES`.
    fail : numpy.ndarray
        Shape (N,) int64: -1, or the step at which the run left the bound (0: not started).
    rows : numpy.ndarray
        Shape (N,) int64: output rows the run produced.
    reason : numpy.ndarray
        Shape (N,) int64: a code of :data:`scanvib.errors.REASON_NAMES`, or -1
        (not screened: the caller runs it through ``simulate``).
    traj : numpy.ndarray
        The trajectories of all runs, one after the other (rows ``offsets[r]``
        to ``offsets[r+1]``), shape (total, N_OUT); kept only with ``keep``.
    offsets : numpy.ndarray
        Shape (N+1,) int64: where each run's rows start in ``traj``.
    keep : bool
        Write the trajectories.
    """

    metrics: np.ndarray
    fail: np.ndarray
    rows: np.ndarray
    reason: np.ndarray
    traj: np.ndarray
    offsets: np.ndarray
    keep: bool


class _Scratch(NamedTuple):
    """One run's scratch: RK4 work rows plus an output row, and the metric accumulator."""

    work: np.ndarray
    acc: np.ndarray
    hull: Hull


@njit(cache=True)
def _run_core(
    y_: np.ndarray, p: Any, run: Any, scratch: _Scratch, traj_: np.ndarray, keep: bool,
    out_: np.ndarray,
) -> tuple[int, int]:  # fmt: skip
    """Integrate one run, streaming its rows into the metrics; (fail, rows)."""
    y, work, acc, out = borrow(y_), borrow(scratch.work), borrow(scratch.acc), borrow(out_)
    traj = borrow(traj_)
    n_steps, save_every, dt, bound = run.n_steps, run.save_every, run.dt, run.bound
    win = make_window(run.window_start, n_steps * dt, p.speed)
    hull = Hull(borrow(scratch.hull.upper), borrow(scratch.hull.lower))  # a grown one is owned
    rk, row = work[: RK4.b.size + 1], work[RK4.b.size + 1]
    metrics_start(acc)
    if keep:
        row = traj[0]
    output_row(0.0, y, p, row)
    hull = metrics_reserve(acc, hull)
    metrics_add(acc, row, win, hull)
    j = 1
    for i in range(n_steps):
        if not rk_step(rhs, y, p, dt, RK4, rk, bound, N_STATES):
            out[:] = math.nan
            return i + 1, j
        if is_saved(i + 1, n_steps, save_every):
            if keep:
                row = traj[j]
            output_row((i + 1) * dt, y, p, row)
            hull = metrics_reserve(acc, hull)
            metrics_add(acc, row, win, hull)
            j += 1
    metrics_finish(acc, win, hull, out)
    return -1, j


@njit(cache=True)
def _run_one(
    p: Any, y0: np.ndarray, run: Any, traj: np.ndarray, keep: bool, out: np.ndarray
) -> tuple[int, int, int]:
    """One run with its own scratch (the owners of the borrowed views); (fail, rows, reason).

    ``reason`` is :data:`~scanvib.errors.OK`, ``DIVERGED``, a pre-run failure
    of :func:`~scanvib.sim.preflight.screen_run` (then nothing is integrated, fail = 0),
    or -1: the screen could not decide, the caller runs it through ``simulate``.
    """
    verdict = screen_run(p, run.dt)
    if verdict != OK:
        out[:] = math.nan
        return 0, 0, verdict
    y = y0.copy()
    scratch = _Scratch(
        np.empty((RK4.b.size + 2, max(N_STATES, N_OUT))), np.empty(N_ACC), new_hull()
    )
    fail, rows = _run_core(y, p, run, scratch, traj, keep, out)
    return fail, rows, OK if fail < 0 else DIVERGED


@njit(cache=True)
def _run_at(runs: BatchRuns, out: BatchOutputs, r: int) -> None:
    """Run ``r`` of the batch, from its records into its outputs.

    The batch kernels touch the records only here, in a function of its own:
    numba's ``prange`` loses writes to arrays reached through a NamedTuple in
    its body (numba issues #7135, #10338), not through a call.
    """
    traj = out.traj[out.offsets[r] : out.offsets[r + 1]]
    fail, rows, reason = _run_one(
        runs.params[r], runs.y0[r], runs.runs[r], traj, out.keep, out.metrics[r]
    )
    out.fail[r] = fail
    out.rows[r] = rows
    out.reason[r] = reason


@njit(parallel=True, cache=True)
def batch_parallel(runs: BatchRuns, out: BatchOutputs) -> None:
    """All runs, spread over numba's threads with ``prange``."""
    for r in prange(runs.params.shape[0]):
        _run_at(runs, out, r)


@njit(cache=True)
def batch_serial(runs: BatchRuns, out: BatchOutputs) -> None:
    """All runs on the calling thread (for Dask workers, which bring their own)."""
    for r in range(runs.params.shape[0]):
        _run_at(runs, out, r)


#: The one-line ``failure`` text of each reason a batch kernel can give by itself.
KERNEL_TEXT = {
    DIVERGED: "diverged: a state left simulation.divergence_bound or became NaN",
    UNSTABLE: "unstable: the closed loop is unstable (a closed-loop pole has Re p >= 0, as "
    "scanvib analyze reports), so the run would diverge",
    RUNAWAY: "runaway: with plant.ct_mt = 0 the passive input accelerates the drive without bound",
}


def run_arrays(configs: Sequence[Config]) -> BatchRuns:
    """The per-run inputs of the batch kernels, from configurations.

    Returns
    -------
    BatchRuns
        Each run's loop parameters (:func:`scanvib.model.loop.pack_table`),
        stepping (:func:`scanvib.sim.simulate.run_table`) and initial state.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> runs = run_arrays([PRESETS["paper"], PRESETS["paper"].with_values("controller", beta=80.0)])
    >>> runs.params["beta"], runs.runs["n_steps"], runs.y0.shape
    (array([160.,  80.]), array([30000, 30000]), (2, 9))
    """
    params = pack_table(configs)
    y0 = np.array([initial_state(p) for p in params]).reshape(len(configs), N_STATES)
    return BatchRuns(params, run_table(configs), y0)
