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
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scanvib.config.params import PRESETS, Config
from scanvib.config.runs import normalize
from scanvib.config.sources import apply, split_key, to_toml
from scanvib.errors import ConfigError, ParameterError
from scanvib.sim.batch import simulate_many
from scanvib.sim.budget import check_cost, check_run, run_cost
from scanvib.sim.metrics import METRIC_NAMES

TUNED = ("alpha", "beta", "T")
#: Default search box: α in 1/s, β in 1/s, T in s.
DEFAULT_BOUNDS = {"alpha": (0.0, 200.0), "beta": (5.0, 400.0), "T": (0.01, 1.0)}
_LOG = {"alpha": False, "beta": True, "T": True}
#: The config fields the search sets itself: the tuned gains. A user's α, β or T
#: would have no effect (the search box is ``--alpha-range`` etc.).
STUDY_SETS: frozenset[str] = frozenset(f"controller.{k}" for k in TUNED)
_U, _SPEED, _RMS = (METRIC_NAMES.index(k) for k in ("u_max", "speed_error_final", "vib_rms"))


@dataclass(frozen=True)
class TuneSpec:
    """What to search for.

    Attributes
    ----------
    u_max, speed_error, pole_rate : float, optional
        Limits on ``u_max``, on ``|speed_error_final|`` (m/s) and the minimal
        decay rate of the dominant pole (1/s).
    scenarios : tuple of dict
        Plant perturbations ``{"plant": {key: value}}``; the nominal plant is
        always included.
    bounds : dict
        Search box per tuned key (``alpha``, ``beta``, ``T``).
    coarse : int
        Grid points per key in the coarse sweep.
    maxiter : int
        Most COBYLA iterations of each refinement.
    starts : int
        Refinements from this many of the best grid designs (plus the paper's
        design when it lies inside the search box).
    """

    u_max: float | None = None
    speed_error: float | None = None
    pole_rate: float | None = None
    scenarios: tuple[dict[str, dict[str, Any]], ...] = ()
    bounds: dict[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_BOUNDS))
    coarse: int = 5
    maxiter: int = 60
    starts: int = 3


#: Pessimistic time of one pole computation (:func:`scanvib.analysis.stability.max_real_part`), s.
SECONDS_PER_POLE = 4e-3
#: Memory of one design while the coarse grid is simulated: its configuration
#: on each plant, its batch row and its :class:`Evaluation`, bytes.
BYTES_PER_DESIGN = 3000.0
#: Fewest COBYLA iterations of a refinement: the number of tuned gains + 2
#: (SciPy raises a smaller ``maxiter`` to this, with a warning, so it could not
#: take effect).
MIN_MAXITER = len(TUNED) + 2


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
        allowed="a smaller coarse, shorter runs or fewer --perturb plants",
    )
    check_cost(
        f"maxiter = {spec.maxiter} ({spec.starts + 1} refinements of up to {spec.maxiter} "
        f"designs on {plants} plant(s), after the {grid} of the coarse grid)",
        nbytes=(grid + refined) * plants * BYTES_PER_DESIGN + run_bytes,
        seconds=(grid + 1 + refined) * per_design,
        allowed="a smaller maxiter, a smaller coarse or shorter runs",
    )


@dataclass(frozen=True)
class Evaluation:
    """One design, simulated on every plant scenario (worst cases)."""

    design: tuple[float, float, float]
    vib_rms: float
    u_max: float
    speed_error: float
    pole_real: float
    violation: float
    margins: tuple[float, ...] = ()

    @property
    def feasible(self) -> bool:
        """True when every constraint holds (as measured)."""
        return self.violation == 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (units: 1/s, 1/s, s; m/s²; input units; m/s; 1/s)."""
        return {
            **dict(zip(TUNED, self.design, strict=True)),
            "vib_rms": self.vib_rms,
            "u_max": self.u_max,
            "abs_speed_error_final": self.speed_error,
            "dominant_pole_real": self.pole_real,
            "feasible": self.feasible,
            "violation": self.violation,
        }


def parse_perturbation(text: str, base: Config) -> dict[str, dict[str, Any]]:
    """``plant.ks_ms=*0.8,plant.d=1.2`` → a plant scenario (``*f`` scales the base value)."""
    out: dict[str, dict[str, Any]] = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(
                f"--perturb {text!r} is invalid; allowed: plant.KEY=VALUE|*FACTOR,..."
            )
        section, name = split_key(key.strip())
        if section != "plant":
            raise ConfigError(f"--perturb key {key.strip()} is not a plant key")
        value = value.strip()
        if value.startswith("*"):
            try:
                factor = float(value[1:])
            except ValueError:
                raise ConfigError(f"--perturb factor {value!r} is not a number") from None
            value = getattr(base.plant, name) * factor
        out.setdefault(section, {})[name] = normalize(f"plant.{name}", value)
    apply(base, out)  # validates the combination
    return out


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


@dataclass(frozen=True)
class TuneResult:
    """The chosen design, the paper's design under the same test, and the search effort."""

    best: Evaluation
    paper: Evaluation
    config: Config
    evaluations: int
    coarse_evaluations: int
    optimizer_message: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready report."""
        return {
            "chosen": self.best.to_dict(),
            "paper_design": self.paper.to_dict(),
            "designs_simulated": self.evaluations,
            "coarse_designs": self.coarse_evaluations,
            "optimizer": self.optimizer_message,
        }


def tune(base: Config, spec: TuneSpec) -> TuneResult:
    """Search α, β and T (see the module docstring).

    Parameters
    ----------
    base : Config
        Everything but the tuned gains (plant, reference, time grid, window).
    spec : TuneSpec
        Constraints, perturbations, search box and effort.

    Returns
    -------
    TuneResult
        Best feasible design (``best.feasible`` is False only if no design
        seen meets the constraints).
    """
    from scipy.optimize import minimize

    ev = Evaluator(base, spec)
    check_effort(base, spec)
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
        best, paper, base.with_values("controller", **values), len(ev.seen), n_coarse, message
    )


def _inside(bounds: dict[str, tuple[float, float]], design: tuple[float, ...]) -> bool:
    return all(
        lo <= v <= hi for (lo, hi), v in zip((bounds[k] for k in TUNED), design, strict=True)
    )


def _unit(bounds: tuple[float, float], value: float, log: bool) -> float:
    lo, hi = bounds
    if log:
        return math.log(value / lo) / math.log(hi / lo)
    return (value - lo) / (hi - lo)


def parse_range(text: str, key: str) -> tuple[float, float]:
    """``lo:hi`` → (lo, hi) for a search range."""
    lo, sep, hi = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return float(lo), float(hi)
    except ValueError:
        raise ConfigError(f"--{key}-range {text!r} is invalid; allowed: LO:HI") from None


def design_toml(result: TuneResult, spec: TuneSpec) -> str:
    """The chosen configuration as TOML (``scanvib simulate --config`` reads it)."""
    b, p = result.best, result.paper
    lines = [
        "# scanvib tune: the design with the lowest worst-case vib_rms meeting",
        f"#   u_max <= {spec.u_max}, |speed_error_final| <= {spec.speed_error} m/s,",
        f"#   dominant pole real part <= -{spec.pole_rate} 1/s"
        f" (None = unconstrained), over {1 + len(spec.scenarios)} plant(s).",
        f"# chosen: alpha = {b.design[0]:.6g}, beta = {b.design[1]:.6g}, T = {b.design[2]:.6g};"
        f" vib_rms {b.vib_rms:.4g} m/s^2 (paper design: {p.vib_rms:.4g})",
        "",
    ]
    return "\n".join(lines) + to_toml(result.config)


def run_tune(
    base: Config,
    out: str,
    *,
    u_max: float | None = None,
    speed_error: float | None = None,
    pole_rate: float | None = None,
    perturb: Sequence[str] = (),
    ranges: dict[str, str | None] | None = None,
    coarse: int = 5,
    maxiter: int = 60,
    report: str | None = None,
) -> TuneResult:
    """Validate the inputs, tune, and write the design TOML (and a JSON report).

    Raises
    ------
    ConfigError
        For bad limits or ranges, or when no design meets the constraints.
    """
    from scanvib.io.files import check_file_target, provenance, write_json, write_text

    for name, limit in (("u-max", u_max), ("speed-error", speed_error), ("pole-rate", pole_rate)):
        if limit is not None and not (math.isfinite(limit) and limit > 0):
            raise ConfigError(f"--{name} {limit!r} is out of range; allowed: a number > 0")
    if coarse < 2:
        raise ConfigError(f"coarse = {coarse} is out of range; allowed: >= 2 grid points a gain")
    if not (maxiter == 0 or maxiter >= MIN_MAXITER):
        raise ConfigError(
            f"maxiter = {maxiter} is out of range; allowed: 0 (no refinement) or >= "
            f"{MIN_MAXITER} (COBYLA needs the number of gains + 2 evaluations)"
        )
    bounds = dict(DEFAULT_BOUNDS)
    for key, text in (ranges or {}).items():
        if text:
            bounds[key] = parse_range(text, key)
    scenarios = tuple(parse_perturbation(p, base) for p in perturb)
    spec = TuneSpec(u_max, speed_error, pole_rate, scenarios, bounds, coarse, maxiter)
    Evaluator(base, spec)  # checks the base and the ranges before the long part
    check_effort(base, spec)
    check_file_target(out)
    if report:
        check_file_target(report)
    result = tune(base, spec)
    if not result.best.feasible:
        raise ConfigError(
            f"no design meets the constraints (least violation {result.best.violation:.3g} at "
            f"alpha={result.best.design[0]:.4g}, beta={result.best.design[1]:.4g}, "
            f"T={result.best.design[2]:.4g}); loosen a limit or widen the ranges"
        )
    write_text(out, design_toml(result, spec))
    if report:
        write_json(report, provenance(result.config, **result.to_dict()))
    return result
