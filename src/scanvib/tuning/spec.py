"""What a design search looks for and what it finds (:mod:`scanvib.tuning.tune`).

A *family* is the controller whose values are searched: ``paper`` (α, β, T of
Eq. 17) or ``rig`` (the weights of the ``[design]`` section,
:class:`scanvib.config.design_params.DesignParams`). Each tuned value is a
:class:`Knob`: its ``section.key``, its default search range and the scale the
search moves on (``linear``; ``log`` for a value > 0; ``symlog``, the
sign-preserving ``asinh(v / s)`` with s a tenth of the range's largest
magnitude, for a gain of either sign).

:class:`TuneSpec` is a checked search (:func:`scanvib.tuning.tune.tune_spec`),
:class:`Evaluation` one candidate judged on the suite
(:mod:`scanvib.tuning.suite_objective`), :class:`TuneResult` the answer;
:func:`design_toml` writes the chosen configuration as TOML.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

from scanvib.config.params import Config
from scanvib.config.sources import to_toml

__all__ = [
    "DEFAULT_FAMILY",
    "FAMILIES",
    "KIND",
    "STUDY_SETS",
    "Evaluation",
    "Knob",
    "TuneResult",
    "TuneSpec",
    "design_toml",
    "from_unit",
    "to_unit",
]


class Knob(NamedTuple):
    """One tuned value: ``section.key``, its default range (in its units) and its scale."""

    key: str
    lo: float
    hi: float
    scale: str  #: "linear", "log" (values > 0) or "symlog" (either sign)
    unit: str


#: The tuned values of each family, in the order of a candidate.
FAMILIES: dict[str, tuple[Knob, ...]] = {
    "paper": (
        Knob("controller.alpha", 0.0, 200.0, "linear", "1/s"),
        Knob("controller.beta", 5.0, 400.0, "log", "1/s"),
        Knob("controller.T", 0.01, 1.0, "log", "s"),
    ),
    "rig": (
        Knob("design.ref_omega", 0.5, 20.0, "log", "rad/s"),
        Knob("design.speed_bandwidth", 0.5, 40.0, "log", "rad/s"),
        Knob("design.damping", -2.0, 2.0, "symlog", "input·s/m"),
        Knob("design.centring", -500.0, 500.0, "symlog", "input/m"),
        Knob("design.estimator_time", 0.005, 0.5, "log", "s"),
    ),
}
#: ``controller.kind`` of each family.
KIND = {"paper": "paper", "rig": "rig"}
#: The family of ``scanvib tune`` without ``--family`` (the paper's gains: the flags
#: ``--alpha-range`` ... keep their meaning).
DEFAULT_FAMILY = "paper"
#: The config field the search sets itself: the family's controller kind.
STUDY_SETS: frozenset[str] = frozenset({"controller.kind"})


def _symlog_scale(lo: float, hi: float) -> float:
    return 0.1 * max(abs(lo), abs(hi)) or 1.0


def to_unit(value: float, lo: float, hi: float, scale: str) -> float:
    """``value`` in [lo, hi] → its coordinate in [0, 1] on ``scale``.

    Examples
    --------
    >>> to_unit(20.0, 2.0, 200.0, "log"), to_unit(0.0, -5.0, 5.0, "symlog")
    (0.5, 0.5)
    """
    if scale == "log":
        return math.log(value / lo) / math.log(hi / lo)
    if scale == "symlog":
        s = _symlog_scale(lo, hi)
        a, b = math.asinh(lo / s), math.asinh(hi / s)
        return (math.asinh(value / s) - a) / (b - a)
    return (value - lo) / (hi - lo)


def from_unit(x: float, lo: float, hi: float, scale: str) -> float:
    """The inverse of :func:`to_unit`, ``x`` clipped to [0, 1].

    Examples
    --------
    >>> round(from_unit(0.5, 2.0, 200.0, "log"), 9), from_unit(1.5, 0.0, 1.0, "linear")
    (20.0, 1.0)
    """
    x = min(1.0, max(0.0, float(x)))
    if scale == "log":
        return lo * (hi / lo) ** x
    if scale == "symlog":
        s = _symlog_scale(lo, hi)
        a, b = math.asinh(lo / s), math.asinh(hi / s)
        return s * math.sinh(a + (b - a) * x)
    return lo + (hi - lo) * x


@dataclass(frozen=True)
class TuneSpec:
    """What to search for (checked by :func:`scanvib.tuning.tune.tune_spec`).

    Attributes
    ----------
    family : str
        ``paper`` or ``rig`` (:data:`FAMILIES`).
    knobs : tuple of Knob
        The tuned values with the search box in use (ranges applied).
    start : tuple of float
        The start candidate: the base configuration's own values (clipped to the box).
    scenarios : tuple of str
        Names of the suite's scenarios the objective is measured on.
    seeds : int
        Noise and plate seeds per scenario (sensors.seed = 1000 + k, surface.seed = 2000 + k).
    perturb : tuple of dict
        Plant perturbations ``{"plant": {key: value}}``: each scenario is also run
        on each perturbed plant (designs stay on the scenario's model).
    u_max, speed_error, pole_rate : float, optional
        Limits on the ``u_max`` metric (input units), on ``speed_error_rms``
        (m/s; ``None``: 2 % of each scenario's V_d) and on the slowest
        closed-loop pole of the design model (real part ≤ −pole_rate, 1/s).
    starts : int
        Random candidates (seeded, in the box) evaluated with the start in the first batch.
    maxiter : int
        Most Nelder–Mead evaluations of each of the two refinements (0: none).
    folder : str, optional
        The user's scenario files (``--scenarios DIR``), besides the shipped ones.
    confirm : int
        More seeds (after the search's) on which the start and the search's best
        candidates are judged again, and the answer chosen (0: off).
    """

    family: str = DEFAULT_FAMILY
    knobs: tuple[Knob, ...] = FAMILIES[DEFAULT_FAMILY]
    start: tuple[float, ...] = (60.0, 160.0, 0.1)
    scenarios: tuple[str, ...] = ()
    seeds: int = 4
    perturb: tuple[dict[str, dict[str, Any]], ...] = ()
    u_max: float | None = None
    speed_error: float | None = None
    pole_rate: float | None = None
    starts: int = 8
    maxiter: int = 40
    folder: str | None = None
    confirm: int = 8


@dataclass(frozen=True)
class Evaluation:
    """One candidate judged on the suite (:mod:`scanvib.tuning.suite_objective`).

    Attributes
    ----------
    values : tuple of float
        The candidate, in the order of the family's knobs.
    objective : float
        The objective J in dB (lower is better; ``inf`` when a run failed).
    mean_db : float
        Mean over the scenarios of the per-scenario dB relative to passive.
    penalty : float
        J − mean_db, dB: the sum of the penalties.
    per_scenario : dict
        Scenario name → dB relative to passive (median over seeds).
    metrics : dict
        Scenario name → worst case over seeds (and perturbed plants) of
        ``vib_rms`` (m/s²), ``u_max``, ``speed_error_rms`` (m/s), and the
        fraction of runs with a limit cycle.
    failed : int
        Runs that diverged or were refused (any makes the candidate infeasible).
    pole_real : float
        Largest real part of the design model's closed-loop poles over the scenarios, 1/s.
    """

    values: tuple[float, ...]
    objective: float
    mean_db: float
    penalty: float
    per_scenario: dict[str, float]
    metrics: dict[str, dict[str, float]]
    failed: int
    pole_real: float = math.nan

    @property
    def feasible(self) -> bool:
        """True when every run finished (no divergence or refusal)."""
        return self.failed == 0 and math.isfinite(self.objective)

    @property
    def meets_targets(self) -> bool:
        """True when no penalty applies (every target and limit met, as measured)."""
        return self.feasible and self.penalty == 0.0

    def to_dict(self, knobs: tuple[Knob, ...]) -> dict[str, Any]:
        """JSON-ready summary (dB; SI units of each knob and metric)."""
        return {
            **{k.key: v for k, v in zip(knobs, self.values, strict=True)},
            "objective_db": self.objective,
            "mean_db_vs_passive": self.mean_db,
            "penalty_db": self.penalty,
            "db_vs_passive": self.per_scenario,
            "metrics": self.metrics,
            "failed_runs": self.failed,
            "dominant_pole_real": self.pole_real,
            "feasible": self.feasible,
            "meets_targets": self.meets_targets,
        }


@dataclass(frozen=True)
class TuneResult:
    """The chosen candidate, the start under the same test, and the search effort.

    Attributes
    ----------
    best : Evaluation
        The chosen candidate: the lowest objective among the start and the
        search's best, judged on ``seeds + confirm`` seeds (on the search's seeds
        with ``confirm = 0``); ``best.feasible`` is False only if every candidate
        had a failed run.
    start : Evaluation
        The base configuration's own values, judged the same way.
    config : Config
        The base configuration with the family's kind and the chosen values
        (``scanvib simulate --config`` runs it).
    evaluations : int
        Candidates simulated in all.
    seconds : float
        Wall time of the search, s.
    optimizer_message : str
        What Nelder–Mead reported ("no refinement" with ``maxiter = 0``).
    spec : TuneSpec
        What was searched for.
    candidates : tuple of Evaluation
        Every candidate of the search, in order (judged on the search's seeds).
    confirmed : tuple of Evaluation
        The start and the search's best, judged on ``seeds + confirm`` seeds.
    """

    best: Evaluation
    start: Evaluation
    config: Config
    evaluations: int
    seconds: float
    optimizer_message: str
    spec: TuneSpec
    candidates: tuple[Evaluation, ...] = ()
    confirmed: tuple[Evaluation, ...] = ()

    def to_toml(self) -> str:
        """The chosen configuration as TOML, with the search in comments (:func:`design_toml`)."""
        return design_toml(self)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready report: the chosen candidate, the start, every candidate and the effort."""
        k = self.spec.knobs
        return {
            "family": self.spec.family,
            "scenarios": list(self.spec.scenarios),
            "seeds": self.spec.seeds,
            "confirm_seeds": self.spec.confirm,
            "perturb": list(self.spec.perturb),
            "search_box": {x.key: [x.lo, x.hi, x.scale] for x in k},
            "chosen": self.best.to_dict(k),
            "start": self.start.to_dict(k),
            "candidates_simulated": self.evaluations,
            "seconds": self.seconds,
            "optimizer": self.optimizer_message,
            "candidates": [e.to_dict(k) for e in self.candidates],
            "confirmed": [e.to_dict(k) for e in self.confirmed],
        }


def design_toml(result: TuneResult) -> str:
    """The chosen configuration as TOML (``scanvib simulate --config`` reads it)."""
    b, s, spec = result.best, result.start, result.spec
    chosen = ", ".join(f"{k.key} = {v:.6g}" for k, v in zip(spec.knobs, b.values, strict=True))
    dbs = ", ".join(f"{name} {db:+.2f}" for name, db in b.per_scenario.items())
    lines = [
        f"# scanvib tune --family {spec.family}: the lowest objective on the long-scan suite",
        f"#   ({len(spec.scenarios)} scenarios x {spec.seeds} seeds, confirmed on "
        f"{spec.seeds + spec.confirm}"
        f"{f' x {1 + len(spec.perturb)} plants' if spec.perturb else ''}; "
        "mean dB vs passive + penalties).",
        f"# chosen: {chosen}",
        f"# objective {b.objective:.4g} dB (start: {s.objective:.4g} dB); dB vs passive: {dbs}",
        "",
    ]
    return "\n".join(lines) + to_toml(result.config)
