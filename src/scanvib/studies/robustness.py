"""Robustness: a seeded Monte Carlo over plant mismatch and sensor draws.

Each run multiplies every ratio of :data:`RATIOS` by its own factor, uniform
in [1 − spread, 1 + spread], and draws a new sensor seed, while the
controller stays designed on the nominal plant. ``simulate()`` of a perturbed
configuration would redesign the controller (Eq. 17 divides by the b_t/m_t of
its configuration) and hide a b_t/m_t mismatch, so every run is given the
design of the nominal configuration (:func:`scanvib.discrete.sampled.design_discrete`)
and run on the perturbed plant: :func:`simulate_mismatched` does one run
through :func:`scanvib.sim.hybrid.simulate_sampled`, and the study runs all the
draws through the batch kernel, :func:`scanvib.sim.batch.simulate_many` with
``designs``, in chunks (numba threads; the progress bar counts the chunks, and an
interrupt keeps the chunks that finished). Both give the same bits; with no
mismatch they equal ``simulate()``. All draws are made up front from
``numpy.random.default_rng(seed)``: the table depends neither on the number
of threads nor on the chunks. Only metrics are kept, no trajectory.

Stability criterion (see :func:`classify`). A run is **unstable** if

1. it diverges (a state leaves ``simulation.divergence_bound``), or is
   refused before it starts (an unstable sampled loop), or a metric is not finite;
2. its vibration grows: ``vib_rms_tail``, the RMS of x̃̈_s over the last third
   of the scan window, exceeds :data:`GROWTH_LIMIT` × the RMS over the first
   two thirds (``vib_rms_head``, :func:`head_rms`) *and* the nominal run's
   vib_rms (a slow plant that is still accelerating into the window rises from
   near zero to an ordinary level; that is not growth);
3. it oscillates far above the nominal plant: vib_rms > :data:`LEVEL_LIMIT` ×
   the nominal run's vib_rms. A loop that is unstable in the small is held
   by saturation and the dead zone in a limit cycle, which (1) and (2) miss.

Calibration (b_t/m_t alone mismatched): the sampled loop on the linear plant,
ideal sensors, flat plate, no limits, loses stability between 3.0 × and 3.2 ×
the design's b_t/m_t; with the defaults (MEMS, plate, u_max, 3 s) vib_rms rises
smoothly towards that boundary (1.4 × the nominal at 2 ×, 2.8 × at 2.75 ×,
4.0 × at 3 ×, saturated), so :data:`LEVEL_LIMIT` = 3 marks runs near it.

The split of the window (:func:`window_counts`, :func:`head_rms`). The kernel
gives vib_rms over the n_w rows of the window and vib_rms_tail over the n_3
rows of its last third, t ≥ t_3 (:func:`scanvib.sim.metrics.metric_window`).
The sums of squares are S_w = n_w·vib_rms² and S_3 = n_3·vib_rms_tail², so the
RMS over the other n_w − n_3 rows is √((S_w − S_3)/(n_w − n_3)). The counts
follow from the stepping alone: a sampled run has n = max(1, round(T/h))
controller samples of period h, each of q = ceil(h/dt) RK4 sub-steps of
τ = h/q; its rows are r·τ for r = 0, e, 2e, … < n·q (e = ``save_every``)
and a last row at t_end = n·h. With k(s) the first r with r·τ ≥ s, the rows at
or after s number ⌈n·q/e⌉ − ⌈k(s)/e⌉ (+ 1 for the last row if t_end ≥ s).
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from scanvib.config.params import Config, PlantParams
from scanvib.discrete.sampled import design_discrete, substeps
from scanvib.errors import ParameterError, SimulationError
from scanvib.io.progress import ProgressOption, Steps, steps
from scanvib.sim.batch import simulate_many
from scanvib.sim.budget import check_cost, check_run, memory_limit, run_cost
from scanvib.sim.hybrid import simulate_sampled
from scanvib.sim.metrics import METRIC_NAMES, compute_metrics, metric_window
from scanvib.sim.simulate import SimulationResult, simulate
from scanvib.suite import SUITE_BASE, read_scenario, shipped_folder

__all__ = [
    "BYTES_PER_RUN",
    "CHUNK_PER_THREAD",
    "COLUMNS",
    "GROWTH_LIMIT",
    "LEVEL_LIMIT",
    "RATIOS",
    "ROBUSTNESS_DEFAULTS",
    "SCENARIO",
    "STUDY_SETS",
    "Robustness",
    "WindowCounts",
    "check_options",
    "classify",
    "draw",
    "head_rms",
    "perturbed_plant",
    "run_draws",
    "run_one",
    "run_robustness",
    "simulate_mismatched",
    "window_counts",
]

#: The plant ratios that are perturbed.
RATIOS = ("bt_mt", "ct_mt", "ks_ms", "cs_ms", "d")
#: The scenario of the long-scan suite the study runs by default.
SCENARIO = "rough"


def _scenario_defaults(name: str) -> dict[str, dict[str, Any]]:
    """The suite's base rig with scenario ``name``'s own settings over it, section by section."""
    spec = read_scenario(shipped_folder() / f"{name}.toml", shipped=True)
    merged = {section: dict(values) for section, values in SUITE_BASE.items()}
    for section, values in spec.overrides.items():
        merged.setdefault(section, {}).update(values)
    return merged


#: Defaults: the long-scan suite's ``rough`` scenario (:mod:`scanvib.suite`): the
#: ``mems`` preset at 1 kHz, a random plate, |u| ≤ 0.3, 30 s scans scored from 1 s (a 3 s
#: window hides the limit cycles that build up under the dead zone).
ROBUSTNESS_DEFAULTS: dict[str, dict[str, Any]] = _scenario_defaults(SCENARIO)
#: The config fields the study sets itself in every Monte Carlo run: the sensor
#: seed, drawn for each run from ``--seed`` (``sensors.seed`` would set only the
#: nominal run). The plant ratios are the user's: each run scales them.
STUDY_SETS: frozenset[str] = frozenset({"sensors.seed"})
#: Default number of runs and relative spread (±30 %).
DEFAULT_RUNS, DEFAULT_SPREAD = 300, 0.3
#: Criterion 2: vib_rms_tail (last third of the window) over vib_rms_head (first two thirds).
GROWTH_LIMIT = 3.0
#: Criterion 3: vib_rms over the nominal run's vib_rms.
LEVEL_LIMIT = 3.0
#: Runs per thread in one call of the batch kernel (one step of the progress bar).
CHUNK_PER_THREAD = 8
#: Columns of the run table (``runs.csv``); SI units, factors dimensionless.
#: ``vib_rms_head``: RMS of x̃̈_s over the first two thirds of the window (m/s²);
#: ``growth`` = vib_rms_tail / vib_rms_head; ``level`` = vib_rms and
#: ``late_level`` = vib_rms_tail, both over the nominal run's vib_rms.
COLUMNS = (
    "run",
    "sensor_seed",
    *(f"factor_{r}" for r in RATIOS),
    *RATIOS,
    "diverged_at",
    *METRIC_NAMES,
    "vib_rms_head",
    "growth",
    "level",
    "late_level",
    "stable",
)


#: Memory of one Monte Carlo run while the study is held: its draws, its row
#: (a row of the table), bytes.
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


class WindowCounts(NamedTuple):
    """Output rows of a sampled run in its scan window and in the window's last third."""

    window: int  #: rows with t ≥ ``simulation.window_start``
    tail: int  #: rows with t ≥ the tail start of :func:`scanvib.sim.metrics.metric_window`


def _rows_from(s: float, step: float, last: int, every: int, t_end: float) -> int:
    """Rows r·step (r = 0, every, 2·every, … < last) and t_end at or after time s."""
    k = max(0, math.ceil(s / step)) if math.isfinite(s / step) else 0
    while k > 0 and (k - 1) * step >= s:  # the same products the kernel forms
        k -= 1
    while k < last and k * step < s:
        k += 1
    sub = -(-last // every) - (-(-k // every)) if k < last else 0
    return sub + (1 if t_end >= s else 0)


def window_counts(config: Config) -> WindowCounts:
    """How many output rows of a sampled run of ``config`` fall in its scan window and tail.

    Derived from ``simulation.duration``, ``dt``, ``save_every``, ``window_start``
    and ``controller.sample_rate`` alone (module docstring), not from a run.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> cfg = PRESETS["mems"].with_values("simulation", duration=3.0, window_start=1.0)
    >>> window_counts(cfg)  # rows at 0.1 ms: 20001 from t = 1 s, 6667 from t = 7/3 s
    WindowCounts(window=20001, tail=6667)
    """
    sim = config.simulation
    period = 1.0 / config.controller.sample_rate
    n = max(1, round(sim.duration / period))
    q = substeps(period, sim.dt)
    step, last, t_end = period / q, n * q, n * period
    win = metric_window(sim.window_start, t_end, config.reference.speed)
    every = int(sim.save_every)
    return WindowCounts(
        _rows_from(win.start, step, last, every, t_end),
        _rows_from(win.tail_start, step, last, every, t_end),
    )


def head_rms(vib_rms: Any, vib_rms_tail: Any, counts: WindowCounts) -> Any:
    """RMS of x̃̈_s over the first two thirds of the scan window, m/s² (scalars or arrays).

    From the window's and the tail's RMS and their row counts (module docstring);
    NaN when the first two thirds hold no row.

    Examples
    --------
    Rows 1, −1, then a tail of one row 5: the window RMS is √(27/3) = 3, the tail's 5.

    >>> float(head_rms(3.0, 5.0, WindowCounts(window=3, tail=1)))  # √((1 + 1)/2)
    1.0
    """
    n_head = counts.window - counts.tail
    if n_head <= 0:
        return np.full(np.shape(vib_rms), math.nan)[()]
    s_head = np.square(vib_rms) * counts.window - np.square(vib_rms_tail) * counts.tail
    return np.sqrt(np.maximum(s_head, 0.0) / n_head)


def classify(diverged_at: Any, level: Any, growth: Any, late_level: Any) -> Any:
    """Stable (criterion of the module docstring)? Works on scalars and arrays.

    ``level`` is vib_rms and ``late_level`` vib_rms_tail, both over the nominal
    vib_rms; ``growth`` is vib_rms_tail over vib_rms_head.

    Examples
    --------
    >>> bool(classify(math.nan, 1.2, 1.1, 1.3)), bool(classify(0.0, 1.0, 1.0, 1.0))
    (True, False)
    """
    finite = np.isfinite(level) & np.isfinite(growth) & np.isfinite(late_level)
    grows = (growth > GROWTH_LIMIT) & (late_level > 1.0)
    return ~np.isfinite(diverged_at) & finite & ~grows & (level <= LEVEL_LIMIT)


def _fill(table: np.ndarray, factors: np.ndarray, seeds: np.ndarray, plants: list) -> None:
    """The draw columns of ``table``: sensor seeds, factors and perturbed ratios."""
    col = {c: table[:, i] for i, c in enumerate(COLUMNS)}  # views into the table
    col["sensor_seed"][:] = seeds
    for j, r in enumerate(RATIOS):
        col[f"factor_{r}"][:] = factors[:, j]
        col[r][:] = [getattr(p, r) for p in plants]


def run_one(nominal: Config, factors: np.ndarray, sensor_seed: int) -> dict[str, float]:
    """One Monte Carlo run on its own (:func:`simulate_mismatched` and
    :func:`~scanvib.sim.metrics.compute_metrics`): the columns of :data:`COLUMNS`
    up to the metrics and ``vib_rms_head``. The study's batch path gives the same.
    """
    plant = perturbed_plant(nominal.plant, factors)
    result, diverged_at = simulate_mismatched(
        nominal.with_values("sensors", seed=int(sensor_seed)), plant
    )
    row = {"sensor_seed": float(sensor_seed), "diverged_at": diverged_at}
    row |= {f"factor_{r}": float(f) for r, f in zip(RATIOS, factors, strict=True)}
    row |= {r: float(getattr(plant, r)) for r in RATIOS}
    row |= {k: math.nan for k in (*METRIC_NAMES, "vib_rms_head")}
    if result is not None:
        m = compute_metrics(result)
        row |= {k: math.nan if m[k] is None else float(m[k]) for k in METRIC_NAMES}  # type: ignore[arg-type]
        counts = window_counts(result.config)
        row["vib_rms_head"] = float(head_rms(row["vib_rms"], row["vib_rms_tail"], counts))
    return row


def run_draws(
    nominal: Config,
    factors: np.ndarray,
    seeds: np.ndarray,
    threads: int | None = None,
    job: Steps | None = None,
) -> np.ndarray:
    """The table rows (:data:`COLUMNS`) of the draws, in draw order, through the batch kernel.

    Every run gets the design of ``nominal``; the runs go to
    :func:`scanvib.sim.batch.simulate_many` in chunks of :data:`CHUNK_PER_THREAD`
    runs a thread. ``job`` counts each chunk as it finishes. A ``KeyboardInterrupt``
    (it lands between chunks) returns the rows of the chunks that finished.
    Columns not about one run (run, growth, level, late_level, stable) are NaN.

    Examples
    --------
    >>> from scanvib.config.params import PRESETS
    >>> base = PRESETS["mems"].with_values("simulation", duration=0.5, window_start=0.2)
    >>> factors, seeds = draw(2, 0.3, 0)
    >>> table = run_draws(base, factors, seeds, threads=1)
    >>> finished = np.isnan(table[:, COLUMNS.index("diverged_at")])
    >>> table.shape == (2, len(COLUMNS)), bool(finished.all())
    (True, True)
    """
    design = design_discrete(nominal)
    plants = [perturbed_plant(nominal.plant, f) for f in factors]
    table = np.full((len(factors), len(COLUMNS)), math.nan)
    _fill(table, factors, seeds, plants)
    first = COLUMNS.index("diverged_at")
    size = CHUNK_PER_THREAD * (threads or os.cpu_count() or 1)
    done = 0
    try:
        for lo in range(0, len(factors), size):
            hi = min(lo + size, len(factors))
            configs = [
                dataclasses.replace(nominal.with_values("sensors", seed=int(s)), plant=p)
                for p, s in zip(plants[lo:hi], seeds[lo:hi], strict=True)
            ]
            batch = simulate_many(configs, designs=[design] * len(configs), threads=threads)
            table[lo:hi, first] = batch.diverged_at
            table[lo:hi, first + 1 : first + 1 + len(METRIC_NAMES)] = batch.metrics
            done = hi
            if job is not None:
                job.done(hi - lo)
    except KeyboardInterrupt:
        if done == 0:
            raise
        table = table[:done]
    counts = window_counts(nominal)
    vib, tail = (table[:, COLUMNS.index(k)] for k in ("vib_rms", "vib_rms_tail"))
    table[:, COLUMNS.index("vib_rms_head")] = head_rms(vib, tail, counts)
    return table


@dataclass(frozen=True)
class Robustness:
    """Result of :func:`run_robustness`: the nominal ``base``, the options, the run
    ``table`` (columns :data:`COLUMNS`) and the ``nominal`` run's metrics (+ growth).

    ``requested`` is the number of draws asked for; fewer rows than that in
    ``table`` means the study was interrupted (:attr:`interrupted`).
    """

    base: Config
    spread: float
    seed: int
    table: np.ndarray
    nominal: dict[str, float | None]
    requested: int = 0

    def column(self, name: str) -> np.ndarray:
        """One column of the run table."""
        return self.table[:, COLUMNS.index(name)]

    @property
    def fraction_stable(self) -> float:
        """Share of stable runs, in [0, 1]."""
        return float(np.mean(self.column("stable")))

    @property
    def interrupted(self) -> bool:
        """True if fewer runs finished than were requested."""
        return len(self.table) < self.requested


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
    (0 ≤ spread < 1); ``seed`` ≥ 0 seeds the draws; ``workers`` numba threads
    of the batch kernel (default: all cores; the table does not depend on it).
    ``progress``: a bar of the nominal run and the draws on standard error
    (:func:`scanvib.io.progress.steps`; ``None`` on a terminal outside CI,
    ``True``/``False`` forced); a callable instead receives a short message
    before the nominal run and before the batch. Interrupted (Ctrl-C) after
    the first chunk, it returns the runs that finished (:attr:`Robustness.interrupted`).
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
        nominal = compute_metrics(simulate(base))
        job.done()
        head = float(head_rms(nominal["vib_rms"], nominal["vib_rms_tail"], window_counts(base)))
        nominal |= {"vib_rms_head": head, "growth": (nominal["vib_rms_tail"] or math.nan) / head}
        factors, seeds = draw(runs, spread, seed)
        job.begin(f"{runs} runs on {workers} thread{'s' if workers > 1 else ''}")
        table = run_draws(base, factors, seeds, workers, job)
    col = {c: table[:, i] for i, c in enumerate(COLUMNS)}  # views into the table
    nominal_vib = float(nominal["vib_rms"] or math.nan)
    col["run"][:] = np.arange(len(table))
    with np.errstate(divide="ignore", invalid="ignore"):
        col["growth"][:] = col["vib_rms_tail"] / col["vib_rms_head"]
        col["level"][:] = col["vib_rms"] / nominal_vib
        col["late_level"][:] = col["vib_rms_tail"] / nominal_vib
    col["stable"][:] = classify(col["diverged_at"], col["level"], col["growth"], col["late_level"])
    return Robustness(base, spread, seed, table, nominal, runs)
