"""Many runs at once: a parallel numba kernel over a table of parameter sets.

:func:`simulate_many` takes either a list of :class:`~scanvib.config.params.Config`
or a :class:`RunTable` (a base configuration plus columns of varied
``section.key`` values, the keys of ``--set``). Any field may vary from run
to run, including ``simulation.dt``, ``duration``, ``save_every`` and
``window_start``.

Each run is integrated by the same step (:func:`scanvib.sim.runge_kutta.rk_step`
with :data:`~scanvib.sim.runge_kutta.RK4`) as :func:`~scanvib.sim.simulate.simulate`,
and its output rows (:func:`scanvib.model.loop.is_saved`) go one at a time
through the same metric accumulator as
:func:`~scanvib.sim.metrics.compute_metrics`, so batch metrics equal single-run
metrics bit for bit. Trajectories are kept only when asked for; otherwise a
run needs a few kB of scratch plus the scan-window buffer of the detrended
peak-to-peak (see :mod:`scanvib.sim.metrics`).

A run that fails does not stop the batch: its metrics are NaN, its
``diverged_at`` is the time of the failure (s; 0 for a run refused or failed
before it starts), its ``reason`` a code of
:data:`scanvib.errors.REASON_NAMES` and its ``failure`` one line saying why
(empty for a run that finished). The reasons are those of a single run
(:func:`scanvib.sim.preflight.preflight` and the divergence bound): the kernel
screens each run in compiled code (:func:`scanvib.sim.preflight.screen_run`) and
hands any run the screen cannot decide with a clear margin to
:func:`~scanvib.sim.simulate.simulate`, so a batch fails exactly the runs that
single runs fail. Runs that :func:`~scanvib.sim.simulate.simulate` does not integrate with its
compiled kernel (:func:`~scanvib.sim.simulate.uses_rk4_kernel`; for now those with
``simulation.solver = "reference"``) go through ``simulate``, one at a time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numba
import numpy as np
from numba import njit, prange

from scanvib.config.params import Config
from scanvib.config.runs import RunTable
from scanvib.errors import (
    DIVERGED,
    OK,
    REASON_NAMES,
    RUNAWAY,
    UNSTABLE,
    ParameterError,
    RunRefusedError,
    SimulationError,
)
from scanvib.model.loop import (
    N_OUT,
    N_STATES,
    initial_state,
    is_saved,
    n_saved,
    output_row,
    pack_table,
    rhs,
)
from scanvib.sim.borrowing import borrow
from scanvib.sim.budget import check_run
from scanvib.sim.metrics import (
    METRIC_NAMES,
    N_ACC,
    N_METRICS,
    metrics_add,
    metrics_dict,
    metrics_finish,
    metrics_start,
)
from scanvib.sim.preflight import screen_run
from scanvib.sim.runge_kutta import RK4, rk_step
from scanvib.sim.simulate import run_table, simulate, uses_rk4_kernel

__all__ = ["BatchOutputs", "BatchResult", "BatchRuns", "RunTable", "run_arrays", "simulate_many"]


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
    """One run's scratch: RK4 work rows plus an output row, the metric accumulator, the
    scan window's (t, x̃_s) buffers."""

    work: np.ndarray
    acc: np.ndarray
    buf_t: np.ndarray
    buf_x: np.ndarray


@njit(cache=True)
def _run_core(
    y_: np.ndarray, p: Any, run: Any, scratch: _Scratch, traj_: np.ndarray, keep: bool,
    out_: np.ndarray,
) -> tuple[int, int]:  # fmt: skip
    """Integrate one run, streaming its rows into the metrics; (fail, rows)."""
    y, work, acc, out = borrow(y_), borrow(scratch.work), borrow(scratch.acc), borrow(out_)
    buf_t, buf_x, traj = borrow(scratch.buf_t), borrow(scratch.buf_x), borrow(traj_)
    n_steps, save_every, dt, bound = run.n_steps, run.save_every, run.dt, run.bound
    window_start, speed = run.window_start, p.speed
    rk, row = work[: RK4.b.size + 1], work[RK4.b.size + 1]
    metrics_start(acc)
    if keep:
        row = traj[0]
    output_row(0.0, y, p, row)
    metrics_add(acc, row, window_start, speed, buf_t, buf_x)
    j = 1
    for i in range(n_steps):
        if not rk_step(rhs, y, p, dt, RK4, rk, bound, N_STATES):
            out[:] = math.nan
            return i + 1, j
        if is_saved(i + 1, n_steps, save_every):
            if keep:
                row = traj[j]
            output_row((i + 1) * dt, y, p, row)
            metrics_add(acc, row, window_start, speed, buf_t, buf_x)
            j += 1
    metrics_finish(acc, speed, buf_t, buf_x, out)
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
    n = n_saved(run.n_steps, run.save_every)
    y = y0.copy()
    scratch = _Scratch(
        np.empty((RK4.b.size + 2, max(N_STATES, N_OUT))), np.empty(N_ACC), np.empty(n),
        np.empty(n),
    )  # fmt: skip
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
def _batch_parallel(runs: BatchRuns, out: BatchOutputs) -> None:
    """All runs, spread over numba's threads with ``prange``."""
    for r in prange(runs.params.shape[0]):
        _run_at(runs, out, r)


@njit(cache=True)
def _batch_serial(runs: BatchRuns, out: BatchOutputs) -> None:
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


@dataclass(frozen=True)
class BatchResult:
    """Metrics (and optionally trajectories) of a batch of runs.

    Attributes
    ----------
    metrics : numpy.ndarray
        Shape (N, 8), columns :data:`scanvib.sim.metrics.METRIC_NAMES`, SI units;
        NaN for an unsettled ``settling_time`` and for every metric of a
        diverged run.
    diverged_at : numpy.ndarray
        Shape (N,): time at which the run failed, in s (left the divergence
        bound; 0 for a run refused or failed before it started); NaN for runs
        that finished.
    trajectories : list of numpy.ndarray or None
        Output rows of each run (as :attr:`SimulationResult.data`, cut at the
        divergence; empty for a run that never started), when asked for.
    reason : numpy.ndarray
        Shape (N,) int8: why each run failed, a code of
        :data:`scanvib.errors.REASON_NAMES` (0: it finished).
    failure : tuple of str
        Why each run failed, one line each ("": it finished); the name of the
        reason, a colon, then the explanation.
    """

    metrics: np.ndarray
    diverged_at: np.ndarray
    trajectories: list[np.ndarray] | None = None
    reason: np.ndarray | None = None
    failure: tuple[str, ...] | None = None

    @property
    def failed(self) -> np.ndarray:
        """Shape (N,) bool: the runs that failed (for any reason)."""
        return np.isfinite(self.diverged_at)

    def __len__(self) -> int:
        return self.metrics.shape[0]

    def column(self, name: str) -> np.ndarray:
        """One metric for every run, or ``diverged_at``."""
        if name == "diverged_at":
            return self.diverged_at
        return self.metrics[:, METRIC_NAMES.index(name)]

    def run_metrics(self, i: int) -> dict[str, float | None]:
        """The metrics of run ``i``, as :func:`~scanvib.sim.metrics.compute_metrics` gives."""
        return metrics_dict(self.metrics[i])


def _as_configs(
    runs: Sequence[Config] | RunTable | tuple[Config, Mapping[str, Any]],
) -> list[Config]:
    if isinstance(runs, tuple) and len(runs) == 2 and isinstance(runs[0], Config):
        runs = RunTable(runs[0], runs[1])
    if isinstance(runs, RunTable):
        return runs.configs()
    configs = list(runs)
    for c in configs:
        if not isinstance(c, Config):
            raise ParameterError(f"simulate_many expects Config objects, got {type(c).__name__}")
    return configs


def simulate_many(
    runs: Sequence[Config] | RunTable | tuple[Config, Mapping[str, Any]],
    keep_trajectories: bool = False,
    *,
    parallel: bool = True,
    threads: int | None = None,
) -> BatchResult:
    """Simulate many parameter sets and return the metrics of each.

    Parameters
    ----------
    runs : sequence of Config, RunTable, or (Config, mapping)
        The runs: configurations, or a base configuration with columns of
        varied ``section.key`` values.
    keep_trajectories : bool
        Also return every run's output rows (memory grows with N × samples).
    parallel : bool
        Spread the runs over all cores with numba's ``prange`` (``False``:
        the calling thread only, as a Dask worker task wants).
    threads : int, optional
        Number of numba threads for this call (default: all).

    Returns
    -------
    BatchResult
        Metrics equal, bit for bit, to ``compute_metrics(simulate(config))``.

    Examples
    --------
    Three gains β of the paper's design, shortened, on the calling thread:

    >>> from scanvib.config.params import PRESETS
    >>> base = PRESETS["paper"].with_values("simulation", duration=1.5, window_start=1.0)
    >>> batch = simulate_many((base, {"controller.beta": [80.0, 160.0, 320.0]}), parallel=False)
    >>> len(batch), batch.metrics.shape, bool(batch.failed.any())
    (3, (3, 8), False)
    """
    configs = _as_configs(runs)
    n = len(configs)
    if n:
        heaviest = max(configs, key=lambda c: c.simulation.duration / c.simulation.dt)
        check_run(heaviest, runs=n, what=f"a batch of {n} runs")
    metrics = np.full((n, N_METRICS), math.nan)
    fail = np.full(n, -1, dtype=np.int64)
    rows = np.zeros(n, dtype=np.int64)
    why = np.zeros(n, dtype=np.int64)
    fast = [i for i, c in enumerate(configs) if uses_rk4_kernel(c)]
    runs_in = run_arrays([configs[i] for i in fast])
    sizes = [n_saved(int(r["n_steps"]), int(r["save_every"])) for r in runs_in.runs]
    offsets = np.zeros(len(fast) + 1, dtype=np.int64)
    if keep_trajectories:
        offsets[1:] = np.cumsum(sizes)
    out = BatchOutputs(
        metrics=np.empty((len(fast), N_METRICS)),
        fail=np.empty(len(fast), dtype=np.int64),
        rows=np.empty(len(fast), dtype=np.int64),
        reason=np.empty(len(fast), dtype=np.int64),
        traj=np.empty((max(int(offsets[-1]), 1), N_OUT)),
        offsets=offsets,
        keep=bool(keep_trajectories),
    )
    if fast and parallel:
        old_threads = numba.get_num_threads()
        old_chunk = numba.set_parallel_chunksize(1)  # dynamic: runs may differ in cost
        try:
            if threads is not None:
                numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
            _batch_parallel(runs_in, out)
        finally:
            numba.set_parallel_chunksize(old_chunk)
            numba.set_num_threads(old_threads)
    elif fast:
        _batch_serial(runs_in, out)
    fast_idx = np.array(fast, dtype=np.int64)
    metrics[fast_idx] = out.metrics
    fail[fast_idx] = out.fail
    rows[fast_idx] = out.rows
    why[fast_idx] = out.reason
    diverged = np.where(fail >= 0, fail * np.array([c.simulation.dt for c in configs]), math.nan)
    failure = [KERNEL_TEXT.get(int(w), "") for w in why]
    trajectories: list[np.ndarray | None] | None = [None] * n if keep_trajectories else None
    if trajectories is not None:
        for k, i in enumerate(fast):
            trajectories[i] = out.traj[offsets[k] : offsets[k] + rows[i]]
    for i, config in enumerate(configs):
        if not uses_rk4_kernel(config) or why[i] < 0:  # another path, or not screened
            why[i] = OK
            diverged[i] = math.nan
            _single_run(config, i, metrics, diverged, trajectories, why, failure)
    return BatchResult(
        metrics,
        diverged,
        trajectories,
        why.astype(np.int8),
        tuple(failure),  # type: ignore[arg-type]
    )


def _single_run(
    config: Config,
    i: int,
    metrics: np.ndarray,
    diverged: np.ndarray,
    trajectories: list[np.ndarray | None] | None,
    why: np.ndarray,
    failure: list[str],
) -> None:
    """Run ``i`` through :func:`simulate` (a path the batch kernel does not cover)."""
    from scanvib.sim.metrics import compute_metrics

    try:
        result = simulate(config)
    except (SimulationError, RunRefusedError) as exc:
        if isinstance(exc, SimulationError) and exc.time is None:
            raise  # not a failed run (e.g. a solver failure)
        diverged[i] = exc.time if isinstance(exc, SimulationError) else 0.0
        why[i] = getattr(exc, "reason", DIVERGED)
        failure[i] = f"{REASON_NAMES[why[i]]}: {exc}"
        metrics[i] = math.nan
        if trajectories is not None:
            trajectories[i] = np.empty((0, N_OUT))
        return
    values = compute_metrics(result)
    metrics[i] = [math.nan if values[k] is None else values[k] for k in METRIC_NAMES]
    if trajectories is not None:
        trajectories[i] = result.data
