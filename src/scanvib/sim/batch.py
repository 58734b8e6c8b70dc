"""Many runs at once: a parallel numba kernel over a table of parameter sets.

:func:`simulate_many` takes either a list of :class:`~scanvib.config.params.Config`
or a :class:`RunTable` (a base configuration plus columns of varied
``section.key`` values, the keys of ``--set``). Any field may vary from run
to run, including ``simulation.dt``, ``duration``, ``save_every`` and
``window_start``.

Each run is integrated by the same :func:`scanvib.sim.simulate.rk4_step` as
:func:`~scanvib.sim.simulate.simulate`, and its output rows go one at a time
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
from typing import Any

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
from scanvib.model.loop import N_OUT, N_PARAMS, N_STATES, initial_state, output_row, pack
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
from scanvib.sim.simulate import borrow, is_saved, n_saved, rk4_step, simulate, uses_rk4_kernel

__all__ = ["BatchResult", "RunTable", "run_arrays", "simulate_many"]


@njit(cache=True)
def _run_core(
    y_: np.ndarray,
    p_: np.ndarray,
    dt: float,
    n_steps: int,
    save_every: int,
    bound: float,
    window_start: float,
    speed: float,
    work_: np.ndarray,
    acc_: np.ndarray,
    buf_t_: np.ndarray,
    buf_x_: np.ndarray,
    traj_: np.ndarray,
    keep: bool,
    out_: np.ndarray,
) -> tuple[int, int]:
    """Integrate one run, streaming its rows into the metrics; (fail, rows)."""
    y, p, work, acc = borrow(y_), borrow(p_), borrow(work_), borrow(acc_)
    buf_t, buf_x, traj, out = borrow(buf_t_), borrow(buf_x_), borrow(traj_), borrow(out_)
    k1, k2, k3, k4, tmp, row = work[0], work[1], work[2], work[3], work[4], work[5]
    metrics_start(acc)
    if keep:
        row = traj[0]
    output_row(0.0, y, p, row)
    metrics_add(acc, row, window_start, speed, buf_t, buf_x)
    j = 1
    for i in range(n_steps):
        if not rk4_step(y, p, dt, k1, k2, k3, k4, tmp, bound):
            out[:] = math.nan
            return i + 1, j
        if is_saved(i, n_steps, save_every):
            if keep:
                row = traj[j]
            output_row((i + 1) * dt, y, p, row)
            metrics_add(acc, row, window_start, speed, buf_t, buf_x)
            j += 1
    metrics_finish(acc, speed, buf_t, buf_x, out)
    return -1, j


@njit(cache=True)
def _run_one(
    p: np.ndarray,
    y0: np.ndarray,
    dt: float,
    n_steps: int,
    save_every: int,
    bound: float,
    window_start: float,
    speed: float,
    traj: np.ndarray,
    keep: bool,
    out: np.ndarray,
) -> tuple[int, int, int]:
    """One run with its own scratch (the owners of the borrowed views); (fail, rows, reason).

    ``reason`` is :data:`~scanvib.sim.simulate.OK`, ``DIVERGED``, a pre-run failure
    of :func:`~scanvib.sim.preflight.screen_run` (then nothing is integrated, fail = 0),
    or -1: the screen could not decide, the caller runs it through ``simulate``.
    """
    verdict = screen_run(p, dt)
    if verdict != OK:
        out[:] = math.nan
        return 0, 0, verdict
    n = n_saved(n_steps, save_every)
    y = y0.copy()
    work = np.empty((6, max(N_STATES, N_OUT)))
    acc = np.empty(N_ACC)
    buf_t = np.empty(n)
    buf_x = np.empty(n)
    fail, rows = _run_core(
        y, p, dt, n_steps, save_every, bound, window_start, speed, work, acc, buf_t, buf_x,
        traj, keep, out,
    )  # fmt: skip
    return fail, rows, OK if fail < 0 else DIVERGED


@njit(parallel=True, cache=True)
def _batch_parallel(P, Y0, DT, NS, SE, BD, WS, SP, keep, OFF, TRAJ, M, FAIL, ROWS, WHY):
    """All runs, spread over numba's threads with ``prange``."""
    for r in prange(P.shape[0]):
        traj = TRAJ[OFF[r] : OFF[r + 1]]
        FAIL[r], ROWS[r], WHY[r] = _run_one(
            P[r], Y0[r], DT[r], NS[r], SE[r], BD[r], WS[r], SP[r], traj, keep, M[r]
        )


@njit(cache=True)
def _batch_serial(P, Y0, DT, NS, SE, BD, WS, SP, keep, OFF, TRAJ, M, FAIL, ROWS, WHY):
    """All runs on the calling thread (for Dask workers, which bring their own)."""
    for r in range(P.shape[0]):
        traj = TRAJ[OFF[r] : OFF[r + 1]]
        FAIL[r], ROWS[r], WHY[r] = _run_one(
            P[r], Y0[r], DT[r], NS[r], SE[r], BD[r], WS[r], SP[r], traj, keep, M[r]
        )


#: The one-line ``failure`` text of each reason a batch kernel can give by itself.
KERNEL_TEXT = {
    DIVERGED: "diverged: a state left simulation.divergence_bound or became NaN",
    UNSTABLE: "unstable: the closed loop is unstable (a closed-loop pole has Re p >= 0, as "
    "scanvib analyze reports), so the run would diverge",
    RUNAWAY: "runaway: with plant.ct_mt = 0 the passive input accelerates the drive without bound",
}


def run_arrays(configs: Sequence[Config]) -> dict[str, np.ndarray]:
    """The per-run inputs of the batch kernels, from configurations.

    Returns
    -------
    dict
        ``P`` (N, N_PARAMS) packed parameters, ``Y0`` (N, N_STATES) initial
        states, and per-run ``dt`` (s), ``n_steps``, ``save_every``,
        ``bound``, ``window_start`` (s) and ``speed`` (m/s).
    """
    n = len(configs)
    arrays = {
        "P": np.empty((n, N_PARAMS)),
        "Y0": np.empty((n, N_STATES)),
        "dt": np.empty(n),
        "n_steps": np.empty(n, dtype=np.int64),
        "save_every": np.empty(n, dtype=np.int64),
        "bound": np.empty(n),
        "window_start": np.empty(n),
        "speed": np.empty(n),
    }
    for i, config in enumerate(configs):
        sim = config.simulation
        p = pack(config)
        arrays["P"][i] = p
        arrays["Y0"][i] = initial_state(p)
        arrays["dt"][i] = sim.dt
        arrays["n_steps"][i] = sim.n_steps
        arrays["save_every"][i] = sim.save_every
        arrays["bound"][i] = sim.divergence_bound
        arrays["window_start"][i] = sim.window_start
        arrays["speed"][i] = config.reference.speed
    return arrays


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
    arr = run_arrays([configs[i] for i in fast])
    sizes = [
        n_saved(int(s), int(e)) for s, e in zip(arr["n_steps"], arr["save_every"], strict=True)
    ]
    offsets = np.zeros(len(fast) + 1, dtype=np.int64)
    if keep_trajectories:
        offsets[1:] = np.cumsum(sizes)
    traj = np.empty((max(int(offsets[-1]), 1), N_OUT))
    m_fast = np.empty((len(fast), N_METRICS))
    f_fast = np.empty(len(fast), dtype=np.int64)
    r_fast = np.empty(len(fast), dtype=np.int64)
    w_fast = np.empty(len(fast), dtype=np.int64)
    args = (arr["P"], arr["Y0"], arr["dt"], arr["n_steps"], arr["save_every"], arr["bound"])
    args += (arr["window_start"], arr["speed"], bool(keep_trajectories), offsets, traj)
    if fast and parallel:
        old_threads = numba.get_num_threads()
        old_chunk = numba.set_parallel_chunksize(1)  # dynamic: runs may differ in cost
        try:
            if threads is not None:
                numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
            _batch_parallel(*args, m_fast, f_fast, r_fast, w_fast)
        finally:
            numba.set_parallel_chunksize(old_chunk)
            numba.set_num_threads(old_threads)
    elif fast:
        _batch_serial(*args, m_fast, f_fast, r_fast, w_fast)
    fast_idx = np.array(fast, dtype=np.int64)
    metrics[fast_idx] = m_fast
    fail[fast_idx] = f_fast
    rows[fast_idx] = r_fast
    why[fast_idx] = w_fast
    diverged = np.where(fail >= 0, fail * np.array([c.simulation.dt for c in configs]), math.nan)
    failure = [KERNEL_TEXT.get(int(w), "") for w in why]
    trajectories: list[np.ndarray | None] | None = [None] * n if keep_trajectories else None
    if trajectories is not None:
        for k, i in enumerate(fast):
            trajectories[i] = traj[offsets[k] : offsets[k] + rows[i]]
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
