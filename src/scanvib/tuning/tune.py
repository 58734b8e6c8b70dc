"""Design search on the long-scan suite: the paper's gains or the rig design's weights.

:func:`tune` searches the values of one controller *family*
(:data:`scanvib.tuning.spec.FAMILIES`): ``paper``, α (1/s, linear), β (1/s, log)
and T (s, log) of Eq. (17); or ``rig``, the ``[design]`` weights ref_omega and
speed_bandwidth (rad/s, log), damping (input·s/m) and centring (input/m) on a
sign-preserving asinh scale, estimator_time (s, log). The objective J (dB,
lower is better) is measured on the suite with the rig's sensors and sample
rate: every candidate on every chosen scenario × seed (× perturbed plant),
30 s scans scored from 1 s, relative to the velocity-matched passive input,
with penalties for a scenario louder than passive by more than 1 dB, a limit
cycle, a speed error over 2 % of V_d and the optional limits; a candidate with a
diverged run is infeasible (:mod:`scanvib.tuning.suite_objective`).

The search is derivative-free and bounded:

1. one batch: the start (the base configuration's own values) and ``starts``
   random candidates in the search box (seeded: the same every time);
2. Nelder–Mead (SciPy, bounded, on the unit cube of the knobs' scales) from the
   start and from the best candidate of the batch, each at most ``maxiter``
   evaluations; each simplex (knobs + 1 candidates, side 0.15 of the box) is
   run in one batch first;
3. confirmation (``confirm`` > 0 more seeds): the start and the search's
   :data:`CONFIRM_TOP` best are judged again on ``seeds + confirm`` seeds, in one
   batch, and the answer is the best of them there. With few seeds a search
   finds the candidates that happen to be lucky on those seeds (measured on the
   rig family: a design at −0.8 dB on ``mode_+20`` over 2 seeds was +1.7 dB
   median, +6.6 dB worst on 8 others).

Every candidate is simulated, one batch per step
(:class:`~scanvib.tuning.suite_objective.SuiteObjective`), so the answer is the
best candidate measured, never worse than the start (on the same seeds). At most
:func:`max_candidates` candidates are simulated; each costs the runs of
scenarios × seeds × plants (7 × 4 = 28 runs of 30 s by default, ≈ 1.3 s on 2 cores).

:func:`tune` takes Python values and writes nothing; ``scanvib tune`` parses
its flags (:mod:`scanvib.cli.parsing`) and writes the design TOML and report.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.config.params import Config
from scanvib.errors import ConfigError
from scanvib.io.progress import progress_bar
from scanvib.sim.budget import check_cost, check_run, run_cost
from scanvib.suite import load_suite, sampled_base
from scanvib.tuning.spec import (
    DEFAULT_FAMILY,
    FAMILIES,
    STUDY_SETS,
    Evaluation,
    TuneResult,
    TuneSpec,
    design_toml,
    from_unit,
    to_unit,
)
from scanvib.tuning.suite_objective import (
    SuiteObjective,
    candidate_config,
    suite_runs,
)
from scanvib.tuning.tune_inputs import (
    check_limits,
    plant_scenario,
    search_box,
    start_values,
)

__all__ = [
    "CONFIRM_TOP",
    "DEFAULT_FAMILY",
    "FAMILIES",
    "SIMPLEX_STEP",
    "STUDY_SETS",
    "Evaluation",
    "TuneResult",
    "TuneSpec",
    "check_effort",
    "check_limits",
    "design_toml",
    "family_of",
    "max_candidates",
    "plant_scenario",
    "search",
    "study_configs",
    "tune",
    "tune_spec",
]

#: Side of each Nelder–Mead start simplex, as a fraction of the (unit) search box.
SIMPLEX_STEP = 0.15
#: Seed of the random starts.
START_SEED = 0
#: The search's best candidates judged again on the confirmation seeds (with the start).
CONFIRM_TOP = 5


def max_candidates(spec: TuneSpec) -> int:
    """Most candidates a search simulates: start + starts + 2 refinements of ``maxiter``.

    Examples
    --------
    >>> max_candidates(TuneSpec(starts=8, maxiter=40, confirm=0))
    91
    """
    refine = 2 * (spec.maxiter + 1) if spec.maxiter else 0  # +1: a reflected simplex vertex
    confirm = 1 + CONFIRM_TOP if spec.confirm else 0
    return 1 + spec.starts + refine + confirm


def family_of(base: Config, family: str | None = None) -> str:
    """``family``, or by default ``rig`` when ``base`` runs the rig controller, else ``paper``.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> family_of(PRESETS["mems"]), family_of(PRESETS["mems"].with_values("controller", kind="rig"))
    ('paper', 'rig')
    """
    if family is not None:
        return family
    return "rig" if base.controller.kind == "rig" else DEFAULT_FAMILY


def study_configs(base: Config, family: str, folder: str | Path | None = None) -> list[Config]:
    """The configurations a search runs on ``base`` (each scenario, the family's controller).

    For the settings check (:func:`scanvib.config.effect.check_settings`): a
    setting counts if it takes effect in any of them.
    """
    if family not in FAMILIES:
        return []
    knobs, start = FAMILIES[family], start_values(base, family)
    return [
        candidate_config(s.config, family, knobs, start)
        for s in load_suite(sampled_base(base), None if folder is None else str(folder))
    ]


def check_effort(base: Config, spec: TuneSpec) -> None:
    """Refuse a search whose estimated time or memory is over the limits (before any run).

    Each run must fit alone (:func:`scanvib.sim.budget.check_run`, naming the
    field, e.g. ``simulation.duration``); the search runs :func:`max_candidates`
    candidates, each on every run of :func:`~scanvib.tuning.suite_objective.suite_runs`,
    plus the passive reference once.

    Raises
    ------
    ParameterError
        Naming ``maxiter``, ``starts`` and ``seeds``, the estimate and the limit.
    """
    runs = suite_runs(base, spec)
    nbytes = seconds = 0.0
    for r in runs:
        check_run(r.config)
        b, s = run_cost(r.config, trajectory=False)
        nbytes, seconds = max(nbytes, b), seconds + s
    n = max_candidates(spec)
    check_cost(
        f"the search ({n} candidates × {len(runs)} runs of {len(spec.scenarios)} scenarios; "
        f"maxiter {spec.maxiter}, starts {spec.starts}, seeds {spec.seeds})",
        nbytes=nbytes * len(runs) * (1 + spec.starts),
        seconds=seconds * (n + 1) * (spec.seeds + spec.confirm) / spec.seeds,
        allowed="a smaller maxiter or starts, fewer seeds or scenarios, or shorter runs",
    )


def tune_spec(
    base: Config,
    *,
    family: str = DEFAULT_FAMILY,
    scenarios: Sequence[str] | None = None,
    folder: str | Path | None = None,
    seeds: int = 4,
    u_max: float | None = None,
    speed_error: float | None = None,
    pole_rate: float | None = None,
    perturb: Sequence[Mapping[str, Any]] = (),
    ranges: Mapping[str, tuple[float, float] | None] | None = None,
    starts: int = 8,
    maxiter: int = 40,
    confirm: int = 8,
) -> TuneSpec:
    """Check every input of :func:`tune` and the search's effort; nothing is simulated.

    The arguments are those of :func:`tune`.

    Raises
    ------
    ConfigError, ParameterError
        Naming the argument or field (``u_max``, ``family``,
        ``ranges['controller.beta']``, ``plant.ks_ms``, ``maxiter``, ...).

    Examples
    --------
    >>> from scanvib.suite import suite_base
    >>> spec = tune_spec(suite_base(), ranges={"controller.beta": (50, 300)})
    >>> spec.knobs[1].lo, spec.knobs[1].hi, spec.scenarios[:2], spec.seeds
    (50.0, 300.0, ('flat', 'rough'), 4)
    """
    check_limits(u_max=u_max, speed_error=speed_error, pole_rate=pole_rate, seeds=seeds,
                 starts=starts, maxiter=maxiter, family=family, confirm=confirm)  # fmt: skip
    if isinstance(scenarios, str):
        raise ConfigError(f"scenarios = {scenarios!r} is invalid; allowed: a list of names")
    start = start_values(base, family)
    knobs = search_box(family, ranges, start)
    if isinstance(perturb, Mapping | str):
        raise ConfigError(
            f"perturb = {perturb!r} is invalid; allowed: a sequence of plant perturbations "
            "(mappings)"
        )
    plants = tuple(plant_scenario(base, p, i) for i, p in enumerate(perturb))
    where = None if folder is None else str(folder)
    chosen = tuple(s.name for s in load_suite(sampled_base(base), where, scenarios))
    spec = TuneSpec(family, knobs, start, chosen, seeds, plants, u_max, speed_error, pole_rate,
                    starts, maxiter, where, confirm)  # fmt: skip
    candidate_config(base, family, knobs, start)  # the family runs on this base
    check_effort(base, spec)
    return spec


def _unit(spec: TuneSpec, values: Sequence[float]) -> np.ndarray:
    return np.array([to_unit(v, k.lo, k.hi, k.scale) for k, v in zip(spec.knobs, values,
                                                                      strict=True)])  # fmt: skip


def _values(spec: TuneSpec, x: Sequence[float]) -> tuple[float, ...]:
    return tuple(from_unit(xi, k.lo, k.hi, k.scale) for k, xi in zip(spec.knobs, x, strict=True))


def _simplex(x0: np.ndarray) -> np.ndarray:
    """x0 and x0 + SIMPLEX_STEP along each axis (reflected back inside the unit cube)."""
    rows = [x0.copy()]
    for i in range(x0.size):
        x = x0.copy()
        x[i] = x[i] + SIMPLEX_STEP if x[i] + SIMPLEX_STEP <= 1.0 else x[i] - SIMPLEX_STEP
        rows.append(x)
    return np.array(rows)


def search(base: Config, spec: TuneSpec, progress: bool | None = None) -> TuneResult:
    """Run the search of a checked :class:`TuneSpec` (see :func:`tune`).

    Parameters
    ----------
    base : Config
        The rig (the suite's base configuration, with the user's settings).
    spec : TuneSpec
        From :func:`tune_spec`.
    progress : bool or None
        A bar of the candidates simulated, on standard error
        (:func:`scanvib.io.progress.progress_bar`; ``None``: on a terminal only).

    Returns
    -------
    TuneResult
        The lowest objective (after the confirmation); ``best.feasible`` is False
        only if every candidate had a failed run.
    """
    started = time.perf_counter()
    with progress_bar(max_candidates(spec), "tune", progress, unit="candidate") as bar:
        ev = SuiteObjective(base, spec, on_batch=bar.update)
        message = _search(ev, spec)
        best, start = ev.best(), ev.seen[spec.start]
        confirmed: tuple[Evaluation, ...] = ()
        if spec.confirm:
            wide = dataclasses.replace(spec, seeds=spec.seeds + spec.confirm)
            cv = SuiteObjective(base, wide, on_batch=bar.update)
            top = sorted(ev.order, key=lambda e: e.objective)[:CONFIRM_TOP]
            cv.evaluate([spec.start, *(e.values for e in top)])
            best, start, confirmed = cv.best(), cv.seen[spec.start], tuple(cv.order)
    config = candidate_config(sampled_base(base), spec.family, spec.knobs, best.values)
    return TuneResult(best, start, config, len(ev.seen), time.perf_counter() - started,
                      message, spec, tuple(ev.order), confirmed)  # fmt: skip


def _search(ev: SuiteObjective, spec: TuneSpec) -> str:
    """The first batch, then Nelder–Mead from the start and the batch's best; the message."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(START_SEED)
    dim = len(spec.knobs)
    first = [spec.start] + [_values(spec, x) for x in rng.random((spec.starts, dim))]
    batch = ev.evaluate(first)
    if spec.maxiter == 0:
        return "no refinement"
    best_of_batch = min(batch, key=lambda e: e.objective)
    origins = list(dict.fromkeys([spec.start, best_of_batch.values]))

    def objective(x: np.ndarray) -> float:
        j = ev.evaluate([_values(spec, x)])[0].objective
        return j if math.isfinite(j) else 1e6

    messages = []
    for values in origins:
        simplex = _simplex(_unit(spec, values))
        ev.evaluate([_values(spec, x) for x in simplex])  # one batch
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            opt = minimize(
                objective, simplex[0], method="Nelder-Mead", bounds=[(0.0, 1.0)] * dim,
                options={"maxfev": spec.maxiter, "initial_simplex": simplex,
                         "xatol": 1e-3, "fatol": 0.01},
            )  # fmt: skip
        messages.append(str(opt.message))
        messages += [f"Nelder-Mead note: {w.message}" for w in caught]
    return "; ".join(dict.fromkeys(messages))


def tune(
    base: Config,
    *,
    family: str = DEFAULT_FAMILY,
    scenarios: Sequence[str] | None = None,
    folder: str | Path | None = None,
    seeds: int = 4,
    u_max: float | None = None,
    speed_error: float | None = None,
    pole_rate: float | None = None,
    perturb: Sequence[Mapping[str, Any]] = (),
    ranges: Mapping[str, tuple[float, float] | None] | None = None,
    starts: int = 8,
    maxiter: int = 40,
    confirm: int = 8,
    progress: bool | None = None,
) -> TuneResult:
    """Search a controller family's values for the lowest suite objective; writes nothing.

    Every input is checked, and the effort estimated, before any run
    (:func:`tune_spec`); then the search of the module docstring runs (:func:`search`).

    Parameters
    ----------
    base : Config
        The rig: typically :func:`scanvib.suite.suite_base` of the user's
        configuration (mems sensors, 1 kHz, |u| ≤ 0.3, 30 s from 1 s); a
        continuous base is sampled at 1 kHz. Its own values of the family's
        knobs are the start.
    family : {'paper', 'rig'}
        α, β, T of Eq. (17), or the ``[design]`` weights of the rig controller.
    scenarios : sequence of str, optional
        Suite scenarios to measure on (default: every one, with ``folder``'s).
    folder : str or Path, optional
        A folder of the user's scenario files (:mod:`scanvib.suite`).
    seeds : int
        Seeds per scenario (1 to 50).
    u_max : float, optional
        Limit on the largest ``u_max`` metric of any run, in input units (a penalty).
    speed_error : float, optional
        Limit on ``speed_error_rms``, in m/s (default: 2 % of each scenario's V_d).
    pole_rate : float, optional
        The design model's slowest closed-loop pole must have a real part ≤
        −``pole_rate`` (1/s; a penalty).
    perturb : sequence of mapping
        Perturbed plants, each as :func:`plant_scenario` takes it, e.g.
        ``[{"plant.ks_ms": 2000.0}]``: every scenario also runs on each (worst case).
    ranges : mapping, optional
        Search box per knob, ``{"controller.beta": (lo, hi)}`` or
        ``{"design.damping": (lo, hi)}``; default
        :data:`~scanvib.tuning.spec.FAMILIES`' ranges, widened to hold the start.
    starts : int
        Random candidates in the first batch (0 to 1000).
    maxiter : int
        Most evaluations of each Nelder–Mead refinement (0: none, else ≥ knobs + 2).
    confirm : int
        Seeds beyond ``seeds`` on which the start and the search's best
        :data:`CONFIRM_TOP` candidates are judged again; the answer is the best
        of them there (0 to 50; 0: the search's best as it is).
    progress : bool or None
        A bar of the candidates simulated, on standard error (``None``: on a terminal only).

    Returns
    -------
    TuneResult
        The chosen candidate, the start judged the same way and every candidate.

    Raises
    ------
    ConfigError, ParameterError
        For a bad input, naming it (never a command-line flag), or a search
        over the machine's time or memory limits.

    Examples
    --------
    >>> from scanvib.suite import suite_base
    >>> base = suite_base().with_values("simulation", duration=1.0, window_start=0.5)
    >>> result = tune(base, scenarios=["flat"], seeds=1, starts=1, maxiter=0, confirm=0)
    >>> result.evaluations, result.best.objective <= result.start.objective
    (2, True)
    >>> tune(base, u_max=-1)
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: u_max = -1 is out of range; allowed: a number > 0
    """
    spec = tune_spec(base, family=family, scenarios=scenarios, folder=folder, seeds=seeds,
                     u_max=u_max, speed_error=speed_error, pole_rate=pole_rate, perturb=perturb,
                     ranges=ranges, starts=starts, maxiter=maxiter, confirm=confirm)  # fmt: skip
    return search(base, spec, progress)
