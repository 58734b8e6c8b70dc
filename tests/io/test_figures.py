"""The figures (scanvib.io.figures): what each one draws, checked on the figure itself.

Each plot function is run for real; :func:`drawn` catches the figure that
:func:`scanvib.io.figures.save` closes, so the test reads its axes, curves,
labels, scales and legends, and the PNG file it wrote.
"""

from __future__ import annotations

import struct
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import TwoSlopeNorm, to_rgba
from matplotlib.contour import ContourSet
from matplotlib.layout_engine import ConstrainedLayoutEngine

from scanvib.io import figures
from scanvib.io.figures import (
    Histogram,
    Panel,
    Response,
    Series,
    bode_plot,
    heat_map,
    histogram_plot,
    line_plot,
    panel_plot,
    stacked_plot,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    """Width and height in pixels of a PNG file (its IHDR chunk)."""
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def legend_texts(ax: plt.Axes) -> list[str]:
    legend = ax.get_legend()
    assert legend is not None, "the axes has no legend"
    return [t.get_text() for t in legend.get_texts()]


def light_grid(ax: plt.Axes, axis: str = "x") -> bool:
    """Whether ``ax`` shows a grid lighter than its curves (drawn, not opaque)."""
    lines = ax.get_xgridlines() if axis == "x" else ax.get_ygridlines()
    return bool(lines) and all(
        g.get_visible() and g.get_alpha() is not None and g.get_alpha() < 1 for g in lines
    )


def only_figure(drawn: list[plt.Figure]) -> plt.Figure:
    assert len(drawn) == 1
    fig = drawn[0]
    assert isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)  # labels not clipped
    return fig


def test_save_writes_a_png_atomically_and_closes_the_figure(tmp_path: Path) -> None:
    fig, ax = plt.subplots(figsize=(2.0, 1.0))
    ax.plot([0, 1], [0, 1])
    path = figures.save(fig, tmp_path / "f.png")
    assert path == tmp_path / "f.png"
    width, height = png_size(path)
    assert width / height == pytest.approx(2.0, rel=0.02)  # the figure's own aspect
    assert width >= 200  # at least 100 dpi
    assert not plt.fignum_exists(fig.number)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]  # no temporary file left


def test_save_closes_the_figure_when_the_write_is_refused(tmp_path: Path) -> None:
    (tmp_path / "f.png").mkdir()
    fig = plt.figure()
    with pytest.raises(ValueError, match="is a folder"):
        figures.save(fig, tmp_path / "f.png")
    assert not plt.fignum_exists(fig.number)


@pytest.mark.parametrize("logy", [False, True])
def test_line_plot_draws_each_series_with_its_label_and_style(
    tmp_path: Path, drawn: list[plt.Figure], logy: bool
) -> None:
    x = np.linspace(0.0, 1.0, 11)
    series = [Series(x, 1.0 + x**2, "square"), Series(x, 2.0 + x, "line", style="--")]
    path = line_plot(tmp_path / "l.png", series, xlabel="t  [s]", ylabel="y", title="T",
                     logy=logy)  # fmt: skip
    assert path == tmp_path / "l.png" and png_size(path)[0] > 0
    fig = only_figure(drawn)
    (ax,) = fig.axes
    lines = ax.get_lines()
    assert [line.get_label() for line in lines] == ["square", "line"]
    for line, s in zip(lines, series, strict=True):
        np.testing.assert_array_equal(line.get_xdata(), s.x)
        np.testing.assert_array_equal(line.get_ydata(), s.y)
    assert [line.get_linestyle() for line in lines] == ["-", "--"]
    assert ax.get_yscale() == ("log" if logy else "linear")
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_title()) == ("t  [s]", "y", "T")
    assert legend_texts(ax) == ["square", "line"]
    assert light_grid(ax)


def star_of(ax: plt.Axes) -> plt.Line2D | None:
    stars = [line for line in ax.get_lines() if line.get_marker() == "*"]
    assert len(stars) <= 1
    return stars[0] if stars else None


@pytest.mark.parametrize(("xlog", "ylog"), [(False, False), (True, True), (True, False)])
def test_heat_map_centres_the_colours_at_zero_and_marks_the_boundary(
    tmp_path: Path, drawn: list[plt.Figure], xlog: bool, ylog: bool
) -> None:
    x = np.array([1.0, 2.0, 3.0, 4.0])
    y = np.array([10.0, 20.0, 30.0])
    z = np.subtract.outer(y / 10.0, x) + 0.5  # changes sign inside: both regions
    z[0, 0] = np.nan  # a failed point is left out of the scale
    heat_map(tmp_path / "h.png", x, y, z, xlabel="beta", ylabel="xi", title="margin",
             zlabel="max Re p", mark=(2.0, 20.0), mark_label="paper", xlog=xlog,
             ylog=ylog)  # fmt: skip
    fig = only_figure(drawn)
    ax, bar = fig.axes
    mesh = ax.collections[0]
    np.testing.assert_array_equal(np.ma.filled(mesh.get_array(), -99.0).ravel()[1:],
                                  z.ravel()[1:])  # fmt: skip
    norm = mesh.norm
    assert isinstance(norm, TwoSlopeNorm)
    finite = z[np.isfinite(z)]
    assert (norm.vmin, norm.vcenter, norm.vmax) == (finite.min(), 0.0, finite.max())
    assert bar.get_ylabel() == "max Re p"  # the colour bar's label
    sets = [c for c in ax.collections if isinstance(c, ContourSet)]
    filled = [c for c in sets if c.filled]
    lines = [c for c in sets if not c.filled]
    assert len(filled) == 1 and list(filled[0].hatches) == ["//"], "z >= 0 is not hatched"
    assert filled[0].levels.tolist() == [0.0, finite.max()]
    assert len(lines) == 1 and lines[0].levels.tolist() == [0.0], "no contour z = 0"
    assert lines[0].get_edgecolor()[0].tolist() == list(to_rgba("k"))
    star = star_of(ax)
    assert star is not None
    assert (list(star.get_xdata()), list(star.get_ydata())) == ([2.0], [20.0])
    assert star.get_linestyle() == "None"
    assert legend_texts(ax) == ["paper", "stability boundary (max Re p = 0)", "unstable"]
    assert ax.get_xscale() == ("log" if xlog else "linear")
    assert ax.get_yscale() == ("log" if ylog else "linear")
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_title()) == ("beta", "xi", "margin")


def test_heat_map_of_one_sign_or_no_finite_value(tmp_path: Path, drawn: list[plt.Figure]) -> None:
    x, y = np.array([1.0, 2.0]), np.array([1.0, 2.0])
    heat_map(
        tmp_path / "a.png", x, y, -np.ones((2, 2)), xlabel="", ylabel="", title="", zlabel="z"
    )  # fmt: skip  all stable
    heat_map(
        tmp_path / "b.png", x, y, np.ones((2, 2)), xlabel="", ylabel="", title="", zlabel="z"
    )  # fmt: skip  all unstable
    heat_map(tmp_path / "c.png", x, y, np.full((2, 2), np.nan), xlabel="", ylabel="",
             title="", zlabel="z")  # fmt: skip
    heat_map(
        tmp_path / "d.png", x[:1], y, np.ones((2, 1)), xlabel="", ylabel="", title="", zlabel="z"
    )  # fmt: skip  one column
    stable, unstable, empty, column = drawn
    # The scale always holds both signs (at least ±1e-9), so a grid of more than one point
    # in each direction gets the hatched region and the boundary; a single column gets neither.
    for fig, n_sets in ((stable, 2), (unstable, 2), (empty, 2), (column, 0)):
        ax = fig.axes[0]
        assert len(ax.collections) == 1 + n_sets
        assert star_of(ax) is None  # no mark asked for
        assert legend_texts(ax) == ["stability boundary (max Re p = 0)", "unstable"]
    norms = [fig.axes[0].collections[0].norm for fig in drawn]
    assert (norms[0].vmin, norms[0].vmax) == (-1.0, 1e-9)
    assert (norms[1].vmin, norms[1].vmax) == (-1e-9, 1.0)
    assert (norms[2].vmin, norms[2].vmax) == (-1.0, 1.0)  # no finite value: a unit scale


def third_order(omega: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + 1j * omega) ** 3


def test_bode_plot_shows_magnitude_in_db_and_the_phase_anchored_at_the_top(
    tmp_path: Path, drawn: list[plt.Figure]
) -> None:
    omega = np.logspace(-2, 3, 400)
    responses = [Response(third_order(omega), "loop"), Response(0.5 * np.ones(400), "k", ":")]
    bode_plot(tmp_path / "b.png", omega, responses, title="L(jω)",
              markers=[(10.0, "ω_c"), (np.nan, "none"), (100.0, "ω_s")],
              hlines_db=[0.0], hlines_deg=[-180.0, 90.0])  # fmt: skip
    fig = only_figure(drawn)
    ax_m, ax_p = fig.axes
    assert ax_m.get_shared_x_axes().joined(ax_m, ax_p)
    assert ax_m.get_xscale() == ax_p.get_xscale() == "log"
    curves_m = [line for line in ax_m.get_lines() if line.get_label() in ("loop", "k")]
    curves_p = [line for line in ax_p.get_lines() if line.get_label() in ("loop", "k")]
    assert [c.get_label() for c in curves_m] == [c.get_label() for c in curves_p] == ["loop", "k"]
    # |1/(1+jω)³| = (1 + ω²)^(−3/2): in dB, −30·log10(1 + ω²).
    np.testing.assert_allclose(curves_m[0].get_ydata(), -30.0 * np.log10(1.0 + omega**2))
    np.testing.assert_allclose(curves_m[1].get_ydata(), 20.0 * np.log10(0.5))
    # The phase −3·atan(ω) falls below −180°: anchored so that the top end is in (−180°, 180°]
    # (−270° there is +90°), the curve is −3·atan(ω) + 360°.
    np.testing.assert_allclose(curves_p[0].get_ydata(), np.degrees(-3.0 * np.arctan(omega)) + 360)
    np.testing.assert_allclose(curves_p[1].get_ydata(), 0.0, atol=1e-12)
    assert curves_m[1].get_linestyle() == curves_p[1].get_linestyle() == ":"
    np.testing.assert_array_equal(curves_m[0].get_xdata(), omega)

    def vertical(ax: plt.Axes) -> list[float]:
        return sorted(
            float(line.get_xdata()[0]) for line in ax.get_lines()
            if line.get_label() not in ("loop", "k") and np.ptp(line.get_xdata()) == 0
        )  # fmt: skip

    def horizontal(ax: plt.Axes) -> list[float]:
        return sorted(
            float(line.get_ydata()[0]) for line in ax.get_lines()
            if line.get_label() not in ("loop", "k") and np.ptp(line.get_ydata()) == 0
            and np.ptp(line.get_xdata()) != 0
        )  # fmt: skip

    assert vertical(ax_m) == vertical(ax_p) == [10.0, 100.0]  # the NaN marker is left out
    assert horizontal(ax_m) == [0.0]
    assert horizontal(ax_p) == [-180.0, 90.0]
    notes = [(t.get_text(), t.xy[0]) for t in ax_m.texts]
    assert notes == [("ω_c", 10.0), ("ω_s", 100.0)]
    assert not ax_p.texts
    assert ax_m.get_title() == "L(jω)"
    assert (ax_m.get_ylabel(), ax_p.get_ylabel(), ax_p.get_xlabel()) == (
        "magnitude  [dB]", "phase  [deg]", "ω  [rad/s]")  # fmt: skip
    assert legend_texts(ax_m) == ["loop", "k"]
    assert light_grid(ax_m) and light_grid(ax_p)


def test_bode_plot_of_a_zero_gain_stays_finite(tmp_path: Path, drawn: list[plt.Figure]) -> None:
    omega = np.array([1.0, 10.0])
    bode_plot(tmp_path / "z.png", omega, [Response(np.array([0.0, 1.0]), "z")], title="")
    mag = drawn[0].axes[0].get_lines()[0].get_ydata()
    assert np.all(np.isfinite(mag)) and mag[1] == 0.0 and mag[0] < -1000.0


def test_histograms_leave_out_non_finite_samples(tmp_path: Path, drawn: list[plt.Figure]) -> None:
    rng = np.random.default_rng(5)
    values = rng.normal(size=200)
    values[:7] = [np.nan, np.inf, -np.inf, np.nan, np.nan, np.inf, np.nan]
    panels = [
        Histogram(values, "overshoot  [%]", marks=[(0.5, "paper"), (np.nan, "gone"), (-0.5, "b"),
                                                   (1.0, "c"), (2.0, "fourth")]),
        Histogram(np.full(5, np.nan), "settling  [s]", marks=[(np.nan, "none")]),
    ]  # fmt: skip
    histogram_plot(tmp_path / "r.png", panels, title="robustness", bins=12)
    fig = only_figure(drawn)
    full, empty = fig.axes
    bars = full.patches
    assert len(bars) == 12
    assert sum(b.get_height() for b in bars) == 193  # the 193 finite samples
    lo = min(b.get_x() for b in bars)
    hi = max(b.get_x() + b.get_width() for b in bars)
    finite = values[np.isfinite(values)]
    assert (lo, hi) == pytest.approx((finite.min(), finite.max()))
    marks = [(float(line.get_xdata()[0]), line.get_label(), line.get_linestyle(),
              to_rgba(line.get_color())) for line in full.get_lines()]  # fmt: skip
    # Three styles at most: a fourth mark is not drawn; a NaN one is skipped (and uses a style).
    assert marks == [(0.5, "paper", "--", to_rgba("k")), (-0.5, "b", "-.", to_rgba("g"))]
    assert legend_texts(full) == ["paper", "b"]
    assert not empty.patches and not empty.get_lines()
    assert [t.get_text() for t in empty.texts] == ["no finite values"]
    assert empty.get_legend() is None  # no legend without entries
    assert (full.get_xlabel(), empty.get_xlabel()) == ("overshoot  [%]", "settling  [s]")
    assert full.get_ylabel() == empty.get_ylabel() == "runs"
    assert fig.get_suptitle() == "robustness"
    left, right = full.get_position(), empty.get_position()
    assert left.x1 <= right.x0 and left.y0 == pytest.approx(right.y0)  # side by side
    assert light_grid(full) and light_grid(empty)


def test_histograms_are_as_wide_as_their_panels(tmp_path: Path, drawn: list[plt.Figure]) -> None:
    one = [Histogram(np.arange(10.0), "a")]
    histogram_plot(tmp_path / "1.png", one, title="one")
    histogram_plot(tmp_path / "3.png", one * 3, title="three")
    (w1, h1), (w3, h3) = (fig.get_size_inches() for fig in drawn)
    assert w3 == pytest.approx(3 * w1) and h3 == h1
    assert len(drawn[0].axes[0].patches) == 30  # the default number of bins
    assert drawn[0].axes[0].get_legend() is None  # no marks: no legend


def test_stacked_plot_shares_the_x_axis(tmp_path: Path, drawn: list[plt.Figure]) -> None:
    t = np.linspace(0.0, 2.0, 21)
    panels = [
        ([Series(t, t, "a"), Series(t, -t, "b", ":")], "gap  [µm]"),
        ([Series(t, t**2, "c")], "u"),
        ([Series(t, np.sin(t), "d")], "force"),
    ]
    stacked_plot(tmp_path / "s.png", panels, xlabel="t  [s]", title="flat")
    stacked_plot(tmp_path / "one.png", panels[:1], xlabel="x", title="one")
    fig, single = drawn
    assert isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)
    axes = fig.axes
    assert len(axes) == 3
    assert all(axes[0].get_shared_x_axes().joined(axes[0], ax) for ax in axes[1:])
    assert [ax.get_ylabel() for ax in axes] == ["gap  [µm]", "u", "force"]
    assert [[line.get_label() for line in ax.get_lines()] for ax in axes] == [["a", "b"], ["c"],
                                                                              ["d"]]  # fmt: skip
    np.testing.assert_array_equal(axes[1].get_lines()[0].get_ydata(), t**2)
    np.testing.assert_array_equal(axes[0].get_lines()[1].get_xdata(), t)
    assert axes[0].get_lines()[1].get_linestyle() == ":"
    assert legend_texts(axes[0]) == ["a", "b"]
    assert axes[1].get_legend() is None and axes[2].get_legend() is None
    assert [ax.get_xlabel() for ax in axes] == ["", "", "t  [s]"]
    assert [ax.get_title() for ax in axes] == ["flat", "", ""]
    assert all(light_grid(ax, "y") for ax in axes)
    tops = [ax.get_position().y0 for ax in axes]
    assert tops == sorted(tops, reverse=True)  # stacked from the top down
    (w3, h3), (w1, h1) = fig.get_size_inches(), single.get_size_inches()
    assert w3 == w1 and h3 > h1  # taller, not wider, with more panels
    assert (single.axes[0].get_xlabel(), single.axes[0].get_title()) == ("x", "one")


def test_panel_plot_draws_each_panel_with_its_marks_and_scales(
    tmp_path: Path, drawn: list[plt.Figure]
) -> None:
    f = np.logspace(0, 2, 30)
    panels = [
        Panel([Series(f, f**-1, "fit"), Series(f, 2 / f, "data", ".")], "gain", logy=True,
              logx=True, vlines=[(10.0, "f_n"), (np.nan, "skipped"), (30.0, "f_s"), (50.0, "x"),
                                 (60.0, "fourth")]),
        Panel([Series(f, f, "drive")], "acc"),
    ]  # fmt: skip
    panel_plot(tmp_path / "p.png", panels, xlabel="f  [Hz]", title="identify", sharex=True)
    panel_plot(tmp_path / "one.png", panels[1:], xlabel="x", title="one")
    fig, single = drawn
    assert isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)
    top, bottom = fig.axes
    assert top.get_shared_x_axes().joined(top, bottom)
    assert not single.axes[0].get_shared_x_axes().joined(single.axes[0], top)
    assert (top.get_xscale(), top.get_yscale()) == ("log", "log")
    assert bottom.get_yscale() == "linear"  # (its x axis is the top one's: shared)
    assert (single.axes[0].get_xscale(), single.axes[0].get_yscale()) == ("linear", "linear")
    curves = [(line.get_label(), line.get_linestyle(), line.get_marker()) for line in
              top.get_lines()[:2]]  # fmt: skip
    assert curves == [("fit", "-", "None"), ("data", "None", ".")]
    np.testing.assert_array_equal(top.get_lines()[1].get_ydata(), 2 / f)
    marks = [(float(line.get_xdata()[0]), line.get_label(), line.get_linestyle(),
              to_rgba(line.get_color())) for line in top.get_lines()[2:]]  # fmt: skip
    assert marks == [(10.0, "f_n", "--", to_rgba("tab:red")), (30.0, "f_s", "-.",
                                                               to_rgba("tab:green"))]  # fmt: skip
    assert legend_texts(top) == ["fit", "data", "f_n", "f_s"]
    assert legend_texts(bottom) == ["drive"]
    assert [ax.get_ylabel() for ax in fig.axes] == ["gain", "acc"]
    assert [ax.get_xlabel() for ax in fig.axes] == ["", "f  [Hz]"]
    assert [ax.get_title() for ax in fig.axes] == ["identify", ""]
    assert all(light_grid(ax, "y") for ax in fig.axes)
    assert top.get_position().y0 > bottom.get_position().y0
    assert fig.get_size_inches()[1] > single.get_size_inches()[1]
    assert fig.get_size_inches()[0] == single.get_size_inches()[0]
    assert (single.axes[0].get_xlabel(), single.axes[0].get_title()) == ("x", "one")


def test_every_plot_writes_its_png(tmp_path: Path, drawn: list[plt.Figure]) -> None:
    x = np.arange(3.0)
    made = [
        line_plot(tmp_path / "a.png", [Series(x, x, "s")], xlabel="", ylabel="", title=""),
        histogram_plot(tmp_path / "b.png", [Histogram(x, "")], title=""),
        stacked_plot(tmp_path / "c.png", [([Series(x, x, "s")], "")], xlabel="", title=""),
        panel_plot(tmp_path / "d.png", [Panel([Series(x, x, "s")], "")], xlabel="", title=""),
        bode_plot(tmp_path / "e.png", x + 1, [Response(x + 1j, "r")], title=""),
        heat_map(
            tmp_path / "f.png", x, x, np.outer(x, x) - 1, xlabel="", ylabel="", title="", zlabel=""
        ),
    ]
    assert made == [tmp_path / f"{c}.png" for c in "abcdef"]
    for path, fig in zip(made, drawn, strict=True):
        width, height = png_size(path)
        w_in, h_in = fig.get_size_inches()
        assert width / height == pytest.approx(w_in / h_in, rel=0.02)
        assert width >= 100 * w_in  # a readable resolution: at least 100 dpi


def test_the_defaults_are_linear_axes_and_unshared_panels(
    tmp_path: Path, drawn: list[plt.Figure]
) -> None:
    x = np.arange(1.0, 4.0)
    line_plot(tmp_path / "a.png", [Series(x, x, "s")], xlabel="", ylabel="", title="")
    panel_plot(tmp_path / "b.png", [Panel([Series(x, x, "s")], "a"), Panel([Series(x, x, "t")],
                                                                          "b")],
               xlabel="", title="")  # fmt: skip
    line, panels = drawn
    assert line.axes[0].get_yscale() == "linear"
    top, bottom = panels.axes
    assert not top.get_shared_x_axes().joined(top, bottom)


def test_a_panel_without_finite_values_says_so_in_its_centre(
    tmp_path: Path, drawn: list[plt.Figure]
) -> None:
    marks = [(5.0, "paper"), (6.0, "b")]  # the marks move the data limits
    panel = Histogram(np.array([np.nan]), "x", marks=marks)
    histogram_plot(tmp_path / "e.png", [panel], title="")
    ax = only_figure(drawn).axes[0]
    (text,) = ax.texts
    assert text.get_text() == "no finite values"
    drawn[0].canvas.draw()
    where = ax.transAxes.inverted().transform(text.get_transform().transform(text.get_position()))
    np.testing.assert_allclose(where, (0.5, 0.5), atol=1e-9)  # the panel's centre
    assert (text.get_ha(), text.get_va()) == ("center", "center")
    assert legend_texts(ax) == ["paper", "b"]
    styles = [(line.get_linestyle(), to_rgba(line.get_color())) for line in ax.get_lines()]
    assert styles == [("--", to_rgba("k")), (":", to_rgba("r"))]
