"""The files of ``scanvib analyze --out``: stability maps, Bode plots and ``analysis.md``.

:func:`write_outputs` writes them from the JSON-ready form of an analysis
(:meth:`scanvib.analysis.report.Analysis.to_dict`); every file goes through
:mod:`scanvib.io.files` (atomic), every figure through :mod:`scanvib.io.figures`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.analysis.maps import (
    BOUNDARY_LIMITS,
    Grid,
    StabilityMap,
    default_grids,
    stability_map,
)
from scanvib.analysis.stability import (
    DEFAULT_OMEGA,
    disturbance_response,
    estimator_response,
    gs_coefficients,
    loop_gain,
    routh_hurwitz_quartic,
)
from scanvib.config.params import Config
from scanvib.io.files import batch, prepare_dir, write_text
from scanvib.version import __version__

__all__ = ["report_markdown", "write_outputs"]


# ---------------------------------------------------------------- figures


def _map_figure(m: StabilityMap, path: Path) -> None:
    from scanvib.io.figures import heat_map

    labels = {"alpha": "α  [1/s]", "T": "T  [s]", "beta": "β  [1/s]"}
    heat_map(
        path,
        m.x.values,
        m.y.values,
        m.max_real,
        xlabel=labels[m.x.name],
        ylabel=labels[m.y.name],
        title=f"max Re(p) of the closed loop over ({m.x.name}, {m.y.name})",
        zlabel="max Re(p)  [1/s]",
        mark=m.design,
        mark_label=f"design ({m.x.name} = {m.design[0]:g}, {m.y.name} = {m.design[1]:g})",
        xlog=m.x.log,
        ylog=m.y.log,
    )


def _response_figures(config: Config, analysis: Mapping[str, Any], out: Path) -> list[str]:
    from scanvib.io.figures import Response, bode_plot

    w = DEFAULT_OMEGA[(DEFAULT_OMEGA >= 1e-1) & (DEFAULT_OMEGA <= 1e4)]
    T = config.controller.T
    est, ideal = estimator_response(config, w)
    bode_plot(
        out / "estimator_bode.png",
        w,
        [Response(est, "estimate w (Eq. 11)"), Response(ideal, "ideal differentiator jω", "--")],
        title=rf"Velocity estimate (Eq. 11) vs ideal differentiator, from $\tilde{{x}}_s$, "
        f"T = {T:g} s",
        markers=[(1.0 / T, "1/T"), (math.sqrt(config.plant.ks_ms), "√(k_s/m_s)")],
    )
    passive, closed = disturbance_response(config, w)
    bode_plot(
        out / "disturbance_bode.png",
        w,
        [Response(passive, "open loop (passive, u held)", "--"), Response(closed, "closed loop")],
        title=r"Disturbance on the detection unit → relative acceleration $\ddot{\tilde{x}}_s$",
    )
    made = ["estimator_bode.png", "disturbance_bode.png"]
    margins = analysis["margins"]
    if margins is not None:
        L = loop_gain(config, w)
        marks = [
            (margins["gain_crossover_rad_s"], f"PM = {margins['phase_margin_deg']:.1f}°"),
            (margins["phase_crossover_rad_s"], f"GM = {margins['gain_margin_db']:.1f} dB"),
        ]
        bode_plot(
            out / "loop_gain_bode.png",
            w,
            [Response(L, "L(jω), loop broken at u")],
            title="Loop gain broken at the motor input u",
            markers=[(x, t) for x, t in marks if x is not None and math.isfinite(x)],
            hlines_db=[0.0],
            hlines_deg=[-180.0],
        )
        made.append("loop_gain_bode.png")
    return made


# ---------------------------------------------------------------- report


def _fmt_pole(p: dict[str, Any]) -> str:
    re, im = p["re"], p["im"]
    value = f"{re:.4g}" if im == 0 else f"{re:.4g} {'+' if im > 0 else '−'} {abs(im):.4g}j"
    return value


def _positive_but_unstable(config: Config, maps: list[StabilityMap]) -> str:
    """A grid point where every A_i > 0 but the quartic of G_s is not Hurwitz."""
    for m in maps:
        if "T" not in (m.x.name, m.y.name):
            continue
        for yv in m.y.values:
            for xv in m.x.values:
                c = config.with_values("controller", **{m.x.name: float(xv), m.y.name: float(yv)})
                a = gs_coefficients(c)
                v = routh_hurwitz_quartic(a["A1"], a["A2"], a["A3"], a["A4"])
                if all(a[k] > 0 for k in a) and not v.holds:
                    return (
                        f"For example at {m.x.name} = {xv:g}, {m.y.name} = {yv:g} every A_i is "
                        "positive but (A₄A₃ − A₂)A₂ − A₄²A₁ = "
                        f"{v.conditions['(A4*A3 - A2)*A2 - A4^2*A1 > 0']:.4g} < 0, so G_s is "
                        "unstable."
                    )
    return ""


def _scaling_text(t1: dict[str, Any], alpha_a1: float) -> str:
    """What scaling the weights Q → qQ can and cannot achieve."""
    best = t1["best_over_scale_of_Q"]
    parts = []
    for key, what, sym in (("rho12", "Q_β", "ρ̄12"), ("rho13", "Q_z", "ρ̄13")):
        if best[key] > 0:
            parts.append(
                f"scaling {what} by a suitable q > 0 would make {sym} positive "
                f"(best {best[key]:.4g})"
            )
        else:
            parts.append(f"no scaling q > 0 of {what} makes {sym} positive (best {best[key]:.4g})")
    text = "For the weights given up to a factor: " + "; ".join(parts) + "."
    if best["rho13"] <= 0:
        text += (
            f" ρ̄2 = ‖CᵀC‖ is dominated by α·A₁ = {alpha_a1:.4g}, so the z-condition asks "
            "λmin(Q_z) to exceed a number of order (α(k_s/m_s)/T²)², while ρ̄6 = 2‖P_z‖² "
            "grows with the square of Q_z."
        )
    return text


def report_markdown(
    config: Config, a: Mapping[str, Any], maps: list[StabilityMap], figs: list[str]
) -> str:
    """``analysis.md``: the results for this design, in words.

    ``a`` is the JSON-ready analysis (:meth:`scanvib.analysis.report.Analysis.to_dict`),
    ``maps`` the stability maps and ``figs`` the figure files it shows.
    """
    c, p = config.controller, config.plant
    dom = a["dominant_pole"]
    t1 = a["theorem1"]
    k = t1["constants"]
    lines = [
        "# scanvib analyze: is this design stable?",
        "",
        f"scanvib {__version__}. Design: controller `{c.kind}`, α = {c.alpha:g} 1/s, "
        f"β = {c.beta:g} 1/s, T = {c.T:g} s, feed-forward {'on' if c.feedforward else 'off'}; "
        f"plant b_t/m_t = {p.bt_mt:g}, c_t/m_t = {p.ct_mt:g}, k_s/m_s = {p.ks_ms:g}, "
        f"c_s/m_s = {p.cs_ms:g}. The analysis uses the linearised loop (f = g, no dead zone, "
        "Eqs. 4-5): it answers whether small deviations die out, not how the dead band behaves.",
        "Inside the dead band nothing acts on the head, and on long runs the dead-zone plant can "
        "creep across the band into a sustained stick-slip oscillation that no pole shows "
        "(`scanvib paper`, run `beta_160_long`): check long runs by simulation.",
        "",
        "## Verdict (exact: the closed-loop poles)",
        "",
        f"The loop is **{'stable' if a['stable'] else 'UNSTABLE'}**: the largest real part of "
        f"its {len(a['poles'])} poles is {a['max_real_part']:.4g} 1/s.",
    ]
    if a["stable"]:
        lines.append(
            f"The slowest (dominant) pole is {_fmt_pole(dom)} rad/s: damping ratio "
            f"ζ = {dom['damping']:.3g}, natural frequency "
            f"{dom['natural_frequency_rad_s']:.4g} rad/s ({dom['natural_frequency_hz']:.3g} Hz), "
            f"time constant {dom['time_constant_s']:.3g} s, "
            f"so deviations settle to 2% in roughly {4 * dom['time_constant_s']:.3g} s."
        )
    least = min(a["poles"], key=lambda q: q["damping"] if math.isfinite(q["damping"]) else 9)
    lines += [
        f"The least damped pole is {_fmt_pole(least)} rad/s (ζ = {least['damping']:.3g}).",
        "",
        "| pole [rad/s] | damping ζ | ω_n [rad/s] | ω_n [Hz] |",
        "|---|---|---|---|",
    ]
    for q in a["poles"]:
        lines.append(
            f"| {_fmt_pole(q)} | {q['damping']:.4g} | {q['natural_frequency_rad_s']:.4g} | "
            f"{q['natural_frequency_hz']:.4g} |"
        )
    lines += [
        "",
        "For comparison, the plant alone has poles "
        + ", ".join(_fmt_pole({"re": r, "im": i}) for r, i in a["open_loop_poles"]["plant"])
        + " rad/s: the detection unit's resonance is the lightly damped pair.",
    ]
    if a["margins"] is not None:
        m = a["margins"]
        gm = (
            "infinite (the phase of L never reaches −180°)"
            if m["gain_margin"] is None or not math.isfinite(m["gain_margin"])
            else f"{m['gain_margin']:.4g} ({m['gain_margin_db']:.3g} dB) at "
            f"{m['phase_crossover_rad_s']:.4g} rad/s"
        )
        lines += [
            "",
            "## How far from instability",
            "",
            "Loop gain L broken at the motor input u (1 + L = 0 on the closed-loop poles):",
            f"- phase margin {m['phase_margin_deg']:.4g}° at the gain crossover "
            f"{m['gain_crossover_rad_s']:.4g} rad/s; an extra loop delay of "
            f"{1e3 * m['delay_margin_s']:.3g} ms would destabilise it;",
            f"- gain margin {gm};",
            f"- modulus margin min |1 + L| = {m['modulus_margin']:.4g} (at "
            f"{m['modulus_frequency_rad_s']:.4g} rad/s on the grid 10⁻² to 10⁵ rad/s; "
            "1 means the Nyquist curve never comes closer to −1 than the origin is).",
        ]
        if a["stability_boundaries"]:
            lines.append("")
            lines.append(
                "Changing one gain at a time (the others at the design), the loop "
                "becomes unstable at:"
            )
            units = {"alpha": "1/s", "T": "s", "beta": "1/s"}
            for name, b in a["stability_boundaries"].items():
                lo, hi = b["unstable_below"], b["unstable_above"]
                lo_t = "never below" if lo is None else f"below {lo:.4g} {units[name]}"
                hi_t = "never above" if hi is None else f"above {hi:.4g} {units[name]}"
                lines.append(
                    f"- {name}: {lo_t}; {hi_t} (searched {BOUNDARY_LIMITS[name][0]:g} "
                    f"to {BOUNDARY_LIMITS[name][1]:g})."
                )
    co = a["gs_coefficients"]
    rh = a["routh_hurwitz"]["conditions"]
    lines += [
        "",
        "## The paper's argument: G_s (Eqs. 13-14) and A_z (Eq. 16)",
        "",
        f"A₁ = {co['A1']:.6g}, A₂ = {co['A2']:.6g}, A₃ = {co['A3']:.6g}, A₄ = {co['A4']:.6g}. "
        f"Poles of G_s: {', '.join(_fmt_pole({'re': r, 'im': i}) for r, i in a['gs_poles'])} "
        "rad/s. The paper notes that every A_i is positive; that is necessary but not "
        "sufficient. The exact Routh-Hurwitz conditions:",
        "",
        "| condition | value | holds |",
        "|---|---|---|",
    ]
    for text, v in rh.items():
        lines.append(f"| {text} | {v['value']:.6g} | {'yes' if v['holds'] else 'NO'} |")
    lines += [
        "",
        f"G_s is **{'stable' if a['gs_stable'] else 'UNSTABLE'}**; A_z is "
        f"{'Hurwitz' if a['a_z']['hurwitz'] else 'not Hurwitz'} (same quartic). "
        + _positive_but_unstable(config, maps),
        "",
        "G_s describes x̃_s only once x̃̈_t has converged; the closed-loop poles above are the "
        "exact answer for the whole loop.",
        "",
        "## Theorem 1 (sufficient conditions, Eq. 22)",
        "",
        "With the identity weights unless set otherwise: λmin(Q_β) = "
        f"{k['lambda_min_Q_beta']:.4g}, λmin(Q_z) = {k['lambda_min_Q_z']:.4g}; "
        f"ρ̄1 = {k['rho1']:.4g}, ρ̄2 = {k['rho2']:.4g}, ρ̄4 = {k['rho4']:.4g}, "
        f"ρ̄5 = {k['rho5']:.4g}, ρ̄6 = {k['rho6']:.4g}, ρ̄8 = {k['rho8']:.4g}, "
        f"ρ̄11 = {k['rho11']:.4g}, ρ̄14 = {k['rho14']:.4g}.",
        "",
        f"- ρ̄12 = λmin(Q_β) − ρ̄11/β − 2ρ̄1/β² − ρ̄5 = {k['rho12']:.4g} "
        f"({'holds' if k['rho12'] > 0 else 'fails'})",
        f"- ρ̄13 = λmin(Q_z) − ρ̄2 − ρ̄6 = {k['rho13']:.4g} "
        f"({'holds' if k['rho13'] > 0 else 'fails'})",
        "",
        f"The conditions {'hold' if t1['holds'] else 'do not hold'} for this design. "
        + (
            f"The smallest β in {t1['beta_search_range'][0]:g} to {t1['beta_search_range'][1]:g} "
            f"1/s that satisfies them is {t1['minimal_beta']:.6g}."
            if t1["minimal_beta"] is not None
            else f"No β in {t1['beta_search_range'][0]:g} to {t1['beta_search_range'][1]:g} 1/s "
            "satisfies them."
        ),
        _scaling_text(t1, c.alpha * co["A1"]),
        "",
        "These conditions are sufficient, not necessary: failing them says nothing about "
        "stability. The exact answer is the pole verdict above. Lyapunov residuals: P_x "
        f"{t1['lyapunov_residuals']['P_x']:.2g}, P_z {t1['lyapunov_residuals']['P_z']:.2g} "
        "(relative). Readings chosen where the paper is ambiguous:",
        "",
    ]
    lines += [f"{i}. {r}" for i, r in enumerate(t1["readings"], 1)]
    if maps:
        lines += ["", "## Stability maps", ""]
        for m in maps:
            fname = f"stability_map_{m.x.name}_{m.y.name}.png"
            lines += [
                f"![max Re(p) over ({m.x.name}, {m.y.name})]({fname})",
                "",
                f"Over ({m.x.name}, {m.y.name}) with the other gains at the design: "
                f"{100 * float(np.mean(m.stable)):.1f}% of the "
                f"{m.stable.size} grid points are stable (hatched: unstable; star: design).",
                "",
            ]
    if figs:
        lines += ["## Frequency responses", ""]
        captions = {
            "estimator_bode.png": "Eq. (11) estimate vs the ideal differentiator: below 1/T the "
            "estimate is attenuated and phase-advanced (a high-pass); above 1/T it tracks jω.",
            "disturbance_bode.png": "Disturbance on the detection unit → x̃̈_s: the passive "
            "resonance peak at √(k_s/m_s) against the closed loop.",
            "loop_gain_bode.png": "Loop gain with the crossover frequencies of the margins.",
        }
        for f in figs:
            lines += [f"![{f}]({f})", "", captions.get(f, ""), ""]
    return "\n".join(lines) + "\n"


def write_outputs(
    config: Config,
    analysis: Mapping[str, Any],
    out: str | Path,
    grids: Mapping[str, Grid] | None = None,
    appendix: str = "",
) -> tuple[list[Path], list[StabilityMap]]:
    """Write the stability maps, response figures and ``analysis.md`` into ``out``.

    ``analysis`` is the JSON-ready analysis of ``config``
    (:meth:`scanvib.analysis.report.Analysis.to_dict`). ``grids`` holds the
    ``alpha``, ``T`` and ``beta`` grids (default: :func:`scanvib.analysis.maps.default_grids`);
    the maps are (α, T) and (α, β). ``appendix`` is Markdown that closes ``analysis.md``
    (the limit-cycle section). The files are renamed into place together when all
    are written (:func:`scanvib.io.files.batch`), so a failure keeps an older set
    whole. Returns the files written and the maps (for the JSON).
    """
    grids = default_grids() if grids is None else grids
    out = prepare_dir(out)
    maps = [
        stability_map(config, grids["alpha"], grids["T"]),
        stability_map(config, grids["alpha"], grids["beta"]),
    ]
    written = []
    with batch():
        for m in maps:
            path = out / f"stability_map_{m.x.name}_{m.y.name}.png"
            _map_figure(m, path)
            written.append(path)
        figs = _response_figures(config, analysis, out)
        written += [out / f for f in figs]
        markdown = report_markdown(config, analysis, maps, figs)
        if appendix:
            markdown += "\n" + appendix
        written.append(write_text(out / "analysis.md", markdown))
    return written, maps
