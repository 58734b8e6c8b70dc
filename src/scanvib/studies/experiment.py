"""Section 5 in simulation: an uneven plate scanned at V_d = 0.06 m/s.

The rig is not available, so the experiment of Section 5 (Figs. 6 and 7) is
rebuilt on the hybrid simulator: the paper's controller sampled at 1 kHz with
the MEMS accelerometers (preset ``mems``), input saturation and a surface
disturbance, against the velocity-matched passive input u = (c_t/b_t)·V_d.
:func:`experiment_runs` lists the runs, :func:`run_experiment` simulates them
and :func:`write_experiment` writes figures, CSV tables, ``params.json`` and ``report.md``.
The runs go through the batch kernel (:func:`scanvib.sim.batch.simulate_many`, the
same bits as :func:`~scanvib.sim.simulate.simulate`): the main runs in one call that
keeps their trajectories, the seed spread in chunks of plates, metrics only.

Defaults (:data:`EXPERIMENT_DEFAULTS`, each can be overridden): a ``random``
plate with the surface defaults (10 µm RMS, 2 mm correlation length; being
stationary, its window RMS belongs to the plate, not to where a seam falls);
on a 2 m plate; the long-scan suite's base rig (:data:`scanvib.suite.SUITE_BASE`):
1 kHz with the causal hold, ``actuator.u_max = 0.3`` = 5 × (c_t/b_t)·V_d, below the
design's start-up peak (≈ 0.9), so saturation acts, and 30 s runs scored from 1 s
(a 6 s window hides the limit cycles that build up under the dead zone). ``*_ideal`` runs
replace all of ``[sensors]`` by perfect readings, stuck detection off (only
``sensors.enabled = false`` would still subtract the calibrated MEMS offsets).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.config.params import Config, SensorParams
from scanvib.errors import ParameterError, diverged
from scanvib.gateway.text import markdown_cell
from scanvib.io.files import batch, prepare_dir, provenance, write_json, write_text
from scanvib.io.progress import ProgressOption, Steps, steps
from scanvib.sim.batch import BatchResult, simulate_many
from scanvib.sim.metrics import METRIC_NAMES
from scanvib.sim.simulate import SimulationResult, simulate
from scanvib.studies.paper import Run
from scanvib.suite import SUITE_BASE
from scanvib.version import __version__

__all__ = [
    "DEFAULT_SEEDS",
    "EXPERIMENT_DEFAULTS",
    "EXTRA_NAMES",
    "PAIRS",
    "PLATES_PER_CHUNK",
    "SEED_COLUMNS",
    "SPREAD_RUNS",
    "STUDY_SETS",
    "Experiment",
    "check_options",
    "experiment_runs",
    "extra_metrics",
    "ideal_sensors",
    "reduction_db",
    "run_experiment",
    "seed_spread",
    "write_experiment",
]

#: Defaults of the experiment, applied on top of the preset (``mems`` for the
#: ``experiment`` command) and below ``--config``, the named flags and ``--set``.
EXPERIMENT_DEFAULTS: dict[str, dict[str, Any]] = {
    **SUITE_BASE,
    "reference": {"speed": 0.06},
    "surface": {"profile": "random", "length": 2.0},
}
#: The config fields the experiment sets itself in every run
#: (:func:`experiment_runs`): the controller kind (each run is Eq. (17) or
#: passive). The sensors, the plate, u_max and the seeds are the user's in the
#: main runs; the ``*_ideal``, ``*_unsaturated`` and ``*_flat`` runs replace
#: only what their names say, and the seed spread counts up from the user's seeds.
STUDY_SETS: frozenset[str] = frozenset({"controller.kind"})
#: Plate/sensor seeds over which the reduction is repeated (the first is the base).
DEFAULT_SEEDS = 10
#: (label, controlled run, passive run) of each vibration reduction.
PAIRS = (
    ("MEMS sensors, saturation", "controlled", "passive"),
    ("ideal sensors, saturation", "controlled_ideal", "passive_ideal"),
    ("MEMS sensors, no saturation", "controlled_unsaturated", "passive"),
    ("MEMS sensors, flat plate", "controlled_flat", "passive_flat"),
)
#: Columns of ``seeds.csv`` (vib_* in m/s², db_* in dB).
SEED_COLUMNS = ("surface_seed", "sensor_seed", "vib_passive", "vib_controlled",
                "vib_controlled_ideal", "db_mems", "db_ideal")  # fmt: skip
#: Extra columns of ``metrics.csv`` beside :data:`scanvib.sim.metrics.METRIC_NAMES`.
EXTRA_NAMES = ("u_std", "saturated_fraction", "speed_error_mean", "speed_std", "reduction_db")


def ideal_sensors(config: Config) -> Config:
    """``config`` with perfect measurements and stuck-reading detection off."""
    return dataclasses.replace(config, sensors=SensorParams()).with_values(
        "controller", stuck_samples=0
    )


def experiment_runs(base: Config) -> list[Run]:
    """The runs of the experiment on top of ``base`` (see the module docstring)."""
    ctrl = base.with_values("controller", kind="paper")
    pas = base.with_values("controller", kind="passive")
    flat_c, flat_p = (x.with_values("surface", profile="none") for x in (ctrl, pas))
    return [
        Run("controlled", "Eq. (17), MEMS sensors, uneven plate, saturation", ctrl),
        Run("passive", "passive input, same plate", pas),
        Run("controlled_ideal", "Eq. (17), ideal sensors", ideal_sensors(ctrl)),
        Run("passive_ideal", "passive input, ideal sensors", ideal_sensors(pas)),
        Run(
            "controlled_unsaturated",
            "Eq. (17), MEMS, no saturation",
            ctrl.with_values("actuator", u_max=math.inf),
        ),
        Run("controlled_flat", "Eq. (17), MEMS sensors, flat plate", flat_c),
        Run("passive_flat", "passive input, flat plate", flat_p),
    ]


def reduction_db(vib_passive: float, vib_controlled: float) -> float:
    """Vibration reduction 20·log10(vib_passive / vib_controlled), in dB (< 0: worse)."""
    return 20.0 * math.log10(vib_passive / vib_controlled)


def extra_metrics(result: SimulationResult) -> dict[str, float]:
    """u_std (std of u over the scan window), saturated_fraction (share of samples
    of the whole run with |u| at u_max), speed_error_mean and speed_std (mean of
    ẋ_t − V_d and std of ẋ_t over the scan window, m/s)."""
    cfg = result.config
    window = result.t >= cfg.simulation.window_start
    u = result["u"]
    return {
        "u_std": float(np.std(u[window])),
        "saturated_fraction": float(np.mean(np.abs(u) >= cfg.actuator.u_max)),
        "speed_error_mean": float(np.mean(result["drive_vel"][window]) - cfg.reference.speed),
        "speed_std": float(np.std(result["drive_vel"][window])),
    }


@dataclass(frozen=True)
class Experiment:
    """Results of the experiment: runs, their results and metrics, and the seed spread.

    ``metrics`` maps a run name to :func:`~scanvib.sim.metrics.compute_metrics`
    plus :func:`extra_metrics` and ``reduction_db`` (dB, controlled runs only);
    ``seeds`` holds one row of :func:`seed_spread` per plate.
    """

    base: Config
    runs: list[Run]
    results: dict[str, SimulationResult]
    metrics: dict[str, dict[str, float | None]]
    seeds: list[dict[str, float]]


def _batch(configs: list[Config], keep: bool = False) -> BatchResult:
    """``configs`` through the batch kernel; a failed run raises as :func:`simulate` does."""
    batch = simulate_many(configs, keep_trajectories=keep)
    for i in np.flatnonzero(batch.failed):
        simulate(configs[i])  # the run's own exception, as a single run raises it
        raise diverged(float(batch.diverged_at[i]))  # not reached: simulate raised
    return batch


#: Runs of each further plate of :func:`seed_spread` (controlled, passive, controlled_ideal).
SPREAD_RUNS = 3
#: Plates of :func:`seed_spread` per call of the batch kernel (one step of the progress bar).
PLATES_PER_CHUNK = 8


def seed_spread(
    base: Config, count: int, first: dict[str, float], job: Steps | None = None
) -> list[dict[str, float]]:
    """The reduction on ``count`` plates: seeds base + k for the surface and the sensors.

    ``first`` holds the vib_rms values of k = 0 (the main runs), which are not rerun;
    the other plates go through the batch kernel, :data:`PLATES_PER_CHUNK` at a time;
    ``job`` (:func:`scanvib.io.progress.steps`) counts their runs chunk by chunk.
    """
    plates = []
    for k in range(count):
        cfg = base.with_values("surface", seed=base.surface.seed + k)
        cfg = cfg.with_values("sensors", seed=base.sensors.seed + k)
        plates.append(cfg)
    vibs = [first]
    for lo in range(1, count, PLATES_PER_CHUNK):
        chunk = plates[lo : lo + PLATES_PER_CHUNK]
        runs = [experiment_runs(cfg)[:SPREAD_RUNS] for cfg in chunk]  # controlled, passive, ideal
        if job is not None:
            job.begin(f"seed spread: plates {lo + 1}–{lo + len(chunk)} of {count}")
        vib = _batch([r.config for plate in runs for r in plate]).column("vib_rms")
        names = [r.name for r in runs[0]]
        vibs += [dict(zip(names, map(float, v), strict=True)) for v in vib.reshape(-1, SPREAD_RUNS)]
        if job is not None:
            job.done(vib.size)
    rows = []
    for cfg, vib in zip(plates, vibs, strict=True):
        seeds = (cfg.surface.seed, cfg.sensors.seed)
        vp, vc, vi = (vib[n] for n in ("passive", "controlled", "controlled_ideal"))
        dbs = (reduction_db(vp, vc), reduction_db(vp, vi))
        rows.append(dict(zip(SEED_COLUMNS, (*seeds, vp, vc, vi, *dbs), strict=True)))
    return rows


def check_options(base: Config, seeds: int) -> None:
    """Raise ParameterError unless ``seeds`` ≥ 1, the controller is sampled and the
    experiment's estimated time and memory are within the limits.

    The experiment runs :func:`experiment_runs` once and its first three runs
    on each further plate (:func:`seed_spread`); each is costed by
    :func:`scanvib.sim.budget.run_cost`, and each must also fit alone.
    """
    if seeds < 1:
        raise ParameterError(f"seeds = {seeds!r} is out of range; allowed: >= 1")
    if base.controller.sample_rate <= 0:
        raise ParameterError(
            f"controller.sample_rate = {base.controller.sample_rate!r} is out of range for the "
            "experiment; allowed: > 0 Hz (the sampled controller, e.g. --preset mems)"
        )
    from scanvib.sim.budget import check_cost, check_run, run_cost

    runs = experiment_runs(base)
    costs = [run_cost(r.config) for r in runs]
    for run in runs:
        check_run(run.config)  # each run alone, named by its field
    seconds = sum(c[1] for c in costs) + (seeds - 1) * sum(c[1] for c in costs[:SPREAD_RUNS])
    check_cost(
        f"seeds = {seeds} ({len(runs)} runs, then 3 on each of {seeds - 1} more plates)",
        nbytes=sum(c[0] for c in costs) + seeds * len(SEED_COLUMNS) * 8.0,
        seconds=seconds,
        allowed="fewer seeds or shorter runs",
    )


def run_experiment(
    base: Config, seeds: int = DEFAULT_SEEDS, progress: ProgressOption = None
) -> Experiment:
    """Simulate every run of :func:`experiment_runs` and the seed spread over
    ``seeds`` plates (≥ 1; see :func:`check_options`).

    ``progress``: a bar of all runs on standard error (:func:`scanvib.io.progress.steps`;
    ``None`` on a terminal outside CI, ``True``/``False`` forced); a callable instead
    receives ``7 main runs``, then each chunk of the seed spread
    (``seed spread: plates 2–9 of N``).

    Raises :class:`~scanvib.errors.SimulationError` if a run diverges.
    """
    check_options(base, seeds)
    runs = experiment_runs(base)
    results: dict[str, SimulationResult] = {}
    metrics: dict[str, dict[str, float | None]] = {}
    total = len(runs) + SPREAD_RUNS * (seeds - 1)
    with steps(total, "experiment", progress) as job:
        job.begin(f"{len(runs)} main runs")
        batch = _batch([run.config for run in runs], keep=True)
        assert batch.trajectories is not None
        for i, run in enumerate(runs):
            result = SimulationResult(config=run.config, data=batch.trajectories[i])
            results[run.name] = result
            metrics[run.name] = (
                batch.run_metrics(i) | extra_metrics(result) | {"reduction_db": None}
            )
        job.done(len(runs))
        for _, ctrl, pas in PAIRS:
            vp, vc = metrics[pas]["vib_rms"], metrics[ctrl]["vib_rms"]
            assert vp is not None and vc is not None
            metrics[ctrl]["reduction_db"] = reduction_db(vp, vc)
        first = {name: float(metrics[name]["vib_rms"] or math.nan) for name in results}
        spread = seed_spread(base, seeds, first, job)
    return Experiment(base, runs, results, metrics, spread)


def _fmt(value: float | None, spec: str = ".17g") -> str:
    return "" if value is None or not math.isfinite(value) else format(value, spec)


def _csv(header: tuple[str, ...], rows: list[list[str]]) -> str:
    return "\n".join(",".join(r) for r in [list(header), *rows]) + "\n"


def _figures(exp: Experiment, out: Path) -> list[tuple[str, str]]:
    from scanvib.io.figures import Series, line_plot  # matplotlib only where figures are made

    c, p, ci, pi = (
        exp.results[n] for n in ("controlled", "passive", "controlled_ideal", "passive_ideal")
    )
    u_max = exp.base.actuator.u_max
    lim = [
        Series(c.t, np.full(c.t.size, s * u_max), lab, "k:")
        for s, lab in ((1, rf"$\pm u_{{max}}$ = ±{u_max:g}"), (-1, "_nolegend_"))
        if math.isfinite(u_max)
    ]
    acc = r"$\ddot{\tilde x}_s$  [m/s²]"
    plots = (  # file, caption, column, scale, y label, (controlled, passive), extra curves
        ("fig6a.png", "Fig. 6(a): drive position x_t", "drive_pos", 1e3, r"$x_t$  [mm]", (c, p),
         []),
        ("fig6b.png", "Fig. 6(b): drive speed ẋ_t", "drive_vel", 1.0, r"$\dot x_t$  [m/s]", (c, p),
         [Series(c.t, c["ref_vel"], r"$v_{td}$", "k-.")]),
        ("fig7a.png", "Fig. 7(a): relative head acceleration x̃̈_s, MEMS sensors", "rel_acc", 1.0,
         acc, (c, p), []),
        ("fig7b.png", "Fig. 7(b): motor input u", "u", 1.0, "u  [input units]", (c, p), lim),
        ("fig7_ideal.png", "x̃̈_s with ideal sensors (separates the sensor effect)", "rel_acc", 1.0,
         acc, (ci, pi), []),
    )  # fmt: skip
    for fname, caption, key, k, ylabel, (a, b), extra in plots:
        series = [
            Series(a.t, k * a[key], "controlled (Eq. 17)"),
            Series(b.t, k * b[key], "passive (velocity-matched u)", "--"),
            *extra,
        ]
        title = caption.replace("x̃̈_s", r"$\ddot{\tilde x}_s$").replace("ẋ_t", r"$\dot x_t$")
        line_plot(out / fname, series, xlabel="t  [s]", ylabel=ylabel, title=title)
    return [(f[0], f[1]) for f in plots]


REPORT = """# scanvib: Section 5 (experiment) in simulation

## Set-up

scanvib {version}. Plant: b_t/m_t = {p.bt_mt:g}, c_t/m_t = {p.ct_mt:g}, k_s/m_s = {p.ks_ms:g},
c_s/m_s = {p.cs_ms:g}, friction `{p.friction}` (d = {p.d:g} m/s²). Controller: Eq. (17),
α = {c.alpha:g}, β = {c.beta:g}, T = {c.T:g} s, sampled at {c.sample_rate:g} Hz (one sample
of delay: {c.delay}), feed-forward: {c.feedforward}. V_d = {b.reference.speed:g} m/s. Runs of
{b.simulation.duration:g} s, scan window from {b.simulation.window_start:g} s, RK4 sub-step
{b.simulation.dt:g} s. Every parameter of every run is in `params.json`.

- **Plate**: profile `{f.profile}` (for `random`: {rms_um:g} µm RMS, correlation length
  {corr_mm:g} mm, seed {f.seed}); normal load N/m_s = {f.normal_load:g} m/s². A random profile
  is stationary along the path, so the window RMS belongs to the plate and not to where a
  seam falls; the paper only says "uneven iron plate".
- **Saturation**: |u| ≤ u_max = {a.u_max:g} = {u_ratio:.3g} × (c_t/b_t)·V_d = {u_ratio:.3g} ×
  {matched:.4g}; rate limit {a.rate_max:g}/s; anti-windup: {a.anti_windup}. Unsaturated, the
  design peaks at |u| = {m[controlled_unsaturated][u_max]:.3g}, so the limit acts on
  {sat_pct:.1f}% of the samples of run `controlled` (start transient and noise peaks).
- **Sensors** (enabled: {s.enabled}; drive/head): noise
  {s.drive_acc_noise:.3g}/{s.head_acc_noise:.3g} m/s²/√Hz, bias
  {s.drive_acc_bias:+.3g}/{s.head_acc_bias:+.3g} m/s² (standstill calibration:
  {s.calibrate_bias}), scale {s.drive_acc_scale:+.3g}/{s.head_acc_scale:+.3g}, LSB
  {s.drive_acc_lsb:.3g} m/s², range ±{s.drive_acc_range:.3g} m/s², rate
  {s.drive_acc_rate:g}/{s.head_acc_rate:g} Hz, seed {s.seed}. The `*_ideal` runs replace the
  sensor section by perfect readings and switch stuck-reading detection off.
- **Passive run**: constant u = {b.passive_input:.6g}, same plate and sensor seed.

## Vibration reduction

Reduction = 20·log10(vib_rms passive / vib_rms controlled), vib_rms = RMS of x̃̈_s over the
scan window; negative means the controller vibrates more than the passive run.

| case | vib_rms controlled [m/s²] | vib_rms passive [m/s²] | reduction [dB] |
|---|---|---|---|
{pairs}

Across {n_seeds} plates (surface and sensor seeds + 0 … {last_seed}; `seeds.csv`):

| | median | min | max | plates with reduction > 0 |
|---|---|---|---|---|
{spread}

## What drives the result

- **Sensor noise sets a floor.** On a flat plate the controller with MEMS sensors gives
  vib_rms {m[controlled_flat][vib_rms]:.3g} m/s² against {m[passive_flat][vib_rms]:.3g} m/s²
  passive ({m[controlled_flat][reduction_db]:+.1f} dB): accelerometer noise enters u through
  the 2β·m_t/b_t gain on ẍ_t and through the α-weighted relative-velocity estimate, and the
  drive then shakes the head (std of u over the window: {m[controlled][u_std]:.3g} with MEMS
  sensors, {m[controlled_ideal][u_std]:.3g} ideal). Across the plates the controlled MEMS
  level stays within {r[vib_controlled][0]:.3g}–{r[vib_controlled][1]:.3g} m/s².
- **The plate sets the passive level**: {r[vib_passive][0]:.3g}–{r[vib_passive][1]:.3g} m/s²
  across the plates. With no feedback the head sticks in the dead zone and slips in bursts
  (Fig. 7a), as often and as hard as that plate's slope force makes it. The dB figure
  therefore mostly measures the plate against the controller's noise floor.
- **Ideal sensors**: {m[controlled_ideal][vib_rms]:.3g} m/s² on this plate
  ({m[controlled_ideal][reduction_db]:+.1f} dB), from {r[vib_controlled_ideal][0]:.3g} to
  {r[vib_controlled_ideal][1]:.3g} m/s² across the plates: with the dead zone, small changes
  decide whether the head keeps slipping. **Saturation**: without it the reduction is
  {m[controlled_unsaturated][reduction_db]:+.2f} dB (with it {m[controlled][reduction_db]:+.2f} dB).
- **Speed**: mean ẋ_t − V_d over the window is {m[controlled][speed_error_mean]:+.3g} m/s
  controlled (MEMS), {m[controlled_ideal][speed_error_mean]:+.3g} m/s (ideal) and
  {m[passive][speed_error_mean]:+.3g} m/s passive (still accelerating, time constant m_t/c_t).
  The controlled ẋ_t wanders (std over the window {m[controlled][speed_std]:.2g} m/s with MEMS
  sensors, {m[controlled_ideal][speed_std]:.2g} m/s ideal, {m[controlled_flat][speed_std]:.2g}
  m/s MEMS on the flat plate; Fig. 6b): the estimator passes x̃̈_s, slips and sensor noise
  alike, to the speed with a DC gain αT² = {at2:.3g} s.

## Metrics

Units: m/s² (vib), m (rel_pos), m/s (speed), s (settling), input units (u), dB. u_std and
speed_error_mean are over the scan window, saturated_fraction over the whole run. Also in
`metrics.csv`.

{metrics}

## Figures

{figures}x̃̈_s in the figures and the metrics is the simulated relative acceleration of the head,
not the accelerometer reading. The passive input is constant, so the sensors do not enter it:
`passive` and `passive_ideal` are the same run.
"""


def _report(exp: Experiment, figures: list[tuple[str, str]]) -> str:
    b, m, s = exp.base, exp.metrics, exp.base.sensors
    matched, c_T = b.plant.ct_mt / b.plant.bt_mt * b.reference.speed, b.controller.T
    col = {k: np.array([r[k] for r in exp.seeds]) for k in exp.seeds[0]}
    spread = []
    for label, key in (
        ("MEMS sensors [dB]", "db_mems"),
        ("ideal sensors [dB]", "db_ideal"),
        ("vib_rms passive [m/s²]", "vib_passive"),
        ("vib_rms controlled, MEMS [m/s²]", "vib_controlled"),
    ):
        v, db = col[key], key.startswith("db")
        stats = (format(x, "+.2f" if db else ".4g") for x in (np.median(v), v.min(), v.max()))
        pos = f"{int(np.sum(v > 0))}/{v.size}" if db else ""
        spread.append(f"| {label} | " + " | ".join(stats) + f" | {pos} |")
    pairs = [
        f"| {label} | {m[c]['vib_rms']:.4g} | {m[p]['vib_rms']:.4g} | {m[c]['reduction_db']:+.2f} |"
        for label, c, p in PAIRS
    ]
    names = (*METRIC_NAMES, *EXTRA_NAMES)
    table = ["| run | description | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for run in exp.runs:
        cells = [_fmt(m[run.name][k], ".4g") or "—" for k in names]
        table.append(f"| {markdown_cell(run.name)} | {markdown_cell(run.description)} | "
                     + " | ".join(cells) + " |")  # fmt: skip
    return REPORT.format(
        version=__version__, b=b, p=b.plant, c=b.controller, f=b.surface, a=b.actuator, s=s, m=m,
        rms_um=1e6 * b.surface.rms, corr_mm=1e3 * b.surface.correlation_length, matched=matched,
        u_ratio=b.actuator.u_max / matched, sat_pct=100 * m["controlled"]["saturated_fraction"],
        pairs="\n".join(pairs), n_seeds=len(exp.seeds), last_seed=len(exp.seeds) - 1,
        spread="\n".join(spread), metrics="\n".join(table),
        r={k: (v.min(), v.max()) for k, v in col.items()}, at2=b.controller.alpha * c_T**2,
        figures="".join(f"![{cap}]({fn})\n\n*{cap}*\n\n" for fn, cap in figures),
    )  # fmt: skip


def write_experiment(exp: Experiment, out: str | Path) -> list[Path]:
    """Write figures, ``metrics.csv``, ``seeds.csv``, ``params.json`` and ``report.md``."""
    with batch():  # one set: renamed together at the end, or not at all
        out = prepare_dir(out)
        figures = _figures(exp, out)
        names = (*METRIC_NAMES, *EXTRA_NAMES)
        rows = [[r.name, *(_fmt(exp.metrics[r.name][k]) for k in names)] for r in exp.runs]
        write_text(out / "metrics.csv", _csv(("run", *names), rows))
        seeds = [[_fmt(row[k]) for k in SEED_COLUMNS] for row in exp.seeds]
        write_text(out / "seeds.csv", _csv(SEED_COLUMNS, seeds))
        reductions = {label: exp.metrics[c]["reduction_db"] for label, c, _ in PAIRS}
        from scanvib.config.effect import effective_dict

        # Each run as it was run: only the fields that took effect in it.
        runs = {run.name: effective_dict(run.config) for run in exp.runs}
        info = provenance(exp.base, runs=runs, metrics=exp.metrics, reduction_db=reductions)
        write_json(out / "params.json", {**info, "seeds": exp.seeds})
        write_text(out / "report.md", _report(exp, figures))
        names = [f for f, _ in figures] + ["metrics.csv", "seeds.csv", "params.json", "report.md"]
        return [out / n for n in names]
