"""Sampled runs: the records of a run of the rig loop, and the run itself.

:func:`simulate_sampled` runs a configuration with its own sampled
controller, :func:`run_design` any discrete controller on the plant of a
configuration (a baseline, or a design made on another plant). Both prepare
the kernel's records with :func:`hybrid_case` (the design, the calibrated
sensors with their seeded noise streams, the plate, the fault and the command
generator; nothing of size O(duration)) and integrate them with the compiled
loop of :mod:`scanvib.sim.rig_loop`, which describes the loop sample by sample.
"""

from __future__ import annotations

import numpy as np

from scanvib.config.params import Config
from scanvib.discrete.controller import new_state
from scanvib.discrete.sample_rate import has_feedback, spectral_radius
from scanvib.discrete.sampled import DiscreteDesign, design_discrete, substeps
from scanvib.errors import SAMPLED_UNSTABLE, RunFailedError, diverged
from scanvib.model.loop import pack_table
from scanvib.rig import sensors
from scanvib.rig.scan import command_spec
from scanvib.rig.surface import SurfaceTable, disturbance_table
from scanvib.sim.budget import check_run
from scanvib.sim.metrics import MetricWindow, metric_window
from scanvib.sim.preflight import substep_refusal
from scanvib.sim.results import SimulationResult
from scanvib.sim.rig_loop import (
    FAULT_CODES,
    SAMPLE_COLUMNS,
    SIGNAL_CODES,
    FaultRecord,
    HybridCase,
    HybridOutputs,
    HybridRun,
    run_case,
)

__all__ = [
    "FAULT_CODES",
    "SAMPLE_COLUMNS",
    "SIGNAL_CODES",
    "case_window",
    "fault_record",
    "hybrid_case",
    "n_samples",
    "run_design",
    "sampled_refusal",
    "simulate_sampled",
]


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
    return run_design(config, d, check_loop=check_loop)


def sampled_refusal(config: Config, d: DiscreteDesign) -> Exception | None:
    """Why the run of ``config`` under ``d`` cannot start, or None (see :func:`run_design`)."""
    refused = substep_refusal(config, d.period)
    if refused is not None:
        return refused
    if has_feedback(d) and not (rho := spectral_radius(config, d, config.controller.delay)) < 1.0:
        return RunFailedError(
            f"run failed at t = 0 s: the sampled loop is unstable (spectral radius "
            f"{rho:.6g} of the linearised plant under this controller at "
            f"{1.0 / d.period:g} Hz), so the run would diverge; allowed: a controller "
            "and sample rate whose sampled loop has spectral radius < 1",
            0.0,
            SAMPLED_UNSTABLE,
        )
    return None


def n_samples(config: Config, d: DiscreteDesign) -> int:
    """Controller samples of a run of ``config`` under ``d``: round(duration/h), at least 1."""
    return max(1, round(config.simulation.duration / d.period))


def hybrid_case(
    config: Config,
    d: DiscreteDesign,
    command: np.ndarray | None = None,
    *,
    taps: tuple[np.ndarray, np.ndarray] | None = None,
    surface: SurfaceTable | None = None,
    params: np.ndarray | None = None,
) -> HybridCase:
    """The kernel's inputs for ``config`` under ``d`` (nothing of size O(duration) is built).

    Parameters
    ----------
    config : Config
        Plant, sensors, surface, faults, scan and simulation settings.
    d : DiscreteDesign
        The controller.
    command : numpy.ndarray, optional
        An explicit command per sample (its length sets the run); default: the
        scan pattern of ``config`` over :func:`n_samples` samples.
    taps : (lags, weights), optional
        An input shaper on the command (:meth:`scanvib.discrete.shapers.Shaper.taps`).
    surface : SurfaceTable, optional
        The plate's table, if already built (a batch shares it between runs).
    params : numpy.ndarray, optional
        Shape (1,): ``pack_table([config])``, if already built (a batch packs all
        its runs at once).
    """
    ctrl, sim = config.controller, config.simulation
    rate = 1.0 / d.period
    n = n_samples(config, d) if command is None else int(np.size(command))
    sens = sensors.build(config.sensors, rate, n * d.period)
    state = new_state(d)
    state.offsets[:] = sens.offsets
    run = HybridRun(
        n=n,
        n_sub=substeps(d.period, sim.dt),
        bound=float(sim.divergence_bound),
        delay=bool(ctrl.delay),
        save_every=int(sim.save_every),
    )
    return HybridCase(
        params=pack_table([config]) if params is None else params,
        design=d.record(),
        sensors=sens,
        surface=disturbance_table(config.surface) if surface is None else surface,
        fault=fault_record(config, rate),
        command=command_spec(config, rate, given=command, taps=taps),
        run=run,
        state=state,
    )


def case_window(config: Config, case: HybridCase) -> MetricWindow:
    """The scan window of the metrics of ``case``: from ``window_start`` to n·h."""
    t_end = case.run.n * case.design.h
    raster = config.scan.pattern == "raster"
    return metric_window(config.simulation.window_start, t_end, config.reference.speed, raster)


def run_design(
    config: Config,
    d: DiscreteDesign,
    command: np.ndarray | None = None,
    *,
    taps: tuple[np.ndarray, np.ndarray] | None = None,
    check_loop: bool = True,
) -> SimulationResult:
    """Simulate the plant of ``config`` under any discrete controller ``d``.

    Before the run: its cost (:func:`scanvib.sim.budget.check_run`), the plant's
    RK4 sub-step (:func:`scanvib.sim.preflight.substep_refusal`) and, for a design
    with feedback (:func:`scanvib.discrete.sample_rate.has_feedback`), the spectral radius
    of the sampled linear loop of this plant under this design: ≥ 1 is a
    failed run at t = 0 (:data:`scanvib.errors.SAMPLED_UNSTABLE`). This is
    the exact stability rule for any discrete design, the paper's, a baseline
    (:mod:`scanvib.discrete.baselines`) or one designed on another plant; a design
    without feedback (passive, open-loop input) leaves the plant to itself
    (:func:`sampled_refusal`).

    Parameters
    ----------
    config : Config
        Plant, sensors, surface, faults and simulation settings (its
        ``[controller]`` section only matters through ``d`` and ``delay``).
    d : DiscreteDesign
        The controller: the paper's (:func:`scanvib.discrete.sampled.design_discrete`)
        or a baseline (:mod:`scanvib.discrete.baselines`).
    command : numpy.ndarray, optional
        Speed command at each controller sample, m/s (its length sets the run);
        default: the scan pattern of ``config``, generated in the kernel.
    taps : (lags, weights), optional
        An input shaper on the command (:meth:`scanvib.discrete.shapers.Shaper.taps`).
    check_loop : bool
        Apply the sub-step and loop-stability rules (off only to study instability).
    """
    check_run(config)
    if check_loop and (refused := sampled_refusal(config, d)) is not None:
        raise refused
    case = hybrid_case(config, d, command, taps=taps)
    out = HybridOutputs.allocate(case.run, case_window(config, case))
    _rows, fail = run_case(case, out)
    if fail >= 0:
        raise diverged(fail * d.period)
    return SimulationResult(config=config, data=out.rows, fault=out.flags, samples=out.samples)
