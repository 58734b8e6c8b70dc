"""Outputs of the comparison: table, recommendation, overlay figures and provenance.

The recommendation is generated from the measured table by fixed rules, so it
changes when the numbers do:

* a method is *eligible* in a scenario if its run did not diverge and it
  finished the scan no later than (1 + :data:`FINISH_SLACK`) × the fastest
  method's time (throughput is part of the job);
* the *recommended* method is the eligible one with the lowest ``vib_rms``;
* a method's vibration *grows* if ``vib_rms_end`` > :data:`GROWTH` × ``vib_rms``;
* the reasons quote the measured ratios (recommended against Eq. (17) and against
  the runner-up, each method's vib_rms in every other scenario relative to the
  ``flat`` plate (:data:`REFERENCE`), slow against passive) and, for the shapers,
  their residual vibration V on a linear mode at the mode error.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from scanvib.discrete.baselines import mode, pi_gains
from scanvib.discrete.shapers import design as design_shaper
from scanvib.discrete.shapers import sensitivity
from scanvib.gateway.text import markdown_cell
from scanvib.io.files import batch, prepare_dir, provenance, write_json, write_text
from scanvib.sim.metrics import METRIC_NAMES
from scanvib.studies.compare import EI_VTOL, EXTRA_NAMES, METHODS, MODE_ERRORS, Comparison, Outcome
from scanvib.version import __version__

__all__ = [
    "CSV_COLUMNS",
    "FINISH_SLACK",
    "GROWTH",
    "PLOT_POINTS",
    "REFERENCE",
    "REPORT_NOTES",
    "TABLE",
    "eligible",
    "recommendation",
    "recommended",
    "report",
    "table_csv",
    "table_markdown",
    "write_compare",
]

#: Eligible: finished within this fraction of the fastest method's time.
FINISH_SLACK = 0.10
#: "Vibration grows": vib_rms_end above this multiple of vib_rms.
GROWTH = 2.0
#: Columns of the Markdown table (all of them are in comparison.csv).
TABLE = ("vib_rms", "vib_peak", "settling_time", "speed_error_max", "u_max", "finish_time",
         "vib_rms_end")  # fmt: skip
CSV_COLUMNS = ("scenario", "method", "status", *METRIC_NAMES, *EXTRA_NAMES)
#: The scenario the others are compared with in the recommendation.
REFERENCE = "flat"
#: Rows kept per curve in the overlay figures.
PLOT_POINTS = 4000


def _num(value: float | None) -> float:
    return math.nan if value is None else float(value)


def _g(value: float | None, spec: str = ".3g") -> str:
    v = _num(value)
    return "—" if not math.isfinite(v) else format(v, spec)


def _limit(outcomes: dict[str, Outcome]) -> float:
    """(1 + FINISH_SLACK) × the fastest finish time (NaN: nobody finished), s."""
    times = [_num(o.metrics["finish_time"]) for o in outcomes.values() if o.ok]
    finite = [t for t in times if math.isfinite(t)]
    return (1.0 + FINISH_SLACK) * min(finite) if finite else math.nan


def eligible(outcomes: dict[str, Outcome]) -> list[str]:
    """Methods that did not diverge and finished within FINISH_SLACK of the fastest."""
    limit = _limit(outcomes)
    return [
        m for m, o in outcomes.items() if o.ok and _num(o.metrics["finish_time"]) <= limit
    ]  # fmt: skip


def _by_vib(outcomes: dict[str, Outcome], names: list[str]) -> list[str]:
    vib = {m: _num(outcomes[m].metrics["vib_rms"]) for m in names}
    return sorted((m for m in names if math.isfinite(vib[m])), key=lambda m: vib[m])


def recommended(outcomes: dict[str, Outcome]) -> str | None:
    """The eligible method with the lowest vib_rms (``None``: nobody finished)."""
    ranked = _by_vib(outcomes, eligible(outcomes))
    return ranked[0] if ranked else None


def _ratio(a: float | None, b: float | None) -> float:
    a, b = _num(a), _num(b)
    return a / b if b > 0 and math.isfinite(a) else math.nan


def _scenario_lines(name: str, description: str, outcomes: dict[str, Outcome]) -> list[str]:
    vib = {m: o.metrics["vib_rms"] for m, o in outcomes.items()}
    fin = {m: o.metrics["finish_time"] for m, o in outcomes.items()}
    pick = recommended(outcomes)
    if pick is None:
        return [f"- **{name}** ({description}): no method finished the scan inside its run."]
    ranked = _by_vib(outcomes, eligible(outcomes))
    text = (f"- **{name}** ({description}): use `{pick}` (vib_rms {_g(vib[pick])} m/s², finished "
            f"at {_g(fin[pick])} s).")  # fmt: skip
    if len(ranked) > 1:
        text += (f" Runner-up among the methods as fast: `{ranked[1]}`, "
                 f"{_g(_ratio(vib[ranked[1]], vib[pick]))}× the vibration.")  # fmt: skip
    if pick != "paper" and "paper" in outcomes:
        r, t = _ratio(vib["paper"], vib[pick]), fin["paper"]
        if "paper" in ranked:
            where = "finished in time"
        elif t is None:
            where = "did not finish"
        else:
            where = f"finished at {_g(t)} s, after the limit of {_g(_limit(outcomes))} s"
        text += f" Eq. (17): {_g(r)}× the vibration of `{pick}` ({where})."
    best = _by_vib(outcomes, [m for m in outcomes if outcomes[m].ok])
    if best and best[0] != pick:
        text += (f" Least vibration overall: `{best[0]}` ({_g(vib[best[0]])} m/s²), but it "
                 f"finished at {_g(fin[best[0]])} s.")  # fmt: skip
    late = [m for m, o in outcomes.items() if o.ok and fin[m] is None]
    if late:
        moving = []
        for m in late:
            r = outcomes[m].result
            assert r is not None
            tail = r.t >= r.t[-1] - 0.25 * (r.t[-1] - r.config.simulation.window_start)
            moving.append(f"`{m}` (max |ẋ_t| {1e3 * np.max(np.abs(r['drive_vel'][tail])):.3g} "
                          "mm/s over the last quarter of the window)")  # fmt: skip
        text += " Not finished inside the run: " + ", ".join(moving) + "."
    grows = [m for m, o in outcomes.items()
             if o.ok and _num(o.metrics["vib_rms_end"]) > GROWTH * _num(vib[m])]  # fmt: skip
    if grows:
        cells = [f"`{m}` ({_g(outcomes[m].metrics['vib_rms_end'])} m/s²)" for m in grows]
        text += (f" Vibration grows (vib_rms over the last quarter of the window > {GROWTH:g}× "
                 "vib_rms): " + ", ".join(cells) + ".")  # fmt: skip
    diverged = [m for m, o in outcomes.items() if not o.ok]
    if diverged:
        text += " Diverged: " + ", ".join(f"`{m}`" for m in diverged) + "."
    return [text]


def _relative(cmp: Comparison, scenario: str, methods: list[str]) -> str:
    ref, other = cmp.outcomes.get(REFERENCE, {}), cmp.outcomes.get(scenario, {})
    cells = [
        f"`{m}` ×{_g(_ratio(other[m].metrics['vib_rms'], ref[m].metrics['vib_rms']))}"
        for m in methods if m in ref and m in other
    ]  # fmt: skip
    return ", ".join(cells)


def recommendation(cmp: Comparison) -> list[str]:
    """The generated recommendation, as Markdown lines (rules in the module docstring)."""
    lines = []
    for s in cmp.scenarios:
        lines += _scenario_lines(s.name, s.description, cmp.outcomes[s.name])
    picks: dict[str, list[str]] = {}
    for s in cmp.scenarios:
        pick = recommended(cmp.outcomes[s.name])
        if pick is not None:
            picks.setdefault(pick, []).append(s.name)
    lines += ["", "Why, from the same numbers:", ""]
    order = sorted(picks, key=lambda m: -len(picks[m]))
    lines.append("- Recommended most often: " + "; ".join(
        f"`{m}` in {len(picks[m])} of {len(cmp.scenarios)} ({', '.join(picks[m])})" for m in order
    ) + ".")  # fmt: skip
    names = [m for m in METHODS if m in cmp.outcomes.get(REFERENCE, {})]
    by_name = {s.name: s for s in cmp.scenarios}
    nominal = by_name[REFERENCE].nominal if REFERENCE in by_name else cmp.scenarios[0].nominal
    f_n, zeta = mode(nominal)
    for s in cmp.scenarios:
        if s.name == REFERENCE or REFERENCE not in cmp.outcomes:
            continue
        text = f"- {s.name}: vib_rms relative to the {REFERENCE} plate: " + _relative(
            cmp, s.name, names
        )
        err = next((e for e in MODE_ERRORS if s.name == f"mode_{100 * e:+.0f}"), None)
        if err is not None:
            v = {
                k: float(sensitivity(design_shaper(k, f_n, zeta, EI_VTOL), f_n, zeta, [1 + err])[0])
                for k in ("zvd", "ei")
            }
            text += (f". On a linear mode the shapers would leave V = {v['zvd']:.3g} (ZVD) and "
                     f"{v['ei']:.3g} (EI) of the unshaped residual vibration there")  # fmt: skip
        lines.append(text + ".")
    pairs = [o for o in cmp.outcomes.values() if "passive" in o and "passive_slow" in o]
    vib = [_ratio(o["passive_slow"].metrics["vib_rms"], o["passive"].metrics["vib_rms"])
           for o in pairs]  # fmt: skip
    fin = [_ratio(o["passive_slow"].metrics["finish_time"], o["passive"].metrics["finish_time"])
           for o in pairs]  # fmt: skip
    vib, fin = [x for x in vib if math.isfinite(x)], [x for x in fin if math.isfinite(x)]
    if vib and fin:
        lines.append(
            f"- Scanning at half speed (passive): vib_rms ×{min(vib):.3g} … ×{max(vib):.3g} "
            f"of the passive run, time to finish ×{min(fin):.3g} … ×{max(fin):.3g}."
        )
    return lines


def table_markdown(cmp: Comparison) -> list[str]:
    """The comparison table: one row per (scenario, method)."""
    lines = ["| scenario | method | " + " | ".join(TABLE) + " |", "|---|---|" + "---|" * len(TABLE)]
    for o in cmp.rows():
        cells = [_g(o.metrics[k], ".4g") for k in TABLE]
        name = o.cell.method if o.ok else f"{o.cell.method} (diverged)"
        lines.append(f"| {markdown_cell(o.cell.scenario.name)} | {markdown_cell(name)} | "
                     + " | ".join(cells) + " |")  # fmt: skip
    return lines


def table_csv(cmp: Comparison) -> str:
    """comparison.csv: full precision, empty cells for None/NaN."""

    def cell(v: float | None) -> str:
        return "" if v is None or not math.isfinite(v) else format(float(v), ".17g")

    rows = [",".join(CSV_COLUMNS)]
    for o in cmp.rows():
        status = "ok" if o.ok else "diverged"
        values = [cell(o.metrics[k]) for k in (*METRIC_NAMES, *EXTRA_NAMES)]
        rows.append(",".join([o.cell.scenario.name, o.cell.method, status, *values]))
    return "\n".join(rows) + "\n"


def _figures(cmp: Comparison, out: Path) -> list[tuple[str, str]]:
    from scanvib.io.figures import Series, stacked_plot  # matplotlib only where figures are made

    made = []
    for s in cmp.scenarios:
        acc, vel = [], []
        for m, o in cmp.outcomes[s.name].items():
            if o.result is None:
                continue
            r, style = o.result, "--" if m.startswith("passive") else "-"
            k = max(1, r.t.size // PLOT_POINTS)
            acc.append(Series(r.t[::k], r["rel_acc"][::k], m, style))
            vel.append(Series(r.t[::k], 1e3 * r["drive_vel"][::k], m, style))
        fname = f"overlay_{s.name}.png"
        panels = [(acc, r"$\ddot{\tilde x}_s$  [m/s²]"), (vel, r"$\dot x_t$  [mm/s]")]
        stacked_plot(out / fname, panels, xlabel="t  [s]", title=f"{s.name}: {s.description}")
        made.append((fname, f"{s.name}: relative head acceleration x̃̈_s and drive speed ẋ_t"))
    return made


def _setup(cmp: Comparison) -> list[str]:
    b = cmp.base
    kp, ki = pi_gains(b)
    f_n, zeta = mode(b)
    lines = [
        f"scanvib {__version__}. Every method is sampled at {b.controller.sample_rate:g} Hz "
        "and runs on the same hybrid kernel, with the same input limit, sensors and seeds "
        f"within a scenario. Nominal mode f_n = {f_n:.4g} Hz, ζ = {zeta:.3g}; PI gains "
        f"K_p = {kp:.4g}, K_i = {ki:.4g} (1/s). Every parameter of every run is in "
        "`params.json`.",
        "",
        "| method | tuning rule |",
        "|---|---|",
        *(f"| `{m}` ({label}) | {rule} |" for m, (label, rule) in METHODS.items()),
        "",
        "| scenario | description | V_d [m/s] | u_max | run [s] | scan distance D [m] |",
        "|---|---|---|---|---|---|",
    ]
    for s in cmp.scenarios:
        c = s.config
        dist = "raster job" if s.distance is None else f"{s.distance:.4g}"
        u_max = f"{c.actuator.u_max:g}" if math.isfinite(c.actuator.u_max) else "none"
        lines.append(f"| {markdown_cell(s.name)} | {markdown_cell(s.description)} | "
                     f"{c.reference.speed:g} | {u_max} | "
                     f"{c.simulation.duration:.4g} | {dist} |")  # fmt: skip
    return lines


REPORT_NOTES = """Definitions. Metrics as in `scanvib.sim.metrics` (scan window from
`simulation.window_start`; for `passive_slow` the window starts twice as late and the run
is twice as long). **finish_time**: on a step, the first time the drive position reaches
the scan distance D = V_d·T/2; on the raster job, the first time after which |ẋ_t| stays
within 2% of the run's V_d to the end of the run (the drive has come to rest). —: not
within the run. **vib_rms_end**: RMS of x̃̈_s over the last quarter of the scan window.
settling_time is undefined for the raster job (the command ends at 0). The scenarios are
the long-scan suite's (`scanvib compare --list`; files in `scanvib.suite.scenarios`).
The recommendation below is generated from these numbers by the rules in
`scanvib.studies.compare_report`: among the methods that finished within {slack:g}% of the
fastest, the lowest vib_rms wins."""


def report(cmp: Comparison, figures: list[tuple[str, str]]) -> str:
    """report.md."""
    lines = ["# scanvib: the paper's controller against the usual fixes", "", *_setup(cmp), ""]
    lines += [REPORT_NOTES.format(slack=100 * FINISH_SLACK), "", "## Comparison", ""]
    lines += [*table_markdown(cmp), "", "Also in `comparison.csv` (every metric).", ""]
    lines += ["## Recommendation", "", *recommendation(cmp), "", "## Figures", ""]
    for fname, caption in figures:
        lines += [f"![{caption}]({fname})", "", f"*{caption}*", ""]
    return "\n".join(lines)


def _design_info(o: Outcome) -> dict:
    d, shaper = o.cell.design, o.cell.shaper
    info = {"period": d.period, "u_max": d.u_max, "rate_max": d.rate_max,
            "Cu": d.Cu.tolist(), "Du": d.Du.tolist()}  # fmt: skip
    if shaper is not None:
        info["shaper"] = {"name": shaper.name, "amplitudes": shaper.amplitudes.tolist(),
                          "times": shaper.times.tolist()}  # fmt: skip
    return info


def write_compare(cmp: Comparison, out: str | Path) -> list[Path]:
    """Write the overlays, ``comparison.csv``, ``params.json`` and ``report.md``."""
    with batch():  # one set: renamed together at the end, or not at all
        out = prepare_dir(out)
        figures = _figures(cmp, out)
        write_text(out / "comparison.csv", table_csv(cmp))
        from scanvib.config.effect import effective_dict

        # Each cell as it was run: only the fields that took effect in it.
        cells = {
            f"{o.cell.scenario.name}/{o.cell.method}": {
                "status": o.status, "metrics": o.metrics, "config": effective_dict(o.cell.config),
                "design_config": effective_dict(o.cell.design_config), "design": _design_info(o),
            }
            for o in cmp.rows()
        }  # fmt: skip
        scen = {
            s.name: {"description": s.description, "distance": s.distance} for s in cmp.scenarios
        }
        rules = {"finish_slack": FINISH_SLACK, "growth": GROWTH}
        info = provenance(cmp.base, scenarios=scen, methods=METHODS, cells=cells, rules=rules)
        write_json(out / "params.json", info)
        write_text(out / "report.md", report(cmp, figures))
        return [out / f for f, _ in figures] + [out / n for n in ("comparison.csv", "params.json",
                                                                 "report.md")]  # fmt: skip
