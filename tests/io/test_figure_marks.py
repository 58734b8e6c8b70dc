"""What the heat map and the panels mark (scanvib.io.figures): colours, proxies, defaults.

The heat map's docstring: blue < 0 < red, the region z >= 0 hatched, the
boundary z = 0 in black, the design as a star; its legend explains the
boundary (a black line) and the hatching. The panels draw each curve against
its own x and up to three vertical marks in three styles.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.contour import ContourSet

from scanvib.io.figures import Panel, Response, Series, bode_plot, heat_map, panel_plot


def legend_handles(ax: plt.Axes) -> dict[str, object]:
    legend = ax.get_legend()
    return {t.get_text(): h for t, h in zip(legend.get_texts(), legend.legend_handles, strict=True)}


def test_the_heat_map_explains_its_marks(tmp_path: Path, drawn: list[plt.Figure]) -> None:
    x, y = np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0])
    z = np.array([[-1.0, 0.5, 1.0], [-2.0, -0.5, 2.0]])
    heat_map(tmp_path / "h.png", x, y, z, xlabel="", ylabel="", title="", zlabel="z",
             mark=(2.0, 1.0))  # fmt: skip
    ax = drawn[0].axes[0]
    assert ax.get_xscale() == ax.get_yscale() == "linear"  # by default
    handles = legend_handles(ax)
    assert list(handles) == ["design", "stability boundary (max Re p = 0)", "unstable"]
    boundary, unstable = handles["stability boundary (max Re p = 0)"], handles["unstable"]
    assert to_rgba(boundary.get_color()) == to_rgba("k")  # as the contour is drawn
    assert unstable.get_hatch() == "//"  # as the region is hatched
    assert unstable.get_facecolor()[3] == 0.0  # see-through, as the region
    assert tuple(unstable.get_edgecolor()) == to_rgba("k")
    mesh = ax.collections[0]
    bar = drawn[0].axes[1]
    assert bar.get_ylim() == (-2.0, 2.0)  # the colour bar of this map's scale
    low, high = mesh.cmap(0.0), mesh.cmap(1.0)
    assert low[2] > low[0] and high[0] > high[2]  # blue below zero, red above
    assert min(mesh.cmap(0.5)[:3]) > 0.9  # a diverging map: near white at zero
    (filled,) = [c for c in ax.collections if isinstance(c, ContourSet) and c.filled]
    assert all(fc[3] == 0.0 for fc in filled.get_facecolor())  # only hatched: the map shows


def test_a_single_row_heat_map_has_no_region_to_hatch(
    tmp_path: Path, drawn: list[plt.Figure]
) -> None:
    heat_map(tmp_path / "row.png", np.array([1.0, 2.0]), np.array([1.0]),
             np.array([[-1.0, 1.0]]), xlabel="", ylabel="", title="", zlabel="")  # fmt: skip
    assert len(drawn[0].axes[0].collections) == 1  # the mesh alone


def test_panel_curves_use_their_own_x_and_three_mark_styles(
    tmp_path: Path, drawn: list[plt.Figure]
) -> None:
    x = np.array([10.0, 20.0, 30.0])
    marks = [(12.0, "a"), (15.0, "b"), (25.0, "c")]
    panel_plot(tmp_path / "p.png", [Panel([Series(x, x**2, "s")], "y", vlines=marks)],
               xlabel="", title="")  # fmt: skip
    ax = drawn[0].axes[0]
    curve, *lines = ax.get_lines()
    np.testing.assert_array_equal(curve.get_xdata(), x)
    np.testing.assert_array_equal(curve.get_ydata(), x**2)
    styles = [(float(v.get_xdata()[0]), v.get_linestyle(), to_rgba(v.get_color())) for v in lines]
    assert styles == [
        (12.0, "--", to_rgba("tab:red")),
        (15.0, ":", to_rgba("0.4")),
        (25.0, "-.", to_rgba("tab:green")),
    ]


def bode_curves(fig: plt.Figure) -> tuple[plt.Line2D, plt.Line2D]:
    ax_m, ax_p = fig.axes
    return ax_m.get_lines()[0], ax_p.get_lines()[0]


def test_the_phase_is_drawn_against_omega_from_its_own_start(
    tmp_path: Path, drawn: list[plt.Figure]
) -> None:
    """A phase from +90° down to −100°: it ends in (−180°, 180°] as it is, so it stays."""
    omega = np.logspace(0, 2, 50)
    degrees = np.linspace(90.0, -100.0, 50)
    H = np.exp(1j * np.radians(degrees))
    bode_plot(tmp_path / "b.png", omega, [Response(H, "r")], title="", hlines_db=[-3.0])
    mag, phase = bode_curves(drawn[0])
    np.testing.assert_array_equal(phase.get_xdata(), omega)
    np.testing.assert_allclose(phase.get_ydata(), degrees, atol=1e-9)
    np.testing.assert_allclose(mag.get_ydata(), 0.0, atol=1e-9)
    levels = [line.get_ydata()[0] for line in drawn[0].axes[0].get_lines()[1:]]
    assert levels == [-3.0]


def test_the_anchor_is_the_last_samples_own_angle(tmp_path: Path, drawn: list[plt.Figure]) -> None:
    """One and a half turns up, then a half turn back: the curve ends at the last angle, 0°."""
    angles = np.array([0.0, 90.0, 180.0, -90.0, 0.0, 90.0, 180.0, 0.0])
    H = np.exp(1j * np.radians(angles))
    omega = np.arange(1.0, 9.0)
    bode_plot(tmp_path / "a.png", omega, [Response(H, "r")], title="")
    _, phase = bode_curves(drawn[0])
    # Unwrapped: 0 … 540°, then the half turn back to 360°; shifted so the end is at 0°.
    expected = np.array([0.0, 90.0, 180.0, 270.0, 360.0, 450.0, 540.0, 360.0]) - 360.0
    np.testing.assert_allclose(phase.get_ydata(), expected, atol=1e-9)


def test_a_phase_of_many_turns_ends_at_its_last_angle(
    tmp_path: Path, drawn: list[plt.Figure]
) -> None:
    """A long delay turns the phase 200 times: the curve keeps its shape and ends in range."""
    turns = np.linspace(0.0, 200.3, 600)  # 0.33 turn a step: unwrapped without ambiguity
    H = np.exp(-2j * np.pi * turns)
    bode_plot(tmp_path / "d.png", np.arange(1.0, 601.0), [Response(H, "r")], title="")
    _, phase = bode_curves(drawn[0])
    y = phase.get_ydata()
    last = np.degrees(np.angle(H[-1]))
    assert y[-1] == pytest.approx(last, abs=1e-6) and -180.0 < y[-1] <= 180.0
    np.testing.assert_allclose(np.diff(y), np.diff(-360.0 * turns), atol=1e-6)
