"""The robustness study's outputs: summary, ``runs.csv``, histograms, ``params.json``, report.

:func:`summary` counts the runs of a :class:`~scanvib.studies.robustness.Robustness`
by the criterion of :mod:`scanvib.studies.robustness` and gives percentiles and the
worst runs; :func:`write_robustness` writes the files.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.io.files import batch, csv_text, prepare_dir, provenance, write_json, write_text
from scanvib.studies.robustness import COLUMNS, GROWTH_LIMIT, LEVEL_LIMIT, RATIOS, Robustness
from scanvib.version import __version__

__all__ = ["INTS", "PERCENTILES", "WORST", "summary", "write_robustness"]

#: Percentiles reported, in %.
PERCENTILES = (0.0, 5.0, 25.0, 50.0, 75.0, 95.0, 100.0)
WORST = 5  # worst cases listed per criterion
INTS = ("run", "sensor_seed", "stable")  # integer columns


def summary(study: Robustness) -> dict[str, Any]:
    """Counts, percentiles (over the runs that finished; SI units) and the worst runs."""
    stable, diverged = study.column("stable") == 1.0, np.isfinite(study.column("diverged_at"))
    growing = (study.column("growth") > GROWTH_LIMIT) & (study.column("late_level") > 1.0)
    pct = {}
    for name in ("vib_rms", "speed_error_final", "speed_error_rms"):
        v = study.column(name)
        v = v[np.isfinite(v)]
        pct[name] = {f"p{p:g}": float(np.percentile(v, p)) if v.size else None for p in PERCENTILES}

    def rows(order: np.ndarray) -> list[dict[str, float]]:
        return [dict(zip(COLUMNS, map(float, study.table[i]), strict=True)) for i in order[:WORST]]

    vib = np.nan_to_num(study.column("vib_rms"), nan=np.inf)
    err = np.nan_to_num(np.abs(study.column("speed_error_final")), nan=np.inf)
    return {
        "runs": len(study.table),
        "interrupted": study.interrupted,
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
        "The runs go through the batch kernel (`scanvib.sim.batch.simulate_many` with the "
        "nominal design), in chunks over numba threads; only their metrics are kept.",
        "",
        *(
            [
                f"**Interrupted**: {info['runs']} of {study.requested} runs finished.",
                "",
            ]
            if study.interrupted
            else []
        ),
        "## Stability",
        "",
        f"**{info['stable']}/{info['runs']} runs stable ({100 * info['fraction_stable']:.1f}%).** "
        f"Unstable: {info['diverged']} failed (diverged, or refused before they started as an "
        f"unstable loop: `diverged_at` = 0), {info['growing']} with growing vibration "
        f"(vib_rms_tail, the RMS of x̃̈_s over the last third of the window, > {GROWTH_LIMIT:g} × "
        "the RMS over its first two thirds and above the nominal "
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
        ("speed_error_rms", "m/s"),
    ):
        cells = [f"{v:.4g}" if v is not None else "—" for v in (n[name], *pct[name].values())]
        lines.append(f"| {name} [{unit}] | " + " | ".join(cells) + " |")
    lines += [
        "",
        "speed_error_final is one sample (ẋ_t − V_d at the end of the run); with MEMS noise it "
        "is dominated by the speed jitter. speed_error_rms (RMS of ẋ_t − v_td over the scan "
        "window) measures the tracking.",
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
    with batch():  # one set: renamed together at the end, or not at all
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
            Histogram(study.column("speed_error_rms"), "speed_error_rms  [m/s]",
                      [(nom["speed_error_rms"], "nominal")]),
        ]  # fmt: skip
        n, pm = len(study.table), 100 * study.spread
        title = f"{n} runs, ±{pm:g}% on each plant ratio, seed {study.seed}"
        histogram_plot(out / "histogram.png", panels, title=title)
        options = {
            "runs": n,
            "requested": study.requested,
            "spread": study.spread,
            "seed": study.seed,
            "ratios": RATIOS,
        }
        options |= {"growth_limit": GROWTH_LIMIT, "level_limit": LEVEL_LIMIT}
        info_json = provenance(study.base, robustness=options, nominal=study.nominal, summary=info)
        write_json(out / "params.json", info_json)
        write_text(out / "report.md", _report(study, info))
        return [out / n for n in ("runs.csv", "histogram.png", "params.json", "report.md")]
