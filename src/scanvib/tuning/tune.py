"""Design search: α, β and T that minimise vibration under the user's constraints.

The objective is ``vib_rms`` (m/s², the RMS of x̃̈_s over the scan window).
The constraints, each optional:

* ``u_max`` ≤ a limit (input units);
* ``|speed_error_final|`` ≤ a limit (m/s);
* the dominant closed-loop pole at least as fast as a rate r (1/s): the
  largest real part of the linearised loop's poles
  (:func:`scanvib.analysis.stability.max_real_part`) ≤ −r;
* robustness: every constraint and the objective are taken as the worst case
  over the nominal plant and a set of plant perturbations.

The search is a coarse grid (α linear, β and T logarithmic), run through the
batch kernel, then a local refinement from the best grid point with SciPy's
COBYLA (derivative-free: the dead zone makes the metrics non-smooth),
started from the few best grid designs and from the paper's design. Every
design the search touches is simulated, so the answer is the best design seen
that meets every constraint as measured, never an extrapolation.

:func:`tune` takes Python values and writes nothing; ``scanvib tune`` parses
its flags (:mod:`scanvib.cli.parsing`) and writes the design TOML and report.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from scanvib.config.params import PRESETS, Config
from scanvib.config.sources import apply
from scanvib.errors import ConfigError, ParameterError
from scanvib.io.progress import progress_bar
from scanvib.sim.batch import simulate_many
from scanvib.sim.budget import check_cost, check_run, run_cost
from scanvib.sim.metrics import METRIC_NAMES
from scanvib.tuning.spec import (
    DEFAULT_BOUNDS,
    STUDY_SETS,
    TUNED,
    Evaluation,
    TuneResult,
    TuneSpec,
    design_toml,
)
from scanvib.tuning.tune_inputs import (
    MIN_MAXITER,
    check_limits,
    plant_scenario,
    search_bounds,
)

__all__ = [
    "BYTES_PER_DESIGN",
    "DEFAULT_BOUNDS",
    "MIN_MAXITER",
    "SECONDS_PER_POLE",
    "STUDY_SETS",
    "TUNED",
    "Evaluation",
    "Evaluator",
    "TuneResult",
    "TuneSpec",
    "check_effort",
    "check_limits",
    "design_toml",
    "plant_scenario",
    "search",
    "tune",
    "tune_spec",
]

_LOG = {"alpha": False, "beta": True, "T": True}
_U, _SPEED, _RMS = (METRIC_NAMES.index(k) for k in ("u_max", "speed_error_final", "vib_rms"))


#: Pessimistic time of one pole computation (:func:`scanvib.analysis.stability.max_real_part`), s.
SECONDS_PER_POLE = 4e-3
#: Memory of one design while the coarse grid is simulated: its configuration
#: on each plant, its batch row and its :class:`Evaluation`, bytes.
BYTES_PER_DESIGN = 3000.0


def check_effort(base: Config, spec: TuneSpec) -> None:
    """Refuse a search whose estimated time or memory is over the limits (before any run).

    The search simulates ``coarse³`` grid designs, then up to ``maxiter``
    designs in each of ``starts + 1`` refinements, each on every plant
    scenario (:func:`scanvib.sim.budget.run_cost` of the base run), plus a pole
    computation per configuration when ``pole_rate`` is set.

    Raises
    ------
    ParameterError
        Naming ``coarse`` or ``maxiter``, the estimate and the limit.
    """
    if 0 < spec.maxiter < MIN_MAXITER:
        raise ParameterError(
            f"maxiter = {spec.maxiter} is out of range; allowed: 0 (no refinement) or >= "
            f"{MIN_MAXITER} (COBYLA needs the number of gains + 2 evaluations)"
        )
    plants = 1 + len(spec.scenarios)
    check_run(base)  # one run alone, named by its field
    _, run_seconds = run_cost(base)
    per_design = plants * (run_seconds + (SECONDS_PER_POLE if spec.pole_rate is not None else 0))
    grid = max(2, spec.coarse) ** 3
    refined = (spec.starts + 1) * spec.maxiter
    run_bytes, _ = run_cost(base)
    check_cost(
        f"coarse = {spec.coarse} ({grid} designs on {plants} plant(s))",
        nbytes=grid * plants * BYTES_PER_DESIGN + run_bytes,
        seconds=(grid + 1) * per_design,
        allowed="a smaller coarse, shorter runs or fewer plants in perturb",
    )
    check_cost(
        f"maxiter = {spec.maxiter} ({spec.starts + 1} refinements of up to {spec.maxiter} "
        f"designs on {plants} plant(s), after the {grid} of the coarse grid)",
        nbytes=(grid + refined) * plants * BYTES_PER_DESIGN + run_bytes,
        seconds=(grid + 1 + refined) * per_design,
        allowed="a smaller maxiter, a smaller coarse or shorter runs",
    )


class Evaluator:
    """Simulates designs on every scenario and keeps every result."""

    def __init__(self, base: Config, spec: TuneSpec) -> None:
        if base.controller.kind != "paper":
            raise ConfigError("tune needs controller.kind = paper (a passive run has no gains)")
        for key, (lo, hi) in spec.bounds.items():
            if key not in TUNED or not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
                raise ConfigError(f"search range of {key} = {lo:g}:{hi:g} is invalid")
            if _LOG[key] and lo <= 0:
                raise ConfigError(f"search range of {key} must be > 0 (searched on a log scale)")
        self.base, self.spec = base, spec
        self.plants = [base] + [apply(base, s) for s in spec.scenarios]
        self.seen: dict[tuple[float, float, float], Evaluation] = {}
        self.bar: Any = None  # a progress bar counting designs simulated (``update(n)``)
        if spec.pole_rate is not None:
            from scanvib.analysis.stability import max_real_part

            self._pole = max_real_part
        else:
            self._pole = None

    def design(self, x: Sequence[float]) -> tuple[float, float, float]:
        """Unit-cube coordinates → (α, β, T)."""
        out = []
        for key, xi in zip(TUNED, np.clip(x, 0.0, 1.0), strict=True):
            lo, hi = self.spec.bounds[key]
            out.append(lo * (hi / lo) ** xi if _LOG[key] else lo + (hi - lo) * xi)
        return tuple(float(v) for v in out)  # type: ignore[return-value]

    def configs(self, design: tuple[float, float, float]) -> list[Config]:
        """The design on every plant scenario."""
        values = dict(zip(TUNED, design, strict=True))
        return [p.with_values("controller", **values) for p in self.plants]

    def evaluate(self, designs: list[tuple[float, float, float]]) -> list[Evaluation]:
        """Simulate the designs not seen yet (one batch) and return all of them."""
        new = [d for d in dict.fromkeys(designs) if d not in self.seen]
        if new:
            configs = [c for d in new for c in self.configs(d)]
            batch = simulate_many(configs)
            k = len(self.plants)
            for i, d in enumerate(new):
                rows = batch.metrics[i * k : (i + 1) * k]
                broke = bool(np.any(np.isfinite(batch.diverged_at[i * k : (i + 1) * k])))
                self.seen[d] = self._judge(d, rows, broke, configs[i * k : (i + 1) * k])
            if self.bar is not None:
                self.bar.update(len(new))
        return [self.seen[d] for d in designs]

    def _judge(
        self, d: tuple[float, float, float], rows: np.ndarray, broke: bool, configs: list[Config]
    ) -> Evaluation:
        s = self.spec
        rms = float(np.max(rows[:, _RMS]))
        u = float(np.max(rows[:, _U]))
        speed = float(np.max(np.abs(rows[:, _SPEED])))
        pole = max(self._pole(c) for c in configs) if self._pole else math.nan
        margins = []  # relative slack of each constraint, > 0 inside
        if s.u_max is not None:
            margins.append(1.0 - u / s.u_max)
        if s.speed_error is not None:
            margins.append(1.0 - speed / s.speed_error)
        if s.pole_rate is not None:
            margins.append(-(pole + s.pole_rate) / s.pole_rate)
        if broke or not math.isfinite(rms) or not all(math.isfinite(m) for m in margins):
            margins = [-1e3] * max(1, len(margins))
        violation = sum(max(0.0, -m) for m in margins)
        return Evaluation(d, rms, u, speed, pole, violation, tuple(margins))

    def best(self) -> Evaluation:
        """Lowest worst-case vib_rms among feasible designs, else the least violating."""
        return min(self.seen.values(), key=lambda e: (e.violation, e.vib_rms))


def search(base: Config, spec: TuneSpec, progress: bool | None = None) -> TuneResult:
    """Search α, β and T for a checked :class:`TuneSpec` (see :func:`tune`).

    Parameters
    ----------
    base : Config
        Everything but the tuned gains (plant, reference, time grid, window).
    spec : TuneSpec
        Constraints, perturbations, search box and effort (:func:`tune_spec`).
    progress : bool or None
        A bar of the designs simulated, on standard error
        (:func:`scanvib.io.progress.progress_bar`; ``None``: on a terminal only).

    Returns
    -------
    TuneResult
        Best feasible design (``best.feasible`` is False only if no design
        seen meets the constraints).
    """
    ev = Evaluator(base, spec)
    check_effort(base, spec)
    expected = 1 + max(2, spec.coarse) ** 3 + (spec.starts + 1) * spec.maxiter
    with progress_bar(expected, "tune", progress, unit="design") as bar:
        ev.bar = bar
        return _search(ev, spec)


def _search(ev: Evaluator, spec: TuneSpec) -> TuneResult:
    """The coarse grid, then COBYLA from its best designs (the body of :func:`search`)."""
    from scipy.optimize import minimize

    base = ev.base
    c = PRESETS["paper"].controller
    paper = ev.evaluate([(c.alpha, c.beta, c.T)])[0]
    axis = np.linspace(0.0, 1.0, max(2, spec.coarse))
    grid = [ev.design(x) for x in itertools.product(axis, repeat=3)]
    ev.evaluate(grid)
    n_coarse = len(ev.seen)

    def run(x: np.ndarray) -> Evaluation:
        return ev.evaluate([ev.design(x)])[0]

    def objective(x: np.ndarray) -> float:
        e = run(x)
        return math.log(e.vib_rms) if math.isfinite(e.vib_rms) and e.vib_rms > 0 else 1e3

    def margins(x: np.ndarray) -> list[float]:
        return list(run(x).margins) or [0.0]

    # Refine from the best few grid designs (and the paper's, when inside the box).
    on_grid = set(grid)
    ranked = sorted(ev.seen.values(), key=lambda e: (e.violation, e.vib_rms))
    starts = [e.design for e in ranked if e.design in on_grid][: spec.starts]
    if _inside(spec.bounds, paper.design):
        starts.append(paper.design)
    messages = []
    for design in dict.fromkeys(starts) if spec.maxiter > 0 else ():
        x0 = [_unit(spec.bounds[k], v, _LOG[k]) for k, v in zip(TUNED, design, strict=True)]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            opt = minimize(
                objective, np.array(x0), method="COBYLA",
                constraints=[{"type": "ineq", "fun": margins}], bounds=[(0.0, 1.0)] * 3,
                options={"maxiter": spec.maxiter, "rhobeg": 0.5 / max(2, spec.coarse - 1)},
            )  # fmt: skip
        messages.append(str(opt.message))
        # SciPy's own notes (none are expected with maxiter >= MIN_MAXITER) go into
        # the report's optimizer message, not to the terminal.
        messages += [f"COBYLA note: {w.message}" for w in caught]
    message = "; ".join(dict.fromkeys(messages)) or "no refinement"
    best = ev.best()
    values = dict(zip(TUNED, best.design, strict=True))
    return TuneResult(
        best, paper, base.with_values("controller", **values), len(ev.seen), n_coarse, message,
        spec,
    )  # fmt: skip


def _inside(bounds: dict[str, tuple[float, float]], design: tuple[float, ...]) -> bool:
    return all(
        lo <= v <= hi for (lo, hi), v in zip((bounds[k] for k in TUNED), design, strict=True)
    )


def _unit(bounds: tuple[float, float], value: float, log: bool) -> float:
    lo, hi = bounds
    if log:
        return math.log(value / lo) / math.log(hi / lo)
    return (value - lo) / (hi - lo)


def tune_spec(
    base: Config,
    *,
    u_max: float | None = None,
    speed_error: float | None = None,
    pole_rate: float | None = None,
    perturb: Sequence[Mapping[str, Any]] = (),
    ranges: Mapping[str, tuple[float, float] | None] | None = None,
    coarse: int = 5,
    maxiter: int = 60,
) -> TuneSpec:
    """Check every input of :func:`tune` and the search's effort; nothing is simulated.

    The arguments are those of :func:`tune`.

    Raises
    ------
    ConfigError, ParameterError
        Naming the argument or field (``u_max``, ``ranges['controller.beta']``,
        ``plant.ks_ms``, ``coarse``, ...).

    Examples
    --------
    >>> spec = tune_spec(PRESETS["paper"], u_max=0.6, ranges={"controller.beta": (50, 300)})
    >>> spec.bounds["beta"], spec.coarse
    ((50.0, 300.0), 5)
    """
    check_limits(u_max=u_max, speed_error=speed_error, pole_rate=pole_rate, coarse=coarse,
                 maxiter=maxiter)  # fmt: skip
    bounds = search_bounds(ranges)
    if isinstance(perturb, Mapping | str):
        raise ConfigError(
            f"perturb = {perturb!r} is invalid; allowed: a sequence of plant perturbations "
            "(mappings)"
        )
    scenarios = tuple(plant_scenario(base, p, i) for i, p in enumerate(perturb))
    spec = TuneSpec(u_max, speed_error, pole_rate, scenarios, bounds, coarse, maxiter)
    Evaluator(base, spec)  # checks the base and the ranges before the long part
    check_effort(base, spec)
    return spec


def tune(
    base: Config,
    *,
    u_max: float | None = None,
    speed_error: float | None = None,
    pole_rate: float | None = None,
    perturb: Sequence[Mapping[str, Any]] = (),
    ranges: Mapping[str, tuple[float, float] | None] | None = None,
    coarse: int = 5,
    maxiter: int = 60,
    progress: bool | None = None,
) -> TuneResult:
    """Search α, β and T for the least vibration under constraints; writes nothing.

    Every input is checked, and the effort estimated, before any run
    (:func:`tune_spec`); then the coarse grid and the COBYLA refinements run
    (:func:`search`; see the module docstring).

    Parameters
    ----------
    base : Config
        Everything but the tuned gains (plant, reference, time grid, scan
        window); ``controller.kind`` must be ``"paper"``.
    u_max : float, optional
        Limit on the worst-case ``u_max`` metric, in input units.
    speed_error : float, optional
        Limit on the worst-case ``|speed_error_final|``, in m/s.
    pole_rate : float, optional
        The dominant closed-loop pole must have a real part ≤ −``pole_rate`` (1/s).
    perturb : sequence of mapping
        Perturbed plants judged with the nominal one (worst case), each as
        :func:`plant_scenario` takes it, e.g. ``[{"plant.ks_ms": 2000.0}]``.
    ranges : mapping, optional
        Search box per gain, ``{"controller.alpha": (lo, hi), ...}``
        (1/s, 1/s, s); default :data:`DEFAULT_BOUNDS`. β and T are searched
        on a log scale, so their ranges must be > 0.
    coarse : int
        Grid points per gain of the coarse sweep (≥ 2).
    maxiter : int
        Most COBYLA iterations per refinement (0: none, else ≥ :data:`MIN_MAXITER`).
    progress : bool or None
        A bar of the designs simulated, on standard error (``None``: on a terminal only).

    Returns
    -------
    TuneResult
        ``best.feasible`` is False when no design seen meets the constraints.

    Raises
    ------
    ConfigError, ParameterError
        For a bad input, naming it (never a command-line flag), or a search
        over the machine's time or memory limits.

    Examples
    --------
    >>> base = PRESETS["paper"].with_values("simulation", duration=0.5, dt=1e-3,
    ...                                     window_start=0.2)
    >>> result = tune(base, u_max=2.0, coarse=2, maxiter=0)
    >>> result.evaluations, result.best.feasible
    (9, True)
    >>> tune(base, u_max=-1)
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: u_max = -1 is out of range; allowed: a number > 0
    """
    spec = tune_spec(base, u_max=u_max, speed_error=speed_error, pole_rate=pole_rate,
                     perturb=perturb, ranges=ranges, coarse=coarse, maxiter=maxiter)  # fmt: skip
    return search(base, spec, progress)
