"""Figures (the only module that imports matplotlib).

Each function draws one PNG and writes it atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from scanvib.io.files import write_bytes_with


@dataclass(frozen=True)
class Series:
    """One curve: x and y samples, a legend label and an optional line style."""

    x: np.ndarray
    y: np.ndarray
    label: str
    style: str = "-"


def save(fig: plt.Figure, path: str | Path) -> Path:
    """Save a figure as PNG atomically and close it."""
    try:
        return write_bytes_with(path, lambda handle: fig.savefig(handle, format="png", dpi=120))
    finally:
        plt.close(fig)


def line_plot(
    path: str | Path,
    series: Sequence[Series],
    *,
    xlabel: str,
    ylabel: str,
    title: str,
    logy: bool = False,
) -> Path:
    """A labelled line plot of several series, saved as PNG."""
    fig, ax = plt.subplots(figsize=(7.0, 4.0), layout="constrained")
    for s in series:
        ax.plot(s.x, s.y, s.style, label=s.label, linewidth=1.3)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return save(fig, path)


# ---------------------------------------------------------------- analysis figures (issue 3)


@dataclass(frozen=True)
class Response:
    """One frequency response: complex samples H(jω), a legend label and a line style."""

    H: np.ndarray
    label: str
    style: str = "-"


def heat_map(
    path: str | Path,
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    *,
    xlabel: str,
    ylabel: str,
    title: str,
    zlabel: str,
    mark: tuple[float, float] | None = None,
    mark_label: str = "design",
    xlog: bool = False,
    ylog: bool = False,
) -> Path:
    """A heat map of z (shape (len(y), len(x))) with the region z ≥ 0 hatched.

    The colour scale is centred at z = 0 (blue < 0 < red), the contour z = 0 is
    drawn in black and ``mark`` is shown as a star.
    """
    from matplotlib.colors import TwoSlopeNorm

    fig, ax = plt.subplots(figsize=(7.0, 5.0), layout="constrained")
    finite = z[np.isfinite(z)]
    lo = min(float(finite.min()) if finite.size else -1.0, -1e-9)
    hi = max(float(finite.max()) if finite.size else 1.0, 1e-9)
    mesh = ax.pcolormesh(x, y, z, shading="nearest", cmap="RdBu_r", norm=TwoSlopeNorm(0.0, lo, hi))
    fig.colorbar(mesh, ax=ax, label=zlabel)
    if x.size > 1 and y.size > 1 and hi > 0.0:
        ax.contourf(x, y, z, levels=[0.0, hi], colors="none", hatches=["//"])
        if lo < 0.0:
            ax.contour(x, y, z, levels=[0.0], colors="k", linewidths=1.5)
    if mark is not None:
        ax.plot(
            *mark,
            marker="*",
            color="gold",
            markersize=16,
            markeredgecolor="k",
            ls="none",
            label=mark_label,
        )
    ax.plot([], [], color="k", lw=1.5, label="stability boundary (max Re p = 0)")
    ax.fill([], [], facecolor="none", hatch="//", edgecolor="k", label="unstable")
    if xlog:
        ax.set_xscale("log")
    if ylog:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8, framealpha=0.85)
    return save(fig, path)


def bode_plot(
    path: str | Path,
    omega: np.ndarray,
    responses: Sequence[Response],
    *,
    title: str,
    markers: Sequence[tuple[float, str]] = (),
    hlines_db: Sequence[float] = (),
    hlines_deg: Sequence[float] = (),
) -> Path:
    """Magnitude (dB) and unwrapped phase (degrees) against ω (rad/s, log axis).

    The phase is unwrapped from the highest frequency down, where it is taken
    in (−180°, 180°].

    ``markers`` are vertical lines (ω, text); ``hlines_db``/``hlines_deg`` are
    reference levels, e.g. 0 dB and −180°.
    """
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True, layout="constrained")
    for r in responses:
        mag = 20.0 * np.log10(np.maximum(np.abs(r.H), 1e-300))
        phase = np.degrees(np.unwrap(np.angle(r.H)))
        # Anchor the unwrapped curve at the highest frequency, in (−180°, 180°].
        phase -= 360.0 * np.round((phase[-1] - np.degrees(np.angle(r.H[-1]))) / 360.0)
        ax_m.semilogx(omega, mag, r.style, label=r.label, linewidth=1.3)
        ax_p.semilogx(omega, phase, r.style, label=r.label, linewidth=1.3)
    for level in hlines_db:
        ax_m.axhline(level, color="0.5", lw=0.8, ls=":")
    for level in hlines_deg:
        ax_p.axhline(level, color="0.5", lw=0.8, ls=":")
    for w, text in markers:
        if np.isfinite(w):
            for ax in (ax_m, ax_p):
                ax.axvline(w, color="tab:red", lw=0.9, ls="--")
            ax_m.annotate(
                text,
                (w, 0.02),
                xycoords=("data", "axes fraction"),
                rotation=90,
                fontsize=8,
                color="tab:red",
                ha="right",
                va="bottom",
            )
    ax_m.set_ylabel("magnitude  [dB]")
    ax_p.set_ylabel("phase  [deg]")
    ax_p.set_xlabel("ω  [rad/s]")
    ax_m.set_title(title)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    ax_m.legend(loc="best", fontsize=8)
    return save(fig, path)


# ---------------------------------------------------------------- robustness figures (issue 5)


@dataclass(frozen=True)
class Histogram:
    """One histogram panel: samples, an x label and marked values (x, legend label)."""

    values: np.ndarray
    xlabel: str
    marks: Sequence[tuple[float, str]] = ()


def histogram_plot(
    path: str | Path, panels: Sequence[Histogram], *, title: str, bins: int = 30
) -> Path:
    """Histograms side by side (non-finite samples are left out), saved as PNG."""
    fig, axes = plt.subplots(
        1, len(panels), figsize=(5.0 * len(panels), 4.0), layout="constrained", squeeze=False
    )
    for ax, panel in zip(axes[0], panels, strict=True):
        values = np.asarray(panel.values, dtype=float)
        values = values[np.isfinite(values)]
        if values.size:
            ax.hist(values, bins=bins, color="tab:blue", alpha=0.8)
        else:  # every run failed: say so on the panel instead of an empty frame
            ax.text(0.5, 0.5, "no finite values", ha="center", va="center",
                    transform=ax.transAxes)  # fmt: skip
        marked = False
        for (x, label), style in zip(panel.marks, ("k--", "r:", "g-."), strict=False):
            if np.isfinite(x):
                ax.axvline(x, color=style[0], ls=style[1:], lw=1.3, label=label)
                marked = True
        ax.set_xlabel(panel.xlabel)
        ax.set_ylabel("runs")
        ax.grid(True, alpha=0.3)
        if marked:  # a legend without entries is a raw matplotlib warning
            ax.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    return save(fig, path)


# ---------------------------------------------------------------- comparison figures (issue 6)


def stacked_plot(
    path: str | Path,
    panels: Sequence[tuple[Sequence[Series], str]],
    *,
    xlabel: str,
    title: str,
) -> Path:
    """Line plots stacked over a shared x axis, one (series, y label) per panel; PNG."""
    fig, axes = plt.subplots(
        len(panels), 1, figsize=(8.0, 2.8 * len(panels) + 0.6), sharex=True,
        layout="constrained", squeeze=False,
    )  # fmt: skip
    for ax, (series, ylabel) in zip(axes[:, 0], panels, strict=True):
        for s in series:
            ax.plot(s.x, s.y, s.style, label=s.label, linewidth=1.0)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=7, ncol=2, framealpha=0.85)
    axes[-1, 0].set_xlabel(xlabel)
    axes[0, 0].set_title(title)
    return save(fig, path)


# ---------------------------------------------------------------- identification figures (issue 7)


@dataclass(frozen=True)
class Panel:
    """One panel of :func:`panel_plot`: curves, a y label, vertical marks (x, label)."""

    series: Sequence[Series]
    ylabel: str
    logy: bool = False
    vlines: Sequence[tuple[float, str]] = ()
    logx: bool = False


def panel_plot(path: str | Path, panels: Sequence[Panel], *, xlabel: str, title: str,
               sharex: bool = False) -> Path:  # fmt: skip
    """Panels stacked vertically, each a labelled line plot, saved as PNG."""
    fig, axes = plt.subplots(
        len(panels), 1, figsize=(8.0, 2.6 * len(panels) + 0.6), layout="constrained",
        squeeze=False, sharex=sharex,
    )  # fmt: skip
    for ax, panel in zip(axes[:, 0], panels, strict=True):
        for s in panel.series:
            ax.plot(s.x, s.y, s.style, label=s.label, linewidth=0.9)
        for (x, label), (color, ls) in zip(
            panel.vlines, (("tab:red", "--"), ("0.4", ":"), ("tab:green", "-.")), strict=False
        ):
            if np.isfinite(x):
                ax.axvline(x, color=color, lw=1.1, ls=ls, label=label)
        if panel.logy:
            ax.set_yscale("log")
        if panel.logx:
            ax.set_xscale("log")
        ax.set_ylabel(panel.ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel(xlabel)
    axes[0, 0].set_title(title)
    return save(fig, path)
