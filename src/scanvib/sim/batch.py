"""Many runs at once: a parallel numba kernel over a table of parameter sets.

:func:`simulate_many` takes either a list of :class:`~scanvib.config.params.Config`
or a :class:`RunTable` (a base configuration plus columns of varied
``section.key`` values, the keys of ``--set``). Any field may vary from run
to run, including ``simulation.dt``, ``duration``, ``save_every`` and
``window_start``.

Two parallel ``prange`` kernels do the work, one per kind of loop, and each
streams every run's output rows into its metrics without keeping the
trajectory (unless asked), so a batch needs a few kB per run whatever the
runs' length:

- continuous runs (``controller.sample_rate = 0``): the RK4 kernel of
  :mod:`scanvib.sim.ode_batch`;
- sampled runs (a sample rate, or a design given): the rig loop of
  :mod:`scanvib.sim.rig_batch`, with sensors, plate, actuator limits, raster
  jobs, faults, input shapers and seeded sensor noise drawn in the kernel.

Each run gives the same bits as its single run
(:func:`~scanvib.sim.simulate.simulate`, or :func:`scanvib.sim.hybrid.run_design`
for a run with a design of its own) followed by
:func:`~scanvib.sim.metrics.compute_metrics`.

A run that fails does not stop the batch: its metrics are NaN, its
``diverged_at`` is the time of the failure (s; 0 for a run refused or failed
before it starts), its ``reason`` a code of
:data:`scanvib.errors.REASON_NAMES` and its ``failure`` one line saying why
(empty for a run that finished). The reasons are those of a single run
(:func:`scanvib.sim.preflight.preflight` and the divergence bound): the kernel
screens each run in compiled code (:func:`scanvib.sim.preflight.screen_run`) and
hands any run the screen cannot decide with a clear margin to
:func:`~scanvib.sim.simulate.simulate`, so a batch fails exactly the runs that
single runs fail. Continuous runs with ``simulation.solver = "reference"``
(:func:`~scanvib.sim.simulate.uses_rk4_kernel`) go through ``simulate``, one at a time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from scanvib.config.params import Config
from scanvib.config.runs import RunTable
from scanvib.discrete.sampled import DiscreteDesign
from scanvib.discrete.shapers import Shaper
from scanvib.errors import (
    DIVERGED,
    REASON_NAMES,
    ParameterError,
    RunRefusedError,
    SimulationError,
)
from scanvib.model.loop import (
    N_OUT,
    n_saved,
)
from scanvib.sim.budget import check_run
from scanvib.sim.metrics import (
    METRIC_NAMES,
    N_METRICS,
    metrics_dict,
)
from scanvib.sim.ode_batch import (
    KERNEL_TEXT,
    BatchOutputs,
    BatchRuns,
    batch_parallel,
    batch_serial,
    run_arrays,
)
from scanvib.sim.rig_batch import failure_time, is_sampled, prepare_sampled, run_sampled
from scanvib.sim.simulate import simulate, uses_rk4_kernel

__all__ = ["BatchOutputs", "BatchResult", "BatchRuns", "RunTable", "run_arrays", "simulate_many"]


@dataclass(frozen=True)
class BatchResult:
    """Metrics (and optionally trajectories) of a batch of runs.

    Attributes
    ----------
    metrics : numpy.ndarray
        Shape (N, N_METRICS), columns :data:`scanvib.sim.metrics.METRIC_NAMES`, SI units;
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
    designs: Sequence[DiscreteDesign | None] | None = None,
    shapers: Sequence[Shaper | None] | None = None,
    parallel: bool = True,
    threads: int | None = None,
) -> BatchResult:
    """Simulate many parameter sets and return the metrics of each.

    Continuous runs go through the parallel RK4 kernel of this module, sampled
    runs (``controller.sample_rate > 0``, or a design given) through the
    parallel rig-loop kernel (:mod:`scanvib.sim.rig_batch`); both stream each
    run's rows into its metrics and keep no trajectory unless asked.

    Parameters
    ----------
    runs : sequence of Config, RunTable, or (Config, mapping)
        The runs: configurations, or a base configuration with columns of
        varied ``section.key`` values.
    keep_trajectories : bool
        Also return every run's output rows (memory grows with N × samples).
    designs : sequence of DiscreteDesign or None, optional
        One per run: a controller to run the run's plant under, sampled at its
        period, as :func:`scanvib.sim.hybrid.run_design` does (e.g. a design
        made on a nominal plant, or a baseline); None: the run's own controller.
    shapers : sequence of Shaper or None, optional
        One per run: an input shaper on the speed command of a sampled run
        (from standstill, :meth:`scanvib.discrete.shapers.Shaper.taps`).
    parallel : bool
        Spread the runs over all cores with numba's ``prange`` (``False``:
        the calling thread only, as a Dask worker task wants).
    threads : int, optional
        Number of numba threads for this call (default: all).

    Returns
    -------
    BatchResult
        Metrics equal, bit for bit, to ``compute_metrics(simulate(config))``
        (``run_design(config, design)`` for a run with a design).

    Examples
    --------
    Three gains β of the paper's design, shortened, on the calling thread:

    >>> from scanvib.config.params import PRESETS
    >>> base = PRESETS["paper"].with_values("simulation", duration=1.5, window_start=1.0)
    >>> batch = simulate_many((base, {"controller.beta": [80.0, 160.0, 320.0]}), parallel=False)
    >>> len(batch), batch.metrics.shape, bool(batch.failed.any())
    (3, (3, 14), False)
    """
    configs = _as_configs(runs)
    n = len(configs)
    own = _per_run("designs", designs, n)
    shaped = _per_run("shapers", shapers, n)
    for i, shaper in enumerate(shaped):
        if shaper is not None and not is_sampled(configs[i], own[i]):
            raise ParameterError(
                f"shapers[{i}] is set for a continuous run; allowed: an input shaper on a "
                "sampled run (controller.sample_rate > 0, or a design given)"
            )
    if n:
        heaviest = max(configs, key=lambda c: c.simulation.duration / c.simulation.dt)
        check_run(heaviest, runs=n, what=f"a batch of {n} runs", trajectory=keep_trajectories)
    metrics = np.full((n, N_METRICS), math.nan)
    diverged = np.full(n, math.nan)
    why = np.zeros(n, dtype=np.int64)
    failure = [""] * n
    trajectories: list[np.ndarray | None] | None = [None] * n if keep_trajectories else None
    kind = [is_sampled(c, d) for c, d in zip(configs, own, strict=True)]
    sampled = [i for i in range(n) if kind[i]]
    fast = [i for i in range(n) if not kind[i] and uses_rk4_kernel(configs[i])]
    old_threads = numba.get_num_threads()
    try:
        if threads is not None:
            numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
        screened = _continuous(configs, fast, parallel, metrics, diverged, why, failure,
                               trajectories)  # fmt: skip
        _sampled(configs, sampled, own, shaped, parallel, metrics, diverged, why, failure,
                 trajectories)  # fmt: skip
    finally:
        numba.set_num_threads(old_threads)
    done = set(screened) | set(sampled)
    for i, config in enumerate(configs):
        if i not in done:  # another path (the reference solver), or not screened
            _single_run(config, i, metrics, diverged, trajectories, why, failure)
    return BatchResult(
        metrics,
        diverged,
        trajectories,
        why.astype(np.int8),
        tuple(failure),  # type: ignore[arg-type]
    )


def _per_run(name: str, values: Sequence[Any] | None, n: int) -> list[Any]:
    """``values`` as a list of one per run (None: all None); refused if its length is not n."""
    if values is None:
        return [None] * n
    out = list(values)
    if len(out) != n:
        raise ParameterError(f"{name} has {len(out)} entries for {n} runs; allowed: one per run")
    return out


def _continuous(
    configs: list[Config], fast: list[int], parallel: bool, metrics: np.ndarray,
    diverged: np.ndarray, why: np.ndarray, failure: list[str],
    trajectories: list[np.ndarray | None] | None,
) -> list[int]:  # fmt: skip
    """The continuous runs ``fast`` through the RK4 batch kernel; returns those it did (a run
    its screen cannot decide is left to the caller, which runs it through ``simulate``)."""
    if not fast:
        return []
    runs_in = run_arrays([configs[i] for i in fast])
    sizes = [n_saved(int(r["n_steps"]), int(r["save_every"])) for r in runs_in.runs]
    offsets = np.zeros(len(fast) + 1, dtype=np.int64)
    if trajectories is not None:
        offsets[1:] = np.cumsum(sizes)
    out = BatchOutputs(
        metrics=np.empty((len(fast), N_METRICS)),
        fail=np.empty(len(fast), dtype=np.int64),
        rows=np.empty(len(fast), dtype=np.int64),
        reason=np.empty(len(fast), dtype=np.int64),
        traj=np.empty((max(int(offsets[-1]), 1), N_OUT)),
        offsets=offsets,
        keep=trajectories is not None,
    )
    if parallel:
        old_chunk = numba.set_parallel_chunksize(1)  # dynamic: runs may differ in cost
        try:
            batch_parallel(runs_in, out)
        finally:
            numba.set_parallel_chunksize(old_chunk)
    else:
        batch_serial(runs_in, out)
    done = []
    for k, i in enumerate(fast):
        reason = int(out.reason[k])
        if reason < 0:  # not screened
            continue
        done.append(i)
        metrics[i] = out.metrics[k]
        why[i] = reason
        failure[i] = KERNEL_TEXT.get(reason, "")
        if out.fail[k] >= 0:
            diverged[i] = out.fail[k] * configs[i].simulation.dt
        if trajectories is not None:
            trajectories[i] = out.traj[offsets[k] : offsets[k] + out.rows[k]]
    return done


def _sampled(
    configs: list[Config], sampled: list[int], designs: list[DiscreteDesign | None],
    shapers: list[Shaper | None], parallel: bool, metrics: np.ndarray, diverged: np.ndarray,
    why: np.ndarray, failure: list[str], trajectories: list[np.ndarray | None] | None,
) -> None:  # fmt: skip
    """The sampled runs through the rig-loop batch kernel (:mod:`scanvib.sim.rig_batch`)."""
    if not sampled:
        return
    batch = prepare_sampled(configs, sampled, designs, shapers, trajectories is not None)
    for i, exc in batch.refused.items():
        _record_failure(i, exc, metrics, diverged, trajectories, why, failure)
    fail, rows, outs = run_sampled(batch, parallel=parallel)
    if outs is None:
        return
    for k, i in enumerate(batch.index):
        metrics[i] = outs.metrics[k]
        if fail[k] >= 0:
            diverged[i] = failure_time(batch, k, int(fail[k]))
            why[i] = DIVERGED
            failure[i] = KERNEL_TEXT[DIVERGED]
            metrics[i] = math.nan
        if trajectories is not None:  # a run that diverged keeps no rows, as a single run
            a = int(outs.rows_offset[k])
            ok = fail[k] < 0
            trajectories[i] = outs.rows[a : a + rows[k]] if ok else np.empty((0, N_OUT))


def _record_failure(
    i: int, exc: Exception, metrics: np.ndarray, diverged: np.ndarray,
    trajectories: list[np.ndarray | None] | None, why: np.ndarray, failure: list[str],
) -> None:  # fmt: skip
    """Run ``i`` failed or was refused before it started, as a single run raises ``exc``."""
    diverged[i] = exc.time if isinstance(exc, SimulationError) and exc.time is not None else 0.0
    why[i] = getattr(exc, "reason", DIVERGED)
    failure[i] = f"{REASON_NAMES[why[i]]}: {exc}"
    metrics[i] = math.nan
    if trajectories is not None:
        trajectories[i] = np.empty((0, N_OUT))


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
        _record_failure(i, exc, metrics, diverged, trajectories, why, failure)
        return
    values = compute_metrics(result)
    metrics[i] = [math.nan if values[k] is None else values[k] for k in METRIC_NAMES]
    if trajectories is not None:
        trajectories[i] = result.data
