"""The design page's Bokeh figures and texts, drawn from :mod:`scanvib.ui.live` records.

The texts use the very formats ``scanvib analyze`` prints its lines in
(``dominant pole: -7.061+12.34j rad/s, damping 0.497``), so a number on the
page reads as the command line shows it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from bokeh.models import BoxAnnotation, ColumnDataSource, Span
from bokeh.plotting import figure

from scanvib.ui.live import Analysis, Run, metrics_rows

__all__ = [
    "Figures",
    "analysis_lines",
    "clear_run",
    "dominant_line",
    "make_figures",
    "metrics_markdown",
    "show_analysis",
    "show_run",
]

_DESIGN, _PASSIVE, _REF = "#1f77b4", "#ff7f0e", "#7f7f7f"


def dominant_line(analysis: Analysis) -> str:
    """``analyze``'s line for the dominant pole (``—`` for a method it does not analyse).

    Examples
    --------
    >>> a = Analysis("paper", None, None, {"re": -7.0612, "im": 12.3456, "damping": 0.4968},
    ...              True, None, None, None)
    >>> dominant_line(a)
    'dominant pole: -7.061+12.35j rad/s, damping 0.497'
    """
    dom = analysis.dominant
    if dom is None:
        return "dominant pole: — (scanvib analyze covers paper, passive and rig)"
    return f"dominant pole: {dom['re']:.4g}{dom['im']:+.4g}j rad/s, damping {dom['damping']:.3g}"


def _margins_line(m: dict[str, Any], kind: str) -> str:
    if kind == "rig":
        return (f"margins at the motor input: gain {m['gain_margin_db']:.4g} dB, phase "
                f"{m['phase_margin_deg']:.4g} deg, delay {m['delay_margin_s']:.4g} s")  # fmt: skip
    cross = m["phase_crossover_rad_s"]
    gm = (f"{m['gain_margin_db']:.4g} dB at {cross:.4g} rad/s" if cross == cross
          else "infinite (no phase crossover)")  # fmt: skip
    return (f"margins: phase {m['phase_margin_deg']:.4g} deg at {m['gain_crossover_rad_s']:.4g} "
            f"rad/s, gain {gm}; delay {m['delay_margin_s']:.4g} s")  # fmt: skip


def _cycle_line(lc: dict[str, Any] | None) -> str:
    if lc is None:
        return "limit cycle: — (predicted for Eq. 17 and passive designs, in the background)"
    cycle = (f"{lc['frequency_hz']:.4g} Hz, {1e3 * lc['amplitude_m_s']:.4g} mm/s in ẋ_t − v_td"
             if lc["sustained"] else "none")  # fmt: skip
    rest = lc.get("from_rest")
    reached = "" if rest is None else f"; reached from rest: {rest['sustained']}"
    return f"limit cycle ({lc['loop']} loop, {lc['method']}): {cycle}{reached}"


def analysis_lines(analysis: Analysis) -> list[str]:
    """The analysis as ``scanvib analyze`` prints it: dominant pole, verdict, margins, cycle.

    Examples
    --------
    >>> a = Analysis("passive", np.array([-0.55 + 0j, -0.94 + 50.2j]), None,
    ...              {"re": -0.55, "im": 0.0, "damping": 1.0}, True, None, None, None)
    >>> analysis_lines(a)[:2]
    ['dominant pole: -0.55+0j rad/s, damping 1', 'stable: True (max Re p = -0.55 1/s)']
    """
    worst = None if analysis.s_poles is None else float(np.max(analysis.s_poles.real))
    verdict = f"stable: {analysis.stable}"
    if worst is not None:
        verdict += f" (max Re p = {worst:.4g} 1/s)"
    lines = [dominant_line(analysis), verdict]
    if analysis.spectral_radius is not None:
        lines.append(f"sampled loop spectral radius {analysis.spectral_radius:.6g} (stable: < 1)")
    if analysis.margins is not None:
        lines.append(_margins_line(analysis.margins, analysis.kind))
    lines.append(_cycle_line(analysis.limit_cycle))
    return lines


def _g(value: float | None) -> str:
    return "—" if value is None or (isinstance(value, float) and math.isnan(value)) else (
        f"{value:.4g}"
    )  # fmt: skip


def metrics_markdown(run: Run) -> str:
    """The metrics table (design beside passive) as Markdown.

    Examples
    --------
    >>> from scanvib.ui.live import Trace
    >>> e = np.zeros(0)
    >>> run = Run(Trace(e, e, e, e, e, e, {"vib_rms": 0.0123, "u_max": 0.3}),
    ...           Trace(e, e, e, e, e, e, {"vib_rms": 0.05, "u_max": 0.05}))
    >>> print(metrics_markdown(run).splitlines()[2])
    | vib_rms [m/s²] | 0.0123 | 0.05 |
    """
    lines = ["| metric | design | passive |", "|---|---|---|"]
    lines += [f"| {label} | {_g(a)} | {_g(b)} |" for label, a, b in metrics_rows(run)]
    return "\n".join(lines)


@dataclasses.dataclass(frozen=True)
class Figures:
    """The page's figures and the data sources their glyphs draw."""

    s_plane: Any
    z_plane: Any
    rel_acc: Any
    drive_vel: Any
    spectrum: Any
    s_poles: ColumnDataSource
    z_poles: ColumnDataSource
    runs: ColumnDataSource  #: t, rel_acc, drive_vel, ref_vel of the design
    passive: ColumnDataSource  #: t, rel_acc, drive_vel of the passive run
    spectra: ColumnDataSource  #: f, design, passive


def _fig(title: str, x: str, y: str, **kw: Any) -> Any:
    tools = "pan,wheel_zoom,box_zoom,reset,save"
    fig = figure(title=title, x_axis_label=x, y_axis_label=y, height=280,
                 sizing_mode="stretch_width", tools=tools, **kw)  # fmt: skip
    fig.toolbar.logo = None
    return fig


def make_figures() -> Figures:
    """Empty figures: the s-plane (stable half plane shaded), the z-plane (unit disk), the
    time curves of x̃̈_s and ẋ_t (design beside passive) and the spectrum of x̃̈_s.

    Examples
    --------
    >>> figs = make_figures()
    >>> figs.s_plane.xaxis.axis_label, figs.spectrum.xaxis.axis_label
    ('Re p [1/s]', 'f [Hz]')
    """
    s_src = ColumnDataSource({"re": [], "im": []})
    z_src = ColumnDataSource({"re": [], "im": []})
    runs = ColumnDataSource({"t": [], "rel_acc": [], "drive_vel": [], "ref_vel": []})
    passive = ColumnDataSource({"t": [], "rel_acc": [], "drive_vel": []})
    spectra = ColumnDataSource({"f": [], "design": [], "passive": []})
    s = _fig("closed-loop poles, s-plane (shaded: stable)", "Re p [1/s]", "Im p [rad/s]")
    s.add_layout(BoxAnnotation(right=0.0, fill_color="green", fill_alpha=0.07))
    s.add_layout(Span(location=0.0, dimension="height", line_dash="dashed", line_color="gray"))
    s.scatter("re", "im", source=s_src, marker="x", size=11, line_width=2, color=_DESIGN)
    z = _fig("sampled loop poles, z-plane (inside the unit circle: stable)", "Re z", "Im z",
             match_aspect=True)  # fmt: skip
    theta = np.linspace(0.0, 2.0 * np.pi, 181)
    z.patch(np.cos(theta), np.sin(theta), fill_color="green", fill_alpha=0.07, line_color="gray",
            line_dash="dashed")  # fmt: skip
    z.scatter("re", "im", source=z_src, marker="x", size=11, line_width=2, color=_DESIGN)
    acc = _fig("x̃̈_s, relative acceleration", "t [s]", "x̃̈_s [m/s²]")
    acc.line("t", "rel_acc", source=passive, color=_PASSIVE, legend_label="passive", alpha=0.8)
    acc.line("t", "rel_acc", source=runs, color=_DESIGN, legend_label="design")
    vel = _fig("ẋ_t, drive speed", "t [s]", "ẋ_t [m/s]", x_range=acc.x_range)
    vel.line("t", "drive_vel", source=passive, color=_PASSIVE, legend_label="passive", alpha=0.8)
    vel.line("t", "drive_vel", source=runs, color=_DESIGN, legend_label="design")
    vel.line("t", "ref_vel", source=runs, color=_REF, line_dash="dashed", legend_label="v_td")
    spec = _fig("spectrum of x̃̈_s over the scan window", "f [Hz]", "amplitude [m/s²]")
    spec.line("f", "passive", source=spectra, color=_PASSIVE, legend_label="passive", alpha=0.8)
    spec.line("f", "design", source=spectra, color=_DESIGN, legend_label="design")
    for fig in (acc, vel, spec):
        fig.legend.location = "top_right"
        fig.legend.click_policy = "hide"
    return Figures(s, z, acc, vel, spec, s_src, z_src, runs, passive, spectra)


def show_analysis(figs: Figures, analysis: Analysis) -> None:
    """Draw the poles of ``analysis`` (an empty plane when it has none).

    Examples
    --------
    >>> figs = make_figures()
    >>> a = Analysis("paper", np.array([-3 + 4j, -3 - 4j]), None, None, True, None, None, None)
    >>> show_analysis(figs, a)
    >>> figs.s_poles.data["im"], figs.z_plane.visible
    ([4.0, -4.0], False)
    """
    for src, poles in ((figs.s_poles, analysis.s_poles), (figs.z_poles, analysis.z_poles)):
        p = np.zeros(0, complex) if poles is None else np.asarray(poles, complex)
        src.data = {"re": p.real.tolist(), "im": p.imag.tolist()}
    figs.z_plane.visible = analysis.z_poles is not None


def show_run(figs: Figures, run: Run) -> None:
    """Draw the time curves and the spectra of ``run``.

    Examples
    --------
    >>> from scanvib.ui.live import Trace
    >>> t = np.linspace(0.0, 1.0, 5)
    >>> trace = Trace(t, t, t, t, t[:3], t[:3], {})
    >>> figs = make_figures()
    >>> show_run(figs, Run(trace, trace))
    >>> len(figs.runs.data["t"]), len(figs.spectra.data["f"])
    (5, 3)
    """
    d, p = run.design, run.passive
    figs.runs.data = {"t": d.t, "rel_acc": d.rel_acc, "drive_vel": d.drive_vel,
                      "ref_vel": d.ref_vel}  # fmt: skip
    figs.passive.data = {"t": p.t, "rel_acc": p.rel_acc, "drive_vel": p.drive_vel}
    n = min(d.freq.size, p.freq.size)
    figs.spectra.data = {"f": d.freq[:n], "design": d.amplitude[:n], "passive": p.amplitude[:n]}


def clear_run(figs: Figures) -> None:
    """Empty the time curves and the spectra (a run failed: no stale traces stay on screen).

    Examples
    --------
    >>> from scanvib.ui.live import Trace
    >>> t = np.linspace(0.0, 1.0, 5)
    >>> figs = make_figures()
    >>> show_run(figs, Run(Trace(t, t, t, t, t, t, {}), Trace(t, t, t, t, t, t, {})))
    >>> clear_run(figs)
    >>> len(figs.runs.data["t"]), len(figs.passive.data["t"]), len(figs.spectra.data["f"])
    (0, 0, 0)
    """
    figs.runs.data = {"t": [], "rel_acc": [], "drive_vel": [], "ref_vel": []}
    figs.passive.data = {"t": [], "rel_acc": [], "drive_vel": []}
    figs.spectra.data = {"f": [], "design": [], "passive": []}
