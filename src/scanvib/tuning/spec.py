"""What a design search looks for and what it finds (:mod:`scanvib.tuning.tune`).

:class:`TuneSpec` is a checked search (:func:`scanvib.tuning.tune.tune_spec`),
:class:`Evaluation` one design judged on every plant, :class:`TuneResult`
the answer; :func:`design_toml` writes the chosen configuration as TOML.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from scanvib.config.params import Config
from scanvib.config.sources import to_toml

__all__ = [
    "DEFAULT_BOUNDS",
    "STUDY_SETS",
    "TUNED",
    "Evaluation",
    "TuneResult",
    "TuneSpec",
    "design_toml",
]

#: The tuned gains, in the order of a design (α, β, T).
TUNED = ("alpha", "beta", "T")
#: Default search box: α in 1/s, β in 1/s, T in s.
DEFAULT_BOUNDS = {"alpha": (0.0, 200.0), "beta": (5.0, 400.0), "T": (0.01, 1.0)}
#: The config fields the search sets itself: the tuned gains. A user's α, β or T
#: would have no effect (the search box is ``ranges``).
STUDY_SETS: frozenset[str] = frozenset(f"controller.{k}" for k in TUNED)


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


@dataclass(frozen=True)
class TuneResult:
    """The chosen design, the paper's design under the same test, and the search effort.

    Attributes
    ----------
    best : Evaluation
        The chosen design (``best.feasible`` is False only if no design seen
        meets the constraints).
    paper : Evaluation
        The paper's design (α = 60 1/s, β = 160 1/s, T = 0.1 s) judged the same way.
    config : Config
        The base configuration with the chosen gains.
    evaluations, coarse_evaluations : int
        Designs simulated in all, and in the coarse grid.
    optimizer_message : str
        What COBYLA reported ("no refinement" with ``maxiter = 0``).
    spec : TuneSpec, optional
        What was searched for.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.tuning.tune import tune
    >>> base = PRESETS["paper"].with_values("simulation", duration=0.5, dt=1e-3,
    ...                                     window_start=0.2)
    >>> result = tune(base, coarse=2, maxiter=0)
    >>> sorted(result.to_dict())
    ['chosen', 'coarse_designs', 'designs_simulated', 'optimizer', 'paper_design']
    >>> result.optimizer_message, result.best.vib_rms <= result.paper.vib_rms
    ('no refinement', True)
    >>> result.to_toml().splitlines()[0]
    '# scanvib tune: the design with the lowest worst-case vib_rms meeting'
    """

    best: Evaluation
    paper: Evaluation
    config: Config
    evaluations: int
    coarse_evaluations: int
    optimizer_message: str
    spec: TuneSpec | None = None

    def to_toml(self) -> str:
        """The chosen configuration as TOML, with the search in comments (:func:`design_toml`)."""
        return design_toml(self, self.spec if self.spec is not None else TuneSpec())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready report."""
        return {
            "chosen": self.best.to_dict(),
            "paper_design": self.paper.to_dict(),
            "designs_simulated": self.evaluations,
            "coarse_designs": self.coarse_evaluations,
            "optimizer": self.optimizer_message,
        }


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
