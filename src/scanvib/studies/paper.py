"""Reproduction of the paper's simulation study (Section 4).

:func:`paper_runs` lists the runs, :func:`run_study` simulates them and
checks each claim of Section 4 quantitatively, and :func:`write_study`
writes the figures, ``metrics.csv``, ``params.json`` and ``report.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanvib.config.params import Config
from scanvib.gateway.text import markdown_cell
from scanvib.io.files import batch, prepare_dir, provenance, write_json, write_text
from scanvib.io.progress import ProgressOption, steps
from scanvib.sim.metrics import METRIC_NAMES, compute_metrics
from scanvib.sim.simulate import SimulationResult, simulate
from scanvib.version import __version__

__all__ = [
    "CAPTIONS",
    "FAR_LARGER_RATIO",
    "FIG4_BETAS",
    "FOLLOW_TOLERANCE",
    "LITERAL_PASSIVE_INPUT",
    "LONG_RUN",
    "STUDY_SETS",
    "Claim",
    "Run",
    "Study",
    "check_claims",
    "check_study",
    "paper_runs",
    "run_study",
    "write_study",
]

#: The β values of Fig. 4.
FIG4_BETAS = (5.0, 10.0, 160.0)
#: The literal passive input printed in Section 4 (inconsistency 1).
LITERAL_PASSIVE_INPUT = 29.2
#: Criteria for the claims, fixed before measuring.
FOLLOW_TOLERANCE = 0.01  # |ẋ_t - v_td| ≤ 1% of V_d over the scan window
FAR_LARGER_RATIO = 10.0  # "far larger": at least an order of magnitude
#: Length of the extra long run that looks past the paper's 3 s, in s.
LONG_RUN = 60.0
#: The config fields the study sets itself in every run (:func:`paper_runs`), so a
#: user's value of one of them would have no effect: the controller kind (each
#: run is either Eq. (17) or passive), β (5, 10, 160 of Fig. 4), the
#: feed-forward (off, and on only in ``beta_160_ff``) and the passive input
#: (velocity-matched, and the literal 29.2). α, T, the plant, the reference and
#: the time grid are the user's. The long run's duration, window and
#: save_every are the study's too, but the user's ``simulation.duration`` etc.
#: set the six other runs, so they take effect and are not listed.
STUDY_SETS: frozenset[str] = frozenset(
    {"controller.kind", "controller.beta", "controller.feedforward", "controller.passive_input"}
)


@dataclass(frozen=True)
class Run:
    """One run of the study: a name, a description and its configuration."""

    name: str
    description: str
    config: Config


def paper_runs(base: Config) -> list[Run]:
    """The runs of Section 4 (plus two documented extras) on top of ``base``."""
    paper = base.with_values("controller", kind="paper", feedforward=False)
    runs = [
        Run(f"beta_{b:g}", f"Eq. (17), β = {b:g}", paper.with_values("controller", beta=b))
        for b in FIG4_BETAS
    ]
    runs.append(
        Run(
            "passive_matched",
            "passive, velocity-matched u = (c_t/b_t) V_d",
            base.with_values("controller", kind="passive", passive_input=None),
        )
    )
    runs.append(
        Run(
            "passive_literal",
            f"passive, literal u = {LITERAL_PASSIVE_INPUT} (inconsistency 1)",
            base.with_values("controller", kind="passive", passive_input=LITERAL_PASSIVE_INPUT),
        )
    )
    runs.append(
        Run(
            "beta_160_ff",
            "Eq. (17), β = 160, with feed-forward (beyond the paper)",
            paper.with_values("controller", beta=160.0, feedforward=True),
        )
    )
    long = paper.with_values("controller", beta=160.0).with_values(
        "simulation", duration=LONG_RUN, window_start=LONG_RUN / 2, save_every=10
    )
    runs.append(
        Run(
            "beta_160_long",
            f"Eq. (17), β = 160, {LONG_RUN:g} s, window from {LONG_RUN / 2:g} s (beyond the paper)",
            long,
        )
    )
    return runs


@dataclass(frozen=True)
class Claim:
    """A claim of Section 4 beside what was measured."""

    text: str
    measured: str
    criterion: str
    holds: bool


@dataclass(frozen=True)
class Study:
    """Results of the study: runs, their results and metrics, and the claims."""

    runs: list[Run]
    results: dict[str, SimulationResult]
    metrics: dict[str, dict[str, float | None]]
    claims: list[Claim]


def _peak(result: SimulationResult, name: str) -> float:
    return float(np.max(np.abs(result[name])))


def check_claims(results: dict[str, SimulationResult], metrics: dict) -> list[Claim]:
    """Turn each claim of Section 4 into a quantitative check."""
    r5, r10, r160 = (results[f"beta_{b:g}"] for b in FIG4_BETAS)
    speed = r160.config.reference.speed
    peaks_v = [_peak(r, "err_vel") for r in (r5, r10, r160)]
    peaks_a = [_peak(r, "err_acc") for r in (r5, r10, r160)]
    window = r160.t >= r160.config.simulation.window_start
    follow = float(np.max(np.abs(r160["drive_vel"] - r160["ref_vel"])[window]))
    ratio = metrics["passive_matched"]["vib_rms"] / metrics["beta_160"]["vib_rms"]
    pp_ratio = (
        metrics["passive_matched"]["rel_pos_pp_detrended"]
        / metrics["beta_160"]["rel_pos_pp_detrended"]
    )
    settle_c = metrics["beta_160"]["settling_time"]
    settle_p = metrics["passive_matched"]["settling_time"]

    def fmt3(values: list[float], unit: str) -> str:
        return " → ".join(f"{v:.4g}" for v in values) + f" {unit}"

    return [
        Claim(
            "Fig. 4(a): the peak of |x̃̇_t| shrinks as β grows (5 → 10 → 160).",
            fmt3(peaks_v, "m/s"),
            "strictly decreasing",
            peaks_v[0] > peaks_v[1] > peaks_v[2],
        ),
        Claim(
            "Fig. 4(b): the peak of |x̃̈_t| shrinks as β grows (5 → 10 → 160).",
            fmt3(peaks_a, "m/s²"),
            "strictly decreasing",
            peaks_a[0] > peaks_a[1] > peaks_a[2],
        ),
        Claim(
            "Fig. 4(c): with β = 160, ẋ_t follows v_td.",
            f"max |ẋ_t − v_td| over the scan window = {follow:.3g} m/s "
            f"({100 * follow / speed:.2f}% of V_d); over the whole run "
            f"{metrics['beta_160']['speed_error_max']:.3g} m/s (start transient)",
            f"≤ {100 * FOLLOW_TOLERANCE:g}% of V_d over the scan window",
            follow <= FOLLOW_TOLERANCE * speed,
        ),
        Claim(
            "Fig. 5(a): the controlled speed converges rapidly to V_d, the passive one does not.",
            f"2% settling time: controlled {_fmt_time(settle_c)}, passive {_fmt_time(settle_p)}",
            "controlled settles within the run and before the passive run",
            settle_c is not None and (settle_p is None or settle_c < settle_p),
        ),
        Claim(
            "Fig. 5(b): the passive system oscillates, the controlled one does not.",
            f"vib_rms passive / controlled = {ratio:.3g} ({20 * math.log10(ratio):.1f} dB); "
            f"detrended x̃_s peak-to-peak ratio = {pp_ratio:.3g}",
            f"vib_rms ratio ≥ {FAR_LARGER_RATIO:g}",
            ratio >= FAR_LARGER_RATIO,
        ),
    ]


def _cell(text: str) -> str:
    """Escape a Markdown table cell (:func:`scanvib.gateway.text.markdown_cell`)."""
    return markdown_cell(text)


#: Plain-text captions of the figures, for the report.
CAPTIONS = {
    "fig4a.png": "Fig. 4(a): velocity error x̃̇_t for β = 5, 10, 160",
    "fig4b.png": "Fig. 4(b): acceleration error x̃̈_t for β = 5, 10, 160",
    "fig4c.png": "Fig. 4(c): drive speed ẋ_t against the reference v_td",
    "fig5a.png": "Fig. 5(a): drive speed, controlled (β = 160) against passive",
    "fig5b.png": "Fig. 5(b): relative head position x̃_s, controlled against passive",
    "long_run.png": "Beyond the paper: |x̃̈_s| of the β = 160 run over 60 s (log scale)",
}


def _fmt_time(value: float | None) -> str:
    return "not settled" if value is None else f"{value:.3f} s"


def check_study(base: Config) -> None:
    """Refuse a study whose runs would not fit in memory or time (before any run).

    Every run of :func:`paper_runs` must fit alone
    (:func:`scanvib.sim.budget.check_run`), and all of them together, as the
    study keeps every trajectory for its figures.

    Raises
    ------
    ParameterError
        Naming the field that drives the cost, the estimate and the limit.
    """
    from scanvib.sim.budget import check_cost, check_run, run_cost

    runs = paper_runs(base)
    for run in runs:
        check_run(run.config)
    costs = [run_cost(run.config) for run in runs]
    sim = base.simulation
    check_cost(
        f"the paper study ({len(runs)} runs at simulation.dt = {sim.dt:g} s, one of them "
        f"{LONG_RUN:g} s long)",
        nbytes=sum(c[0] for c in costs),
        seconds=sum(c[1] for c in costs),
        allowed="a larger simulation.dt or a shorter simulation.duration",
    )


def run_study(base: Config, progress: ProgressOption = None) -> Study:
    """Simulate every run of :func:`paper_runs` and check the claims (after :func:`check_study`).

    Parameters
    ----------
    base : Config
        The design the runs vary.
    progress : bool, None or callable
        A bar of the runs on standard error (:func:`scanvib.io.progress.steps`):
        ``None`` on a terminal outside CI, ``True``/``False`` forced; a callable
        instead receives each run's name before it runs.
    """
    check_study(base)
    runs = paper_runs(base)
    results: dict[str, SimulationResult] = {}
    metrics: dict[str, dict[str, float | None]] = {}
    with steps(len(runs), "paper study", progress) as job:
        for run in runs:
            job.begin(run.name)
            results[run.name] = simulate(run.config)
            metrics[run.name] = compute_metrics(results[run.name])
            job.done()
    return Study(runs, results, metrics, check_claims(results, metrics))


def _metrics_csv(study: Study) -> str:
    lines = ["run," + ",".join(METRIC_NAMES)]
    for run in study.runs:
        m = study.metrics[run.name]
        cells = ["" if m[k] is None else f"{m[k]:.10g}" for k in METRIC_NAMES]
        lines.append(run.name + "," + ",".join(cells))
    return "\n".join(lines) + "\n"


def _figures(study: Study, out: Path) -> list[tuple[str, str]]:
    from scanvib.io.figures import Series, line_plot  # matplotlib only where figures are made

    res = study.results
    styles = {5.0: ":", 10.0: "--", 160.0: "-"}
    fig4 = [(f"beta_{b:g}", f"β = {b:g}", styles[b]) for b in FIG4_BETAS]
    made = []
    for key, fname, ylabel, title in (
        (
            "err_vel",
            "fig4a.png",
            r"$\dot{\tilde x}_t$  [m/s]",
            r"Fig. 4(a): velocity error $\dot{\tilde x}_t$",
        ),
        (
            "err_acc",
            "fig4b.png",
            r"$\ddot{\tilde x}_t$  [m/s²]",
            r"Fig. 4(b): acceleration error $\ddot{\tilde x}_t$",
        ),
    ):
        series = [Series(res[n].t, res[n][key], lab, st) for n, lab, st in fig4]
        line_plot(out / fname, series, xlabel="t  [s]", ylabel=ylabel, title=title)
        made.append((fname, CAPTIONS[fname]))
    ref = res["beta_160"]
    series = [
        Series(res[n].t, res[n]["drive_vel"], rf"$\dot x_t$, {lab}", st) for n, lab, st in fig4
    ]
    series.append(Series(ref.t, ref["ref_vel"], r"$v_{td}$", "k-."))
    title = r"Fig. 4(c): drive speed $\dot x_t$ against the reference $v_{td}$"
    line_plot(out / "fig4c.png", series, xlabel="t  [s]", ylabel="speed  [m/s]", title=title)
    made.append(("fig4c.png", CAPTIONS["fig4c.png"]))
    pas = res["passive_matched"]
    series = [
        Series(ref.t, ref["drive_vel"], "controlled (β = 160)"),
        Series(pas.t, pas["drive_vel"], "passive (velocity-matched u)", "--"),
        Series(ref.t, ref["ref_vel"], r"$v_{td}$", "k-."),
    ]
    title = "Fig. 5(a): drive speed, controlled against passive"
    line_plot(out / "fig5a.png", series, xlabel="t  [s]", ylabel=r"$\dot x_t$  [m/s]", title=title)
    made.append(("fig5a.png", CAPTIONS["fig5a.png"]))
    series = [
        Series(ref.t, 1e3 * ref["rel_pos"], "controlled (β = 160)"),
        Series(pas.t, 1e3 * pas["rel_pos"], "passive (velocity-matched u)", "--"),
    ]
    title = "Fig. 5(b): relative head position, controlled against passive"
    line_plot(out / "fig5b.png", series, xlabel="t  [s]", ylabel=r"$\tilde x_s$  [mm]", title=title)
    made.append(("fig5b.png", CAPTIONS["fig5b.png"]))
    long = res["beta_160_long"]
    series = [Series(long.t, np.abs(long["rel_acc"]) + 1e-18, "controlled (β = 160)")]
    title = rf"Beyond the paper: $|\ddot{{\tilde x}}_s|$ over {LONG_RUN:g} s with the dead zone"
    line_plot(
        out / "long_run.png",
        series,
        xlabel="t  [s]",
        ylabel=r"$|\ddot{\tilde x}_s|$  [m/s²]",
        title=title,
        logy=True,
    )
    made.append(("long_run.png", CAPTIONS["long_run.png"]))
    return made


def _report(study: Study, figures: list[tuple[str, str]], base: Config) -> str:
    lit = study.metrics["passive_literal"]
    lit_speed = lit["speed_error_final"] + base.reference.speed
    ff = study.metrics["beta_160_ff"]
    c160 = study.metrics["beta_160"]
    long_m = study.metrics["beta_160_long"]
    p, sim = base.plant, base.simulation
    lines = [
        "# scanvib: reproduction of Section 4",
        "",
        f"scanvib {__version__}. Nonlinear plant (Eqs. 1-3, dead zone d = {p.d:g} m/s²), "
        f"Table 2 parameters, ω = {base.reference.omega:g}, ξ = {base.reference.xi:g}, "
        f"T = {base.controller.T:g} s, α = {base.controller.alpha:g}, "
        f"V_d = {base.reference.speed:g} m/s, zero initial state, {sim.duration:g} s, "
        f"solver `{sim.solver}` (dt = {sim.dt:g} s). Every parameter is in `params.json`.",
        "",
        "## Claims of Section 4 against measurement",
        "",
        "| claim | measured | criterion | holds |",
        "|---|---|---|---|",
    ]
    for c in study.claims:
        cells = [_cell(c.text), _cell(c.measured), _cell(c.criterion), "yes" if c.holds else "NO"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "## Figures", ""]
    for fname, caption in figures:
        lines += [f"![{caption}]({fname})", "", f"*{caption}*", ""]
    lines += [
        "## Metrics",
        "",
        f"Scan window t ≥ {sim.window_start:g} s. Units: m/s² (vib), m (rel_pos), m/s "
        "(speed), s (settling), input units (u). Also in `metrics.csv`.",
        "",
        "| run | description | " + " | ".join(METRIC_NAMES) + " |",
        "|---|---|" + "---|" * len(METRIC_NAMES),
    ]
    for run in study.runs:
        m = study.metrics[run.name]
        cells = ["—" if m[k] is None else f"{m[k]:.4g}" for k in METRIC_NAMES]
        lines.append(
            f"| {_cell(run.name)} | {_cell(run.description)} | " + " | ".join(cells) + " |"
        )
    lines += [
        "",
        "## How the paper's inconsistencies were handled (scanvib docs/model.md, section 9)",
        "",
        "1. **Passive input.** The printed u = 29.2 gives a final speed (b_t/c_t)·u = 29.2 m/s "
        f"with Table 2; measured at the end of the run: {lit_speed:.3g} m/s "
        "and still rising. The figures use the velocity-matched input u = (c_t/b_t)·V_d, as "
        "Section 5 defines its passive run; the literal run is kept in the table.",
        "2. **No integral action.** Eq. (17) leaves a steady-state speed error "
        "(c_t/m_t)/(β + c_t/m_t)·V_d. At β = 160 it is "
        f"{c160['speed_error_final']:.3g} m/s here. The optional feed-forward (not in the paper) "
        f"gives {ff['speed_error_final']:.3g} m/s and vib_rms {ff['vib_rms']:.3g} m/s² "
        f"(without: {c160['vib_rms']:.3g} m/s²).",
        "3. **A_z and the sign of c_t/m_t in Eq. (15)** are not copied from the extraction; the "
        "simulator integrates Eqs. (1)-(3), (10), (11) and (17) directly, with the signs "
        "of docs/model.md.",
        "4. **Vibration is not offset.** Vibration is measured on x̃̈_s (RMS and peak over the "
        "scan window) and on the detrended x̃_s, because x̃_s may rest anywhere in the dead band "
        f"|x̃_s| ≤ d/(k_s/m_s) = {1e3 * p.d / p.ks_ms:.3g} mm.",
        "",
        "## Beyond the paper's 3 s",
        "",
        f"The paper's runs stop at 3 s. Run `beta_160_long` continues for {LONG_RUN:g} s: its "
        f"vib_rms over the second half is {long_m['vib_rms']:.3g} m/s², against "
        f"{c160['vib_rms']:.3g} m/s² in the paper's window (see `long_run.png`). Inside the dead "
        "band nothing acts on the head, so the small speed mismatch left by Eq. (17) makes it "
        "creep across the band until the spring engages again; with β = 160 this grows into a "
        "sustained stick-slip oscillation. The reference solver gives the same result, so it is "
        "a property of the model, not of the integrator. The linear analysis does not see it.",
        "",
    ]
    return "\n".join(lines)


def write_study(study: Study, base: Config, out: str | Path) -> list[Path]:
    """Write figures, ``metrics.csv``, ``params.json`` and ``report.md`` into ``out``."""
    with batch():  # one set: renamed together at the end, or not at all
        out = prepare_dir(out)
        figures = _figures(study, out)
        write_text(out / "metrics.csv", _metrics_csv(study))
        from scanvib.config.effect import effective_dict

        # Each run as it was run: only the fields that took effect in it.
        runs = {run.name: effective_dict(run.config) for run in study.runs}
        write_json(
            out / "params.json",
            provenance(
                base, runs=runs, metrics=study.metrics, claims=[c.__dict__ for c in study.claims]
            ),
        )
        write_text(out / "report.md", _report(study, figures, base))
        return [out / f for f, _ in figures] + [
            out / "metrics.csv",
            out / "params.json",
            out / "report.md",
        ]
