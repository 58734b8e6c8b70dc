"""The sampled rig loop of many runs at once: :func:`hybrid_kernel` in a ``prange`` kernel.

:func:`scanvib.sim.batch.simulate_many` hands its sampled runs here (every
run with ``controller.sample_rate > 0``, and every run given a design of its
own). Each run is prepared in Python exactly as a single run
(:func:`scanvib.sim.hybrid.hybrid_case`: the design, the calibrated sensors
with their seeded noise streams, the plate, the fault, the command generator),
the records are stacked into arrays, one row per run (:mod:`scanvib.sim.rig_tables`),
and the whole batch is integrated by one parallel kernel that calls
:func:`~scanvib.sim.rig_loop.hybrid_kernel` once per run on its rows. Nothing of size
O(duration) is built per run unless trajectories are asked for:

- the command is generated sample by sample (:func:`scanvib.rig.scan.command_at`);
- the sensor noise is drawn sample by sample from each run's counter-based
  streams (:func:`scanvib.rig.sensors.accel_noise`), so a run's noise depends on
  its seed alone, not on how the batch is split;
- the metrics are accumulated in the kernel (:mod:`scanvib.sim.metrics`) and
  no row is kept.

So each run gives the same bits as :func:`~scanvib.sim.simulate.simulate`
(or :func:`~scanvib.sim.hybrid.run_design` for a run with its own design)
followed by :func:`~scanvib.sim.metrics.compute_metrics`.

Runs that share a controller design or a plate share its work: the design,
its stability check and the plate's table are made once per distinct
setting, so a sweep over sensor seeds designs once.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import NamedTuple

import numba
import numpy as np
from numba import njit, prange

from scanvib.config.params import Config
from scanvib.discrete.sampled import DiscreteDesign, design_discrete
from scanvib.discrete.shapers import Shaper
from scanvib.model.loop import n_saved, pack_table
from scanvib.rig.surface import SurfaceTable, disturbance_table
from scanvib.sim.hybrid import case_window, hybrid_case, sampled_refusal
from scanvib.sim.metrics import MetricWindow
from scanvib.sim.preflight import preflight
from scanvib.sim.rig_loop import HybridCase, run_case
from scanvib.sim.rig_tables import SampledOutputs, SampledTables, case_at, outputs_at, stack_cases

__all__ = ["SampledBatch", "failure_time", "is_sampled", "prepare_sampled", "run_sampled"]


def is_sampled(config: Config, design: DiscreteDesign | None) -> bool:
    """Whether a run goes through the sampled rig loop (its own design, or a sample rate)."""
    return design is not None or config.controller.sample_rate > 0


class SampledBatch(NamedTuple):
    """The prepared sampled runs of a batch (:func:`prepare_sampled`).

    Attributes
    ----------
    index : list of int
        Position of each prepared run in the whole batch.
    cases : list of HybridCase
        The kernel's inputs, one per prepared run.
    windows : list of MetricWindow
        Each prepared run's metric window.
    kept : list of int
        Output rows each prepared run keeps (0: metrics only).
    plates : list of SurfaceTable
        The distinct plates.
    plate_of : list of int
        The plate of each prepared run.
    refused : dict
        Batch position → the exception of a run that cannot start (a failed
        or refused run, as a single run would raise it).
    """

    index: list[int]
    cases: list[HybridCase]
    windows: list[MetricWindow]
    kept: list[int]
    plates: list[SurfaceTable]
    plate_of: list[int]
    refused: dict[int, Exception]


def _sensors_key(config: Config) -> tuple[object, ...]:
    """The sensor settings without the noise seed."""
    sensors = config.sensors
    return tuple(getattr(sensors, f.name) for f in dataclasses.fields(sensors) if f.name != "seed")


def _design_key(config: Config) -> tuple[object, ...]:
    """The settings a controller design depends on (not the seeds, plate, scan or run length:
    :func:`scanvib.discrete.sampled.design_discrete` reads none of those)."""
    return (config.plant, config.controller, config.reference, config.actuator, config.faults,
            _sensors_key(config))  # fmt: skip


def _check_key(config: Config) -> tuple[object, ...]:
    """The settings the pre-run rules read: all but the noise seed."""
    return (*_design_key(config), config.simulation, config.surface, config.scan)


def prepare_sampled(
    configs: Sequence[Config],
    positions: Sequence[int],
    designs: Sequence[DiscreteDesign | None],
    shapers: Sequence[Shaper | None],
    keep: bool,
) -> SampledBatch:
    """Prepare the sampled runs at ``positions`` of a batch.

    Parameters
    ----------
    configs, designs, shapers : sequence
        The whole batch's configurations, designs (None: the run's own) and
        input shapers (None: none).
    positions : sequence of int
        The sampled runs among them.
    keep : bool
        Also keep every run's output rows.
    """
    own: dict[tuple[object, ...], DiscreteDesign] = {}
    checked: dict[tuple[object, ...], Exception | None] = {}
    plates: dict[object, int] = {}
    batch = SampledBatch([], [], [], [], [], [], {})
    packed = pack_table([configs[i] for i in positions])  # one record table for all runs
    for k, i in enumerate(positions):
        config, given = configs[i], designs[i]
        if given is None:
            key = _design_key(config)
            if key not in own:
                own[key] = design_discrete(config)
            d = own[key]
        else:
            d = given
        check_key = (*_check_key(config), id(given))
        if check_key not in checked:
            checked[check_key] = preflight(config) if given is None else sampled_refusal(config, d)
        if (refusal := checked[check_key]) is not None:
            batch.refused[i] = refusal
            continue
        if config.surface not in plates:
            plates[config.surface] = len(batch.plates)
            batch.plates.append(disturbance_table(config.surface))
        shaper = shapers[i]
        taps = shaper.taps(d.period) if shaper is not None else None
        case = hybrid_case(
            config,
            d,
            taps=taps,
            surface=batch.plates[plates[config.surface]],
            params=packed[k : k + 1],
        )
        batch.index.append(i)
        batch.plate_of.append(plates[config.surface])
        batch.cases.append(case)
        batch.windows.append(case_window(config, case))
        batch.kept.append(n_saved(case.run.n * case.run.n_sub, case.run.save_every) if keep else 0)
    return batch


@njit(cache=True)
def _sampled_at(
    t: SampledTables, o: SampledOutputs, fail: np.ndarray, rows: np.ndarray, r: int
) -> None:
    """Run ``r``: its records into its outputs (a function of its own, see
    :func:`scanvib.sim.ode_batch.batch_parallel`)."""
    n_rows, failed = run_case(case_at(t, r), outputs_at(o, r))
    fail[r] = failed
    rows[r] = n_rows


@njit(parallel=True, cache=True)
def _sampled_parallel(
    t: SampledTables, o: SampledOutputs, fail: np.ndarray, rows: np.ndarray
) -> None:
    for r in prange(fail.size):
        _sampled_at(t, o, fail, rows, np.int64(r))  # prange counts in uint64


@njit(cache=True)
def _sampled_serial(
    t: SampledTables, o: SampledOutputs, fail: np.ndarray, rows: np.ndarray
) -> None:
    for r in range(fail.size):
        _sampled_at(t, o, fail, rows, r)


def run_sampled(
    batch: SampledBatch, *, parallel: bool
) -> tuple[np.ndarray, np.ndarray, SampledOutputs | None]:
    """Integrate the prepared runs; (fail, rows, outputs) per prepared run.

    ``fail`` is -1 for a run that finished, else the sample at which it left
    the divergence bound (its metrics are then NaN); ``rows`` the output rows
    it made; ``outputs`` the metrics (one row per prepared run) and kept rows.
    """
    n = len(batch.cases)
    fail = np.full(n, -1, dtype=np.int64)
    rows = np.zeros(n, dtype=np.int64)
    if n == 0:
        return fail, rows, None
    tables, outs = stack_cases(batch.cases, batch.plates, batch.plate_of, batch.windows, batch.kept)
    if parallel:
        old_chunk = numba.set_parallel_chunksize(1)  # dynamic: runs may differ in cost
        try:
            _sampled_parallel(tables, outs, fail, rows)
        finally:
            numba.set_parallel_chunksize(old_chunk)
    else:
        _sampled_serial(tables, outs, fail, rows)
    return fail, rows, outs


def failure_time(batch: SampledBatch, k: int, fail: int) -> float:
    """Time (s) at which prepared run ``k`` left the bound at sample ``fail``."""
    return fail * batch.cases[k].design.h if fail >= 0 else math.nan
