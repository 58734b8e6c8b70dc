"""The objective of ``scanvib tune``: a candidate on the long-scan suite, against passive.

Every candidate is run on each chosen scenario of :mod:`scanvib.suite` (the
scenario's plant, ``config``, under a design made on its model, ``nominal``,
with :func:`scanvib.discrete.sampled.design_discrete`), for ``seeds`` seeds
(``sensors.seed = 1000 + k``, ``surface.seed = 2000 + k``, k = 0 … seeds − 1) and
on each perturbed plant of ``perturb`` (the design stays on the model). The
reference is the velocity-matched passive input on the same runs (same seeds,
same plate), ``design_discrete`` of the model with ``controller.kind = "passive"``
and ``passive_input`` matched: u = (c_t/b_t)·V_cmd.

Objective J, in dB (lower is better)
------------------------------------
For scenario s, seed k and plant p, ``db[s,k,p] = 20·log10(vib_rms / vib_rms_passive)``
(vib_rms: RMS of x̃̈_s over the scored window, m/s²). Per scenario,

* r_s = median over seeds of the worst plant's dB, and w_s the worst dB over its runs;
* v_s = median over seeds of the worst plant's ``speed_error_rms`` (m/s), against the
  limit ``speed_error`` (default :data:`SPEED_FRACTION` × the scenario's V_d);
* c_s = the fraction of the scenario's runs with a detected limit cycle;

and ::

    J = mean_s r_s
        + LOUD_WEIGHT  · Σ_s max(0, w_s − LOUD_MARGIN_DB)      any run > 1 dB over passive
        + CYCLE_PENALTY · Σ_s c_s                               limit cycles
        + SPEED_WEIGHT · Σ_s max(0, v_s / limit − 1)            speed error over the limit
        + LIMIT_WEIGHT · max(0, max u_max / u_max_limit − 1)    with a u_max limit
        + LIMIT_WEIGHT · max(0, (Re p_max + rate) / rate)       with a pole-rate limit

where Re p_max is the largest real part of the design model's closed-loop poles
over the scenarios (1/s). A candidate with any run that diverged or was refused
is infeasible: J = +inf. The loud penalty takes the worst seed, not the median:
on the rig a design can be bimodal over seeds (measured: the ``mode_+20`` dB of one
design was −5 or +5 dB by seed), and a median over few seeds hides that. The
penalties are in dB of J: 10 dB per dB over the margin, 10 dB per scenario that
cycles in every run, 10 dB per 100 % over a limit.

:class:`SuiteObjective` runs all the runs of a list of candidates (candidates ×
scenarios × seeds × plants) in one call of :func:`scanvib.sim.batch.simulate_many`;
:func:`score` is the arithmetic above on the metrics, alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from scanvib.analysis.stability import max_real_part
from scanvib.config.params import Config
from scanvib.config.sources import apply, split_key
from scanvib.discrete.rig_design import closed_loop_poles
from scanvib.discrete.sampled import DiscreteDesign, design_discrete
from scanvib.errors import SimulationError
from scanvib.sim.batch import simulate_many
from scanvib.sim.metrics import METRIC_NAMES
from scanvib.suite import load_suite, sampled_base, seeded
from scanvib.tuning.spec import KIND, Evaluation, Knob, TuneSpec

__all__ = [
    "CYCLE_PENALTY",
    "LIMIT_WEIGHT",
    "LOUD_MARGIN_DB",
    "LOUD_WEIGHT",
    "SPEED_FRACTION",
    "SPEED_WEIGHT",
    "Run",
    "SuiteObjective",
    "candidate_config",
    "passive_design",
    "pole_real",
    "score",
    "suite_runs",
]

#: A scenario louder than passive by more than this is penalised, dB.
LOUD_MARGIN_DB = 1.0
#: dB of J per dB over :data:`LOUD_MARGIN_DB`, per scenario.
LOUD_WEIGHT = 10.0
#: dB of J per scenario whose every run holds a limit cycle (× the fraction that do).
CYCLE_PENALTY = 10.0
#: Default limit on ``speed_error_rms``, as a fraction of the scenario's V_d.
SPEED_FRACTION = 0.02
#: dB of J per 100 % of ``speed_error_rms`` over its limit, per scenario.
SPEED_WEIGHT = 10.0
#: dB of J per 100 % over the ``u_max`` limit, or per ``pole_rate`` of the pole over its limit.
LIMIT_WEIGHT = 10.0

_VIB, _U, _SPEED, _CYCLE = (
    METRIC_NAMES.index(k) for k in ("vib_rms", "u_max", "speed_error_rms", "limit_cycle")
)


class Run(NamedTuple):
    """One run of a candidate: scenario, seed index, plant index (0: the scenario's own)."""

    scenario: str
    seed: int
    plant: int
    config: Config  #: the plant that is run
    nominal: Config  #: the model the design is made on


def suite_runs(base: Config, spec: TuneSpec) -> list[Run]:
    """The runs of one candidate: scenarios × seeds × plants (:class:`Run`), in that order.

    Examples
    --------
    >>> from scanvib.suite import suite_base
    >>> runs = suite_runs(suite_base(), TuneSpec(scenarios=("flat", "rough"), seeds=2))
    >>> [(r.scenario, r.seed, r.config.sensors.seed) for r in runs]
    [('flat', 0, 1000), ('flat', 1, 1001), ('rough', 0, 1000), ('rough', 1, 1001)]
    """
    out = []
    for s in load_suite(sampled_base(base), spec.folder, spec.scenarios or None):
        for k in range(spec.seeds):
            config, nominal = seeded(s.config, k), seeded(s.nominal, k)
            out.append(Run(s.name, k, 0, config, nominal))
            for p, plant in enumerate(spec.perturb, start=1):
                out.append(Run(s.name, k, p, apply(config, plant), nominal))
    return out


def candidate_config(
    config: Config, family: str, knobs: Sequence[Knob], values: Sequence[float]
) -> Config:
    """``config`` with the family's controller kind and the candidate's values.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.tuning.spec import FAMILIES
    >>> c = candidate_config(PRESETS["mems"], "paper", FAMILIES["paper"], (10.0, 20.0, 0.3))
    >>> c.controller.kind, c.controller.alpha, c.controller.T
    ('paper', 10.0, 0.3)
    """
    sections: dict[str, dict[str, Any]] = {"controller": {"kind": KIND[family]}}
    for knob, value in zip(knobs, values, strict=True):
        section, key = split_key(knob.key)
        sections.setdefault(section, {})[key] = float(value)
    return apply(config, sections)


def passive_design(nominal: Config) -> DiscreteDesign:
    """The velocity-matched passive input designed on ``nominal`` (the reference of J)."""
    return design_discrete(nominal.with_values("controller", kind="passive", passive_input=None))


def pole_real(nominal: Config) -> float:
    """Largest real part of the closed-loop poles of a candidate's design model, 1/s."""
    if nominal.controller.kind == "rig":
        return float(np.max(closed_loop_poles(nominal).real))
    return max_real_part(nominal)


def score(
    values: tuple[float, ...],
    runs: Sequence[Run],
    metrics: np.ndarray,
    passive_vib: np.ndarray,
    failed: np.ndarray,
    spec: TuneSpec,
    pole: float = math.nan,
) -> Evaluation:
    """J of one candidate from its runs' metrics (the module docstring's formula).

    Parameters
    ----------
    values : tuple of float
        The candidate.
    runs : sequence of Run
        Its runs (:func:`suite_runs`).
    metrics : numpy.ndarray
        Shape (len(runs), N_METRICS): the runs' metrics (columns ``METRIC_NAMES``).
    passive_vib : numpy.ndarray
        Shape (len(runs),): vib_rms of the passive input on the same runs, m/s².
    failed : numpy.ndarray
        Shape (len(runs),) bool: the runs that diverged or were refused.
    spec : TuneSpec
        The limits (``speed_error``, ``u_max``, ``pole_rate``).
    pole : float
        Largest real part of the design model's poles over the scenarios, 1/s.
    """
    n_failed = int(np.count_nonzero(failed))
    names = list(dict.fromkeys(r.scenario for r in runs))
    per: dict[str, float] = {}
    table: dict[str, dict[str, float]] = {}
    penalty = 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        db = 20.0 * np.log10(metrics[:, _VIB] / passive_vib)
    for name in names:
        rows = [i for i, r in enumerate(runs) if r.scenario == name]
        seeds = sorted({runs[i].seed for i in rows})
        worst_db = [max(db[i] for i in rows if runs[i].seed == k) for k in seeds]
        worst_v = [max(metrics[i, _SPEED] for i in rows if runs[i].seed == k) for k in seeds]
        r_s, v_s = float(np.median(worst_db)), float(np.median(worst_v))
        c_s = float(np.mean(metrics[rows, _CYCLE] > 0.5))
        limit = spec.speed_error
        if limit is None:
            limit = SPEED_FRACTION * runs[rows[0]].config.reference.speed
        per[name] = r_s
        table[name] = {
            "vib_rms": float(np.max(metrics[rows, _VIB])),
            "worst_db": float(np.max(db[rows])),
            "u_max": float(np.max(metrics[rows, _U])),
            "speed_error_rms": float(np.max(metrics[rows, _SPEED])),
            "speed_error_limit": float(limit),
            "limit_cycle_fraction": c_s,
        }
        w_s = float(np.max(db[rows]))
        penalty += LOUD_WEIGHT * max(0.0, w_s - LOUD_MARGIN_DB)
        penalty += CYCLE_PENALTY * c_s
        penalty += SPEED_WEIGHT * max(0.0, v_s / limit - 1.0)
    if spec.u_max is not None:
        penalty += LIMIT_WEIGHT * max(0.0, float(np.max(metrics[:, _U])) / spec.u_max - 1.0)
    if spec.pole_rate is not None:
        penalty += LIMIT_WEIGHT * max(0.0, (pole + spec.pole_rate) / spec.pole_rate)
    mean = float(np.mean(list(per.values())))
    objective = mean + penalty
    if n_failed or not math.isfinite(objective):
        objective = math.inf
    return Evaluation(values, objective, mean, penalty, per, table, n_failed, pole)


class SuiteObjective:
    """Judges candidates on the suite; keeps every result (see the module docstring).

    Parameters
    ----------
    base : Config
        The rig: the suite's base configuration (a continuous one is sampled at
        :data:`scanvib.suite.SAMPLE_RATE`); its controller section (other than the tuned values)
        is kept in every candidate.
    spec : TuneSpec
        The family, scenarios, seeds, perturbations and limits.
    on_batch : callable, optional
        Called with the number of new candidates after each batch (a progress bar).
    """

    def __init__(
        self, base: Config, spec: TuneSpec, on_batch: Callable[[int], Any] | None = None
    ) -> None:
        self.base, self.spec, self.on_batch = base, spec, on_batch
        self.runs = suite_runs(base, spec)
        self.seen: dict[tuple[float, ...], Evaluation] = {}
        self.order: list[Evaluation] = []
        nominal = [r.nominal for r in self.runs]
        passive = simulate_many(
            [r.config.with_values("controller", kind="passive", passive_input=None)
             for r in self.runs],
            designs=[passive_design(n) for n in nominal],
        )  # fmt: skip
        if passive.failed.any():
            i = int(np.flatnonzero(passive.failed)[0])
            raise SimulationError(
                f"the passive reference failed on scenario {self.runs[i].scenario} "
                f"(seed {self.runs[i].seed}): {passive.failure[i] if passive.failure else ''}"
            )
        self.passive_vib = passive.metrics[:, _VIB].copy()
        self.passive_metrics = passive.metrics.copy()
        self._models = {r.scenario: r.nominal for r in self.runs if r.seed == 0 and r.plant == 0}

    def configs(self, values: Sequence[float]) -> tuple[list[Config], list[DiscreteDesign]]:
        """The candidate's runs and designs, one per :class:`Run`."""
        s = self.spec
        configs = [candidate_config(r.config, s.family, s.knobs, values) for r in self.runs]
        designs = [
            design_discrete(candidate_config(r.nominal, s.family, s.knobs, values))
            for r in self.runs
        ]
        return configs, designs

    def pole(self, values: Sequence[float]) -> float:
        """Largest real part of the candidate's closed-loop poles over the scenarios' models."""
        s = self.spec
        return max(
            pole_real(candidate_config(m, s.family, s.knobs, values)) for m in self._models.values()
        )

    def evaluate(self, candidates: Sequence[Sequence[float]]) -> list[Evaluation]:
        """Simulate the candidates not seen yet (one batch) and return all of them."""
        keys = [tuple(float(v) for v in c) for c in candidates]
        new = [k for k in dict.fromkeys(keys) if k not in self.seen]
        if new:
            configs: list[Config] = []
            designs: list[DiscreteDesign] = []
            for values in new:
                c, d = self.configs(values)
                configs += c
                designs += d
            batch = simulate_many(configs, designs=designs)
            n = len(self.runs)
            for j, values in enumerate(new):
                part = slice(j * n, (j + 1) * n)
                e = score(values, self.runs, batch.metrics[part], self.passive_vib,
                          batch.failed[part], self.spec, self.pole(values))  # fmt: skip
                self.seen[values] = e
                self.order.append(e)
            if self.on_batch is not None:
                self.on_batch(len(new))
        return [self.seen[k] for k in keys]

    def best(self) -> Evaluation:
        """The lowest objective seen (the first seen on a tie)."""
        return min(self.order, key=lambda e: e.objective)
