"""Robustness: a seeded Monte Carlo over plant mismatch and sensor draws.

Each run multiplies every ratio of :data:`RATIOS` by its own factor, uniform
in [1 − spread, 1 + spread], and draws a new sensor seed, while the
controller stays designed on the nominal plant. ``simulate()`` of a perturbed
configuration would redesign the controller (Eq. 17 divides by the b_t/m_t of
its configuration) and hide a b_t/m_t mismatch, so :func:`simulate_mismatched`
designs on the nominal configuration and passes that design to
:func:`scanvib.sim.hybrid.simulate_sampled` with the perturbed plant; with no
mismatch it equals ``simulate()`` bit for bit.
The batch kernel of :mod:`scanvib.sim.batch` covers continuous controllers only,
so the runs go one at a time, spread over processes. All draws are made up
front from ``numpy.random.default_rng(seed)``: the table does not depend on
the number of workers.

Stability criterion (see :func:`classify`). A run is **unstable** if

1. it diverges (a state leaves ``simulation.divergence_bound``), or a metric
   is not finite;
2. its vibration grows: the RMS of x̃̈_s over the second half of the scan
   window exceeds :data:`GROWTH_LIMIT` × the RMS over the first half *and*
   the nominal run's vib_rms (a slow plant that is still accelerating into
   the window rises from near zero to an ordinary level; that is not growth);
3. it oscillates far above the nominal plant: vib_rms > :data:`LEVEL_LIMIT` ×
   the nominal run's vib_rms. A loop that is unstable in the small is held
   by saturation and the dead zone in a limit cycle, which (1) and (2) miss.

Calibration (b_t/m_t alone mismatched): the sampled loop on the linear plant,
ideal sensors, flat plate, no limits, loses stability between 3.0 × and 3.2 ×
the design's b_t/m_t; with the defaults (MEMS, plate, u_max, 3 s) vib_rms rises
smoothly towards that boundary (1.4 × the nominal at 2 ×, 2.8 × at 2.75 ×,
4.0 × at 3 ×, saturated), so :data:`LEVEL_LIMIT` = 3 marks runs near it.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.config.params import Config, PlantParams
from scanvib.discrete.sampled import design_discrete
from scanvib.errors import ParameterError, SimulationError
from scanvib.io.files import csv_text, prepare_dir, provenance, write_json, write_text
from scanvib.io.progress import ProgressOption, Steps, steps
from scanvib.sim.budget import check_cost, check_run, memory_limit, run_cost
from scanvib.sim.hybrid import simulate_sampled
from scanvib.sim.metrics import METRIC_NAMES, compute_metrics
from scanvib.sim.simulate import SimulationResult, simulate
from scanvib.studies.experiment import EXPERIMENT_DEFAULTS, extra_metrics
from scanvib.version import __version__

__all__ = [
    "BYTES_PER_RUN",
    "COLUMNS",
    "GROWTH_LIMIT",
    "HALVES",
    "INTS",
    "LEVEL_LIMIT",
    "PERCENTILES",
    "RATIOS",
    "ROBUSTNESS_DEFAULTS",
    "STUDY_SETS",
    "WORST",
    "Robustness",
    "check_options",
    "classify",
    "draw",
    "perturbed_plant",
    "run_one",
    "run_robustness",
    "simulate_mismatched",
    "summary",
    "window_halves",
    "write_robustness",
]

#: The plant ratios that are perturbed.
RATIOS = ("bt_mt", "ct_mt", "ks_ms", "cs_ms", "d")
#: Defaults: the experiment's (preset ``mems``, V_d = 0.06 m/s, random plate,
#: u_max = 0.3) with 3 s runs, scan window from 1 s.
ROBUSTNESS_DEFAULTS: dict[str, dict[str, Any]] = {
    **EXPERIMENT_DEFAULTS,
    "simulation": {"duration": 3.0, "window_start": 1.0},
}
#: The config fields the study sets itself in every Monte Carlo run: the sensor
#: seed, drawn for each run from ``--seed`` (``sensors.seed`` would set only the
#: nominal run). The plant ratios are the user's: each run scales them.
STUDY_SETS: frozenset[str] = frozenset({"sensors.seed"})
#: Default number of runs and relative spread (±30 %).
DEFAULT_RUNS, DEFAULT_SPREAD = 300, 0.3
#: Criterion 2: second-half over first-half RMS of x̃̈_s in the scan window.
GROWTH_LIMIT = 3.0
#: Criterion 3: vib_rms over the nominal run's vib_rms.
LEVEL_LIMIT = 3.0
#: Percentiles reported, in %.
PERCENTILES = (0.0, 5.0, 25.0, 50.0, 75.0, 95.0, 100.0)
#: Columns of the run table (``runs.csv``); SI units, factors dimensionless.
COLUMNS = (
    "run",
    "sensor_seed",
    *(f"factor_{r}" for r in RATIOS),
    *RATIOS,
    "diverged_at",
    *METRIC_NAMES,
    "speed_error_mean",
    "vib_rms_first_half",
    "vib_rms_second_half",
    "growth",
    "level",
    "late_level",
    "stable",
)
HALVES = ("vib_rms_first_half", "vib_rms_second_half")


#: Memory of one Monte Carlo run while the study is held: its draws, its row
#: (a dict of :data:`COLUMNS`, then a row of the table), bytes.
BYTES_PER_RUN = 3000.0


def check_options(
    runs: int,
    spread: float,
    seed: int,
    workers: int | None = None,
    base: Config | None = None,
) -> None:
    """Raise ParameterError unless runs ≥ 1, 0 ≤ spread < 1, seed ≥ 0 and workers ≥ 1,
    and the study's estimated memory and time are within the limits.

    The memory of the run table is checked from ``runs`` alone; with ``base``
    the time too: ``runs`` + 1 runs of ``base`` (:func:`scanvib.sim.budget.run_cost`;
    a perturbed plant costs the same), spread over the workers' time is not
    counted, as the limit is on compute.
    """
    checks = (
        ("runs", runs, runs >= 1, ">= 1"),
        ("spread", spread, 0.0 <= spread < 1.0, "0 <= spread < 1 (a ratio must stay > 0)"),
        ("seed", seed, seed >= 0, ">= 0"),
        ("workers", workers, workers is None or workers >= 1, ">= 1"),
    )
    for name, value, ok, allowed in checks:
        if not ok or (isinstance(value, float) and not math.isfinite(value)):
            raise ParameterError(f"{name} = {value!r} is out of range; allowed: {allowed}")
    run_bytes, run_seconds = run_cost(base) if base is not None else (0.0, 0.0)
    if base is not None:
        check_run(base)  # one run alone, named by its field
    check_cost(
        f"runs = {runs}",
        nbytes=runs * BYTES_PER_RUN + run_bytes * (workers or os.cpu_count() or 1),
        seconds=(runs + 1) * run_seconds,
        allowed=f"runs <= {int(memory_limit() / BYTES_PER_RUN)}, or shorter runs",
    )


def draw(runs: int, spread: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The factors (runs × 5, uniform in [1 − spread, 1 + spread]) and sensor seeds."""
    rng = np.random.default_rng(seed)
    factors = 1.0 + spread * rng.uniform(-1.0, 1.0, size=(runs, len(RATIOS)))
    return factors, rng.integers(0, 2**31 - 1, size=runs)


def perturbed_plant(plant: PlantParams, factors: np.ndarray) -> PlantParams:
    """``plant`` with each ratio of :data:`RATIOS` multiplied by its factor."""
    values = {r: getattr(plant, r) * float(f) for r, f in zip(RATIOS, factors, strict=True)}
    return dataclasses.replace(plant, **values)


def simulate_mismatched(
    nominal: Config, plant: PlantParams
) -> tuple[SimulationResult | None, float]:
    """Run the controller designed on ``nominal`` against the plant ``plant``.

    Returns
    -------
    result : SimulationResult or None
        Its ``config`` is the truth; None if the run diverged.
    diverged_at : float
        Time at which a state left the divergence bound, s; NaN if none.
    """
    truth = dataclasses.replace(nominal, plant=plant)
    try:
        return simulate_sampled(truth, design=design_discrete(nominal)), math.nan
    except SimulationError as exc:
        if exc.time is None:
            raise
        return None, float(exc.time)


def window_halves(result: SimulationResult) -> tuple[float, float]:
    """RMS of x̃̈_s over the first and the second half of the scan window, m/s²."""
    t, a = result.t, result["rel_acc"]
    w0 = result.config.simulation.window_start
    mid = 0.5 * (w0 + t[-1])
    halves = (a[(t >= w0) & (t < mid)], a[t >= mid])
    return tuple(math.sqrt(np.mean(h**2)) if h.size else math.nan for h in halves)  # type: ignore[return-value]


def classify(diverged_at: Any, level: Any, growth: Any, late_level: Any) -> Any:
    """Stable (criterion of the module docstring)? Works on scalars and arrays.

    ``level`` is vib_rms and ``late_level`` the second-half RMS, both over the
    nominal vib_rms; ``growth`` is the second-half over the first-half RMS.
    """
    finite = np.isfinite(level) & np.isfinite(growth) & np.isfinite(late_level)
    grows = (growth > GROWTH_LIMIT) & (late_level > 1.0)
    return ~np.isfinite(diverged_at) & finite & ~grows & (level <= LEVEL_LIMIT)


def run_one(nominal: Config, factors: np.ndarray, sensor_seed: int) -> dict[str, float]:
    """One Monte Carlo run: every column of :data:`COLUMNS` except run, level and stable."""
    plant = perturbed_plant(nominal.plant, factors)
    result, diverged_at = simulate_mismatched(
        nominal.with_values("sensors", seed=int(sensor_seed)), plant
    )
    row = {"sensor_seed": float(sensor_seed), "diverged_at": diverged_at}
    row |= {f"factor_{r}": float(f) for r, f in zip(RATIOS, factors, strict=True)}
    row |= {r: float(getattr(plant, r)) for r in RATIOS}
    row |= {k: math.nan for k in (*METRIC_NAMES, "speed_error_mean", *HALVES)}
    if result is not None:
        m = compute_metrics(result)
        row |= {k: math.nan if m[k] is None else float(m[k]) for k in METRIC_NAMES}  # type: ignore[arg-type]
        row["speed_error_mean"] = extra_metrics(result)["speed_error_mean"]
        row |= dict(zip(HALVES, window_halves(result), strict=True))
    return row


def _run_chunk(nominal: Config, factors: np.ndarray, seeds: np.ndarray) -> list[dict[str, float]]:
    return [run_one(nominal, f, s) for f, s in zip(factors, seeds, strict=True)]


def _run_all(
    nominal: Config, factors: np.ndarray, seeds: np.ndarray, workers: int, job: Steps
) -> list[dict[str, float]]:
    """The rows of every draw, in draw order; ``job`` counts them as they finish."""
    if workers == 1:
        rows = []
        for f, s in zip(factors, seeds, strict=True):
            rows.append(run_one(nominal, f, s))
            job.done()
        return rows
    chunks = [c for c in np.array_split(np.arange(len(factors)), 4 * workers) if c.size]
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
        jobs = [pool.submit(_run_chunk, nominal, factors[c], seeds[c]) for c in chunks]
        for future in concurrent.futures.as_completed(jobs):
            job.done(len(future.result()))
        return [row for future in jobs for row in future.result()]


@dataclass(frozen=True)
class Robustness:
    """Result of :func:`run_robustness`: the nominal ``base``, the options, the run
    ``table`` (columns :data:`COLUMNS`) and the ``nominal`` run's metrics (+ growth).
    """

    base: Config
    spread: float
    seed: int
    table: np.ndarray
    nominal: dict[str, float | None]

    def column(self, name: str) -> np.ndarray:
        """One column of the run table."""
        return self.table[:, COLUMNS.index(name)]

    @property
    def fraction_stable(self) -> float:
        """Share of stable runs, in [0, 1]."""
        return float(np.mean(self.column("stable")))


def run_robustness(
    base: Config,
    runs: int = DEFAULT_RUNS,
    spread: float = DEFAULT_SPREAD,
    seed: int = 0,
    workers: int | None = None,
    progress: ProgressOption = None,
) -> Robustness:
    """The seeded Monte Carlo of the module docstring on the nominal ``base``.

    ``runs`` ≥ 1 draws; factors uniform in [1 − ``spread``, 1 + ``spread``]
    (0 ≤ spread < 1); ``seed`` ≥ 0 seeds the draws; ``workers`` processes
    (default: all cores; 1: this process; the table does not depend on it).
    ``progress``: a bar of the nominal run and the draws on standard error
    (:func:`scanvib.io.progress.steps`; ``None`` on a terminal outside CI,
    ``True``/``False`` forced); a callable instead receives a short message
    before the nominal run and before the batch.
    """
    check_options(runs, spread, seed, workers, base)
    if base.controller.sample_rate <= 0:
        raise ParameterError(
            f"controller.sample_rate = {base.controller.sample_rate!r} is out of range for the "
            "robustness study; allowed: > 0 Hz (the sampled controller, e.g. --preset mems)"
        )
    workers = min(workers or os.cpu_count() or 1, runs)
    with steps(runs + 1, "robustness", progress) as job:
        job.begin("nominal run")
        nominal_result = simulate(base)
        job.done()
        first, second = window_halves(nominal_result)
        nominal = compute_metrics(nominal_result) | {"growth": second / first}
        nominal["speed_error_mean"] = extra_metrics(nominal_result)["speed_error_mean"]
        factors, seeds = draw(runs, spread, seed)
        job.begin(f"{runs} runs on {workers} process{'es' if workers > 1 else ''}")
        rows = _run_all(base, factors, seeds, workers, job)
    table = np.array([[row.get(c, math.nan) for c in COLUMNS] for row in rows])
    col = {c: table[:, i] for i, c in enumerate(COLUMNS)}  # views into the table
    nominal_vib = float(nominal["vib_rms"] or math.nan)
    col["run"][:] = np.arange(runs)
    with np.errstate(divide="ignore", invalid="ignore"):
        col["growth"][:] = col["vib_rms_second_half"] / col["vib_rms_first_half"]
        col["level"][:] = col["vib_rms"] / nominal_vib
        col["late_level"][:] = col["vib_rms_second_half"] / nominal_vib
    col["stable"][:] = classify(col["diverged_at"], col["level"], col["growth"], col["late_level"])
    return Robustness(base, spread, seed, table, nominal)


WORST = 5  # worst cases listed per criterion
INTS = ("run", "sensor_seed", "stable")  # integer columns


def summary(study: Robustness) -> dict[str, Any]:
    """Counts, percentiles (over the runs that finished; SI units) and the worst runs."""
    stable, diverged = study.column("stable") == 1.0, np.isfinite(study.column("diverged_at"))
    growing = (study.column("growth") > GROWTH_LIMIT) & (study.column("late_level") > 1.0)
    pct = {}
    for name in ("vib_rms", "speed_error_final", "speed_error_mean"):
        v = study.column(name)
        v = v[np.isfinite(v)]
        pct[name] = {f"p{p:g}": float(np.percentile(v, p)) if v.size else None for p in PERCENTILES}

    def rows(order: np.ndarray) -> list[dict[str, float]]:
        return [dict(zip(COLUMNS, map(float, study.table[i]), strict=True)) for i in order[:WORST]]

    vib = np.nan_to_num(study.column("vib_rms"), nan=np.inf)
    err = np.nan_to_num(np.abs(study.column("speed_error_final")), nan=np.inf)
    return {
        "runs": len(study.table),
        "stable": int(stable.sum()),
        "fraction_stable": study.fraction_stable,
        "diverged": int(diverged.sum()),
        "growing": int(growing.sum()),
        "above_level": int(np.sum(study.column("level") > LEVEL_LIMIT)),
        "percentiles": pct,
        "worst_vib_rms": rows(np.argsort(-vib, kind="stable")),
        "worst_speed_error_final": rows(np.argsort(-err, kind="stable")),
        "unstable": rows(np.flatnonzero(~stable)),
    }


def _table(runs: list[dict[str, float]]) -> list[str]:
    keys = ("run", "sensor_seed", *(f"factor_{r}" for r in RATIOS), "vib_rms", "level", "growth",
            "speed_error_final", "stable")  # fmt: skip
    cells = [[f"{r[k]:.{'0f' if k in INTS else '4g'}}" for k in keys] for r in runs]
    lines = [keys, ["---"] * len(keys), *cells]
    return ["| " + " | ".join(c) + " |" for c in lines] if runs else ["(none)"]


def _report(study: Robustness, info: dict[str, Any]) -> str:
    b, n = study.base, study.nominal
    pct = info["percentiles"]
    heads = list(pct["vib_rms"])
    lines = [
        "# scanvib: robustness to plant mismatch and sensor draws",
        "",
        f"scanvib {__version__}. {info['runs']} runs, seed {study.seed}. Each run multiplies "
        f"{', '.join(RATIOS)} by independent factors uniform in [1 − {study.spread:g}, 1 + "
        f"{study.spread:g}] and draws a new sensor seed; the controller stays designed on the "
        "nominal plant (Eq. 17 with the nominal b_t/m_t). Base: preset with "
        f"f_s = {b.controller.sample_rate:g} Hz, sensors enabled: {b.sensors.enabled}, V_d = "
        f"{b.reference.speed:g} m/s, plate `{b.surface.profile}` (seed {b.surface.seed}, the "
        f"same for every run), u_max = {b.actuator.u_max:g}, {b.simulation.duration:g} s runs, "
        f"window from {b.simulation.window_start:g} s. All parameters are in `params.json`, "
        "every run in `runs.csv`.",
        "",
        "The batch kernel (`scanvib.sim.batch`) covers continuous controllers only, so the runs "
        "go through the hybrid kernel one at a time, spread over processes.",
        "",
        "## Stability",
        "",
        f"**{info['stable']}/{info['runs']} runs stable ({100 * info['fraction_stable']:.1f}%).** "
        f"Unstable: {info['diverged']} failed (diverged, or refused before they started as an "
        f"unstable loop: `diverged_at` = 0), {info['growing']} with growing vibration "
        f"(second-half RMS of x̃̈_s > {GROWTH_LIMIT:g} × the first half and above the nominal "
        f"level), {info['above_level']} above {LEVEL_LIMIT:g} × the nominal vib_rms "
        f"({n['vib_rms']:.4g} m/s²; limit cycle held by saturation and the dead zone). "
        "The criterion and its calibration are in the docstring of `scanvib.studies.robustness`.",
        "",
        "## Spread (runs that finished)",
        "",
        "| metric [unit] | nominal | " + " | ".join(heads) + " |",
        "|---|---|" + "---|" * len(heads),
    ]
    for name, unit in (
        ("vib_rms", "m/s²"),
        ("speed_error_final", "m/s"),
        ("speed_error_mean", "m/s"),
    ):
        cells = [f"{v:.4g}" if v is not None else "—" for v in (n[name], *pct[name].values())]
        lines.append(f"| {name} [{unit}] | " + " | ".join(cells) + " |")
    lines += [
        "",
        "speed_error_final is one sample (ẋ_t − V_d at the end of the run); with MEMS noise it "
        "is dominated by the speed jitter. speed_error_mean (over the scan window) shows the bias.",
        "The nominal run is one sensor draw; `--spread 0` (same seed) gives the spread that the "
        "sensor draws alone cause, for comparison.",
        "",
        "![histograms](histogram.png)",
    ]
    for title, key in (
        (f"Worst {WORST} by vib_rms", "worst_vib_rms"),
        (f"Worst {WORST} by |speed_error_final|", "worst_speed_error_final"),
        (f"Unstable runs (first {WORST})", "unstable"),
    ):
        lines += ["", f"## {title}", "", *_table(info[key])]
    return "\n".join(lines) + "\n"


def write_robustness(study: Robustness, out: str | Path) -> list[Path]:
    """Write ``runs.csv``, ``histogram.png``, ``params.json`` and ``report.md`` into ``out``."""
    from scanvib.io.figures import (  # matplotlib only where figures are made
        Histogram,
        histogram_plot,
    )

    out = prepare_dir(out)
    info = summary(study)
    write_text(out / "runs.csv", csv_text(COLUMNS, study.table))
    nom = {k: math.nan if v is None else float(v) for k, v in study.nominal.items()}
    panels = [
        Histogram(study.column("vib_rms"), "vib_rms  [m/s²]", [(nom["vib_rms"], "nominal"),
                  (LEVEL_LIMIT * nom["vib_rms"], f"{LEVEL_LIMIT:g} × nominal")]),
        Histogram(study.column("speed_error_final"), "speed_error_final  [m/s]",
                  [(nom["speed_error_final"], "nominal")]),
        Histogram(study.column("speed_error_mean"), "speed_error_mean  [m/s]",
                  [(nom["speed_error_mean"], "nominal")]),
    ]  # fmt: skip
    n, pm = len(study.table), 100 * study.spread
    title = f"{n} runs, ±{pm:g}% on each plant ratio, seed {study.seed}"
    histogram_plot(out / "histogram.png", panels, title=title)
    options = {"runs": n, "spread": study.spread, "seed": study.seed, "ratios": RATIOS}
    options |= {"growth_limit": GROWTH_LIMIT, "level_limit": LEVEL_LIMIT}
    info_json = provenance(study.base, robustness=options, nominal=study.nominal, summary=info)
    write_json(out / "params.json", info_json)
    write_text(out / "report.md", _report(study, info))
    return [out / n for n in ("runs.csv", "histogram.png", "params.json", "report.md")]
