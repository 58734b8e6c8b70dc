"""One benchmark harness: the paper's controller against what engineers use instead.

Every method is a :class:`~scanvib.discrete.sampled.DiscreteDesign` run on the
same plant (all the methods of a scenario in one call of the batch kernel,
:func:`scanvib.sim.batch.simulate_many` with ``designs`` and ``shapers``, which runs
each as :func:`scanvib.sim.hybrid.run_design` does: :func:`run_cell` is that single
run, :func:`run_cells` the batch), sampled at the same rate
(``controller.sample_rate``; 1 kHz when the base configuration is continuous),
with the same input limit ``actuator.u_max`` (and rate limit), the same sensors
and the same noise and plate seeds within a scenario. Each method is tuned by
its own rule, always on the scenario's *nominal* model:

================ ===============================================================
method           design and tuning rule
================ ===============================================================
``paper``        Eq. (17) with the configuration's α, β, T (Section 4: 60, 160, 0.1)
``paper_ff``     the same plus the speed feed-forward u_ff (beyond the paper)
``paper_tuned``  Eq. (17) with α, β, T re-tuned on the suite by ``scanvib tune
                 --family paper`` (:data:`PAPER_TUNED`)
``rig``          the rig controller (:mod:`scanvib.discrete.rig_design`) with the
                 weights ``scanvib design`` chooses for the nominal rig
                 (:func:`scanvib.tuning.design.design_config`), or those of a base
                 configuration that is one (``--config design.toml``)
``pi``           PI speed loop on ẋ_t, both closed-loop poles at −ω_c, ω_c = the
                 reference's ω (:func:`scanvib.discrete.baselines.pi_gains`)
``pi_zvd``       that PI with its speed command convolved with a ZVD shaper
                 designed at the nominal mode (f_n, ζ) of the strip
``pi_ei``        the same with an EI shaper (V_tol = 5 %)
``pi_notch``     that PI with a notch on the speed error at the nominal ω_n,
                 zero damping = the mode's ζ, pole damping 0.5
``passive``      open loop u[k] = (c_t/b_t)·V_cmd[k], the velocity-matched input
                 of Sections 4–5 (a constant on a step)
``passive_slow`` the same at half the speed ("doing nothing": scan slower); its
                 run and scan window are twice as long, so it covers the same path
================ ===============================================================

Every method follows the same reference filter of Eq. (10) on its command.
The open-loop inputs read no sensor, so their fault monitor is off.

Scenarios (:func:`scenarios`): the long-scan suite of :mod:`scanvib.suite`,
named TOML files on top of the base rig (the ``mems`` preset at 1 kHz with the
causal hold, |u| ≤ 0.3, 30 s runs scored from 1 s: :data:`COMPARE_DEFAULTS`), plus
the user's files of ``--scenarios DIR``: ``flat``, ``rough``, ``seams``,
``mode_-20`` / ``mode_+20`` (the plant's mode 20 % below / above the model; every
design, shaper and notch stays on the model), ``coulomb`` (Karnopp friction in
place of the dead zone) and ``raster`` (a 5-line job, run for the job plus a tail
of 5 m_t/c_t (≤ 20 s), at least 30 s). The Section 4 step on 3 s windows is
``scanvib paper``'s; the former ``step`` (ideal sensors) and ``mems`` scenarios
are gone: ``flat`` is the step with the MEMS sensors.

Time to finish the scan: the metric ``finish_time`` of every run
(:mod:`scanvib.sim.metrics`). On a step, the scan is a line of length
D = V_d·T/2 (T the run's length, so that the passive input, which lags
V_d·m_t/c_t behind, also finishes inside its run), and it is finished at the
first output sample with x_t ≥ D. A raster job is finished when the drive has
come to rest for good: the first time after which |ẋ_t| ≤ 2 % of the run's V_d
to the end of the run. For the slow method both take about twice as long
(its D is the same: half the speed for twice the time); with the passive
drive's lag the ratio is below 2 on a step (see ``tests/studies/test_compare.py``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.config.params import Config
from scanvib.discrete.baselines import mode, pi_design, shaped_command
from scanvib.discrete.sampled import (
    CATD,
    CVTD,
    M_CMD,
    N_MEAS,
    DiscreteDesign,
    continuous_matrices,
    design_discrete,
    zoh,
)
from scanvib.discrete.shapers import Shaper
from scanvib.discrete.shapers import design as design_shaper
from scanvib.errors import DIVERGED, ParameterError, SimulationError, diverged
from scanvib.io.progress import ProgressOption, steps
from scanvib.rig.scan import job_duration, speed_command
from scanvib.sim.batch import simulate_many
from scanvib.sim.hybrid import run_design
from scanvib.sim.metrics import METRIC_NAMES, compute_metrics, rms
from scanvib.sim.simulate import SimulationResult
from scanvib.suite import (
    RASTER_TAIL_MAX,
    RASTER_TAIL_TAUS,
    SAMPLE_RATE,
    SUITE_BASE,
    Scenario,
    load_suite,
    raster_tail,
    sampled_base,
)
from scanvib.tuning.design import DESIGN_SETS, design_config

__all__ = [
    "COMPARE_DEFAULTS",
    "DEFAULT_RATE",
    "EI_VTOL",
    "EXTRA_NAMES",
    "METHODS",
    "MODE_ERRORS",
    "PAPER_TUNED",
    "RASTER_TAIL_MAX",
    "RASTER_TAIL_TAUS",
    "SHAPED",
    "SLOW_FACTOR",
    "STUDY_SETS",
    "Cell",
    "Comparison",
    "Outcome",
    "Scenario",
    "build_cell",
    "check_cost_of",
    "design_method",
    "method_config",
    "raster_tail",
    "run_cell",
    "run_cells",
    "run_compare",
    "sampled_base",
    "scenarios",
    "select",
    "slower",
    "study_configs",
    "study_sets",
    "velocity_matched_design",
    "vib_rms_end",
]

#: Sample rate of every method when the base configuration is continuous, Hz
#: (:func:`scanvib.suite.sampled_base`).
DEFAULT_RATE = SAMPLE_RATE
#: The comparison's own defaults over the preset's (``mems`` for ``scanvib compare``):
#: the suite's base rig, 30 s scans from 1 s (a 3 s window hides the limit cycles that
#: build up under the dead zone); the raster scenario runs its job.
COMPARE_DEFAULTS: dict[str, dict[str, Any]] = SUITE_BASE
#: The mode-frequency errors of the shipped ``mode_-20`` / ``mode_+20`` scenarios.
MODE_ERRORS = (-0.2, 0.2)
#: Vibration tolerance of the EI shaper.
EI_VTOL = 0.05
#: "Doing nothing": the slow passive run scans at V_d / SLOW_FACTOR.
SLOW_FACTOR = 2.0

#: The config fields the comparison sets itself in every cell (:func:`method_config`):
#: the controller kind, the feed-forward and the passive input are each method's
#: own, so a user's value of one of them would have no effect. α is the user's for
#: the Eq. (17) methods (0 for the baselines), and every other setting is the
#: base rig's (the ``flat`` scenario); the other scenarios change only what their
#: files set.
STUDY_SETS: frozenset[str] = frozenset(
    {"controller.kind", "controller.feedforward", "controller.passive_input"}
)

#: Eq. (17) re-tuned on the long-scan suite (``paper_tuned``): what ``scanvib tune
#: --family paper`` chose with its defaults on 2026-12-19 (the suite's base rig, every
#: scenario, 4 seeds and 8 more to confirm; :mod:`scanvib.tuning.suite_objective`),
#: rounded to three digits. Feed-forward and the offset tracker stay off, as in the paper.
PAPER_TUNED: dict[str, Any] = {
    "alpha": 4.87, "beta": 37.0, "T": 0.150, "feedforward": False, "offset_tracking": 0.0,
}  # fmt: skip


def study_sets(config: Config) -> frozenset[str]:
    """The fields the comparison sets itself on the base ``config`` (refused if the user sets them).

    :data:`STUDY_SETS`, and the rig controller's ``[design]`` weights, which the
    ``rig`` method takes from ``scanvib design``'s rule. A base that *is* a rig
    controller (``controller.kind = 'rig'``, e.g. ``--config design.toml``) is the
    ``rig`` method's design as given: its kind and weights count.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> "design.damping" in study_sets(PRESETS["mems"])
    True
    >>> sorted(study_sets(PRESETS["mems"].with_values("controller", kind="rig")))
    ['controller.feedforward', 'controller.passive_input']
    """
    if config.controller.kind == "rig":
        return STUDY_SETS - {"controller.kind"}
    return STUDY_SETS | {key for key in DESIGN_SETS if key.startswith("design.")}


#: Method name → (legend label, tuning rule), in table order.
METHODS: dict[str, tuple[str, str]] = {
    "paper": ("Eq. (17)", "paper's α, β, T"),
    "paper_ff": (
        "Eq. (17) + feed-forward",
        "paper's α, β, T; u_ff = (m_t/b_t)(v̇_td + (c_t/m_t) v_td)",
    ),
    "paper_tuned": ("Eq. (17) re-tuned", "α, β, T from scanvib tune --family paper (suite)"),
    "rig": ("rig controller", "scanvib design's rule for the nominal rig"),
    "pi": ("PI", "poles at −ω_c (double), ω_c = ω of Eq. (10)"),
    "pi_zvd": ("PI + ZVD shaper", "PI rule; ZVD at the nominal (f_n, ζ)"),
    "pi_ei": ("PI + EI shaper", f"PI rule; EI (V_tol = {EI_VTOL:g}) at the nominal (f_n, ζ)"),
    "pi_notch": ("PI + notch", "PI rule; notch at the nominal ω_n, ζ_z = ζ, ζ_p = 0.5"),
    "passive": ("passive", "open loop u = (c_t/b_t)·V_cmd (velocity-matched)"),
    "passive_slow": ("passive, half speed", "open loop at V_d/2; run and window 2× as long"),
}
SHAPED = {"pi_zvd": "zvd", "pi_ei": "ei"}
#: Columns beside :data:`scanvib.sim.metrics.METRIC_NAMES` (see :class:`Outcome`).
EXTRA_NAMES = ("vib_rms_end",)


@dataclass(frozen=True)
class Cell:
    """One (scenario, method): what is designed, on what, and what is run."""

    scenario: Scenario
    method: str
    design_config: Config  #: the nominal configuration the design was built from
    config: Config  #: the configuration that is simulated (the scenario's plant)
    design: DiscreteDesign
    command: np.ndarray  #: speed command per controller sample, m/s (after any shaper)
    shaper: Shaper | None


@dataclass(frozen=True)
class Outcome:
    """A simulated cell: its result (``None`` if it diverged) and its table row.

    ``metrics`` holds :func:`~scanvib.sim.metrics.compute_metrics` (``finish_time``
    among them) and the extra of :data:`EXTRA_NAMES`: ``vib_rms_end``, the RMS of
    x̃̈_s over the last quarter of the scan window (m/s²; larger than ``vib_rms``:
    the vibration grows).
    """

    cell: Cell
    result: SimulationResult | None
    metrics: dict[str, float | None]
    status: str  #: "ok" or the divergence message

    @property
    def ok(self) -> bool:
        """True if the run finished without diverging."""
        return self.result is not None


def scenarios(base: Config, folder: str | Path | None = None) -> list[Scenario]:
    """The suite's scenarios on ``base`` sampled (:func:`sampled_base`), and ``folder``'s.

    See :func:`scanvib.suite.load_suite`.
    """
    return load_suite(sampled_base(base), folder)


def slower(config: Config) -> Config:
    """``config`` at V_d / SLOW_FACTOR, its run and scan window that much longer."""
    sim = config.simulation
    cfg = config.with_values("reference", speed=config.reference.speed / SLOW_FACTOR)
    if cfg.scan.pattern == "step":
        duration = SLOW_FACTOR * sim.duration
    else:
        duration = job_duration(cfg) + raster_tail(cfg)
    return cfg.with_values(
        "simulation", duration=duration, window_start=SLOW_FACTOR * sim.window_start
    )


def method_config(config: Config, method: str) -> Config:
    """The configuration of ``method`` on ``config`` (controller section, slow speed).

    Baselines get α = 0, so the recorded err_vel/err_acc are the plain
    tracking errors ẋ_t − v_td and ẍ_t − v̇_td.
    """
    if method not in METHODS:
        raise KeyError(method)
    if method in ("paper", "paper_ff"):
        return config.with_values("controller", kind="paper", feedforward=method == "paper_ff")
    if method == "paper_tuned":
        return config.with_values("controller", kind="paper", **PAPER_TUNED)
    if method == "rig":  # the configuration's own design (scanvib design's output), or the rule's
        return config if config.controller.kind == "rig" else design_config(config)
    if method.startswith("passive"):
        cfg = config.with_values("controller", kind="passive", passive_input=None, alpha=0.0)
        return slower(cfg) if method == "passive_slow" else cfg
    return config.with_values("controller", kind="paper", feedforward=False, alpha=0.0)


def velocity_matched_design(config: Config) -> DiscreteDesign:
    """u[k] = (c_t/b_t)·V_cmd[k]: the velocity-matched input, following the command.

    Only the reference filter of Eq. (10) runs (so v_td is recorded); limits
    and sample period as for every method; no sensor is read, so no fault check.
    """
    base = design_discrete(config)
    A, B = continuous_matrices(config.with_values("controller", kind="paper"))
    keep = np.zeros_like(A)
    keep[[CVTD, CATD]] = 1.0
    Ad, Bd = zoh(A * keep, B * keep[:, : B.shape[1]], base.period)
    Du = np.zeros(N_MEAS)
    Du[M_CMD] = config.plant.ct_mt / config.plant.bt_mt
    return dataclasses.replace(
        base, Ad=Ad, Bd=Bd, Cu=np.zeros_like(base.Cu), Du=Du, Fu=np.zeros_like(base.Cu),
        initial_u=0.0, spike=math.inf, stuck=0,
    )  # fmt: skip


def design_method(nominal: Config, method: str) -> tuple[DiscreteDesign, Shaper | None]:
    """The design of ``method`` from the nominal configuration of that method."""
    if method in ("paper", "paper_ff", "paper_tuned", "rig"):
        return design_discrete(nominal), None
    if method.startswith("passive"):
        return velocity_matched_design(nominal), None
    shaper = design_shaper(SHAPED[method], *mode(nominal), EI_VTOL) if method in SHAPED else None
    return pi_design(nominal, notch=method == "pi_notch"), shaper


def build_cell(scenario: Scenario, method: str) -> Cell:
    """Design ``method`` on the scenario's model and prepare its run on the plant."""
    nominal = method_config(scenario.nominal, method)
    config = method_config(scenario.config, method)
    design, shaper = design_method(nominal, method)
    n = max(1, round(config.simulation.duration / design.period))
    command = speed_command(config, 1.0 / design.period, n)
    if shaper is not None:
        command = shaped_command(command, shaper, design.period)
    return Cell(scenario, method, nominal, config, design, command, shaper)


def vib_rms_end(result: SimulationResult) -> float:
    """RMS of x̃̈_s over the last quarter of the scan window, m/s²."""
    t, start = result.t, result.config.simulation.window_start
    late = t >= start + 0.75 * (t[-1] - start)
    return rms(result["rel_acc"][late])


def _failed(cell: Cell, message: str) -> Outcome:
    nan = dict.fromkeys((*METRIC_NAMES, *EXTRA_NAMES), math.nan)
    return Outcome(cell, None, nan | {"finish_time": None}, message)  # not finished


def _finished(cell: Cell, result: SimulationResult, metrics: dict[str, float | None]) -> Outcome:
    return Outcome(cell, result, metrics | {"vib_rms_end": vib_rms_end(result)}, "ok")


def run_cell(cell: Cell) -> Outcome:
    """Simulate one cell on its own (:func:`~scanvib.sim.hybrid.run_design`); a diverging
    run gives NaN metrics and its message. :func:`run_cells` gives the same, batched."""
    try:
        result = run_design(cell.config, cell.design, cell.command)
    except SimulationError as exc:
        return _failed(cell, str(exc))
    return _finished(cell, result, compute_metrics(result))


def _status(text: str, reason: int, time: float) -> str:
    """A failed run's message as :func:`run_cell` gives it (the exception's text)."""
    return str(diverged(float(time))) if reason == DIVERGED else text.split(": ", 1)[-1]


def run_cells(cells: list[Cell], threads: int | None = None) -> list[Outcome]:
    """Simulate ``cells`` in one call of :func:`scanvib.sim.batch.simulate_many`.

    Each run is the cell's plant under its design, the speed command shaped
    by its shaper, as :func:`run_cell`; the trajectories are kept (finish time,
    ``vib_rms_end``, the figures). ``threads``: numba threads (default: all).

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> base = PRESETS["paper"].with_values("simulation", duration=0.5, window_start=0.2)
    >>> flat = scenarios(base)[0]
    >>> [o.status for o in run_cells([build_cell(flat, m) for m in ("paper", "pi_zvd")])]
    ['ok', 'ok']
    """
    designs, shapers = [c.design for c in cells], [c.shaper for c in cells]
    batch = simulate_many([c.config for c in cells], True, designs=designs, shapers=shapers,
                          threads=threads)  # fmt: skip
    rows, failure, reason = batch.trajectories, batch.failure, batch.reason
    assert rows is not None and failure is not None and reason is not None
    out = []
    for i, cell in enumerate(cells):
        if batch.failed[i]:
            out.append(_failed(cell, _status(failure[i], int(reason[i]), batch.diverged_at[i])))
        else:
            result = SimulationResult(config=cell.config, data=rows[i])
            out.append(_finished(cell, result, batch.run_metrics(i)))
    return out


@dataclass(frozen=True)
class Comparison:
    """Every outcome, by scenario then method, and the base configuration."""

    base: Config
    scenarios: list[Scenario]
    outcomes: dict[str, dict[str, Outcome]]

    def rows(self) -> list[Outcome]:
        """The outcomes in table order (scenario, then method)."""
        return [o for s in self.scenarios for o in self.outcomes[s.name].values()]


def select(
    base: Config,
    only: list[str] | None = None,
    methods: list[str] | None = None,
    folder: str | Path | None = None,
) -> tuple[list[Scenario], list[str]]:
    """The scenarios named in ``only`` and the ``methods`` (default: all), validated.

    ``folder``: the user's scenario files, besides the shipped ones.
    """
    chosen = scenarios(base, folder)
    known = [s.name for s in chosen]
    for name in only or []:
        if name not in known:
            raise ParameterError(f"scenario {name!r} is unknown; allowed: {', '.join(known)}")
    for name in methods or []:
        if name not in METHODS:
            raise ParameterError(f"method {name!r} is unknown; allowed: {', '.join(METHODS)}")
    chosen = [s for s in chosen if not only or s.name in only]
    names = list(methods or METHODS)
    check_cost_of(chosen, names)
    return chosen, names


def study_configs(base: Config, folder: str | Path | None = None) -> list[Config]:
    """Every configuration the comparison simulates on ``base`` (each scenario × method).

    A setting takes effect if it does in any of them (for the settings check):
    ``surface.rms`` counts in the ``rough`` scenario although the base is flat.
    """
    return [method_config(s.config, m) for s in scenarios(base, folder) for m in METHODS]


def check_cost_of(chosen: list[Scenario], methods: list[str]) -> None:
    """Refuse a comparison whose runs would not fit in memory or time (before any run).

    Each cell's run (:func:`method_config` on its scenario) must fit alone
    (:func:`scanvib.sim.budget.check_run`, which names the field, e.g. a long
    ``simulation.duration``), and all of them together, as every result is
    kept for the figures.
    """
    from scanvib.sim.budget import check_cost, check_run, run_cost

    total_bytes = total_seconds = 0.0
    for scenario in chosen:
        for method in methods:
            config = method_config(scenario.config, method)
            check_run(config)
            nbytes, seconds = run_cost(config)
            total_bytes += nbytes
            total_seconds += seconds
    duration = chosen[0].config.simulation.duration if chosen else 0.0
    check_cost(
        f"the comparison ({len(chosen)} scenarios × {len(methods)} methods, "
        f"simulation.duration = {duration:g} s)",
        nbytes=total_bytes,
        seconds=total_seconds,
        allowed="a shorter simulation.duration, fewer scenarios or methods",
    )


def run_compare(
    base: Config,
    *,
    only: list[str] | None = None,
    methods: list[str] | None = None,
    progress: ProgressOption = None,
    folder: str | Path | None = None,
) -> Comparison:
    """Run every method (or ``methods``) on every scenario (or those named in ``only``).

    Each scenario's cells run in one batch (:func:`run_cells`).
    ``progress``: a bar of the cells on standard error (:func:`scanvib.io.progress.steps`;
    ``None`` draws it on a terminal only, a callable receives each scenario's name and
    its number of methods instead). ``folder``: the user's scenario files.

    Raises :class:`~scanvib.errors.ParameterError` for an unknown name or a
    scenario the base configuration cannot make.
    """
    chosen, names = select(base, only, methods, folder)
    outcomes: dict[str, dict[str, Outcome]] = {}
    with steps(len(chosen) * len(names), "compare", progress) as job:
        for scenario in chosen:
            job.begin(f"{scenario.name} ({len(names)} methods)")
            done = run_cells([build_cell(scenario, method) for method in names])
            outcomes[scenario.name] = dict(zip(names, done, strict=True))
            job.done(len(names))
    return Comparison(sampled_base(base), chosen, outcomes)
