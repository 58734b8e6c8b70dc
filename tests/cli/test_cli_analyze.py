"""The ``scanvib analyze`` command: outputs, and one-line errors for bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.figure import Figure

from scanvib.analysis.report import analyze
from scanvib.cli import main
from scanvib.config.params import PRESETS
from scanvib.model.linear import closed_loop_model

SMALL_GRIDS = [
    "--alpha-grid",
    "0:600:4",
    "--T-grid",
    "0.01:0.3:3:log",
    "--beta-grid",
    "5:500:3:log",
]
SCRIPT = Path(sys.executable).with_name("scanvib")


def test_json_has_the_required_keys_and_the_paper_numbers(tmp_path: Path, capsys) -> None:
    out = tmp_path / "a.json"
    assert main(["analyze", "--preset", "paper", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    for key in (
        "stable",
        "closed_loop_poles",
        "dominant_pole",
        "gs_coefficients",
        "gs_stable",
        "theorem1",
        "margins",
        "parameters",
    ):
        assert key in data
    assert data["stable"] is True and data["gs_stable"] is True
    poles = data["closed_loop_poles"]
    assert len(poles) == 6 and all(len(p) == 2 for p in poles)
    assert max(p[0] for p in poles) == pytest.approx(data["dominant_pole"]["re"])
    # A1 = (k_s/m_s)/T² and A4 = c_s/m_s + α + 2/T for Table 2 with α = 60, T = 0.1.
    assert data["gs_coefficients"]["A1"] == pytest.approx(2518.0 / 0.01)
    assert data["gs_coefficients"]["A4"] == pytest.approx(1.88 + 60.0 + 20.0)
    t1 = data["theorem1"]
    assert t1["holds"] is False and t1["minimal_beta"] is None
    assert len(t1["conditions"]) == 2 and all("value" in c for c in t1["conditions"].values())
    assert data["margins"]["phase_margin_deg"] > 0
    assert data["margins"]["gain_margin"] is None  # infinite → null in JSON
    assert "stable: True" in capsys.readouterr().out


def test_without_files_the_json_goes_to_stdout(capsys) -> None:
    assert main(["analyze", "--controller", "passive"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["margins"] is None
    got = sorted(complex(*p).imag for p in data["closed_loop_poles"])
    w = math.sqrt(2518.0 - 0.94**2)
    assert got == pytest.approx([-w, 0.0, w])


@pytest.mark.parametrize(
    "bad",
    [
        ["--T", "0"],
        ["--T", "-0.1"],
        ["--alpha", "nan"],
        ["--T-grid", "0.1:0.01:3"],
        ["--T-grid=-0.1:1:3"],
        ["--T-grid", "0:1:3"],
        ["--alpha-grid", "0:100:0"],
        ["--alpha-grid", "100:0:3"],
        ["--beta-grid", "nan:10:3"],
        ["--beta-grid", "1:2"],
        ["--beta-range", "10:1"],
        ["--beta-range", "nan:1"],
        ["--q-z", "1,2"],
        ["--q-beta", "-1"],
        ["--set", "controller.T=0"],
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(bad, tmp_path: Path, capsys) -> None:
    json_path, out = tmp_path / "j" / "a.json", tmp_path / "out"
    code = main(["analyze", *bad, "--json", str(json_path), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("scanvib: error: ")
    assert "Traceback" not in err
    assert not json_path.parent.exists() and not out.exists()


def test_unwritable_output_fails_before_computing(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code = main(["analyze", "--json", str(blocker / "a.json")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "not writable" in err


def test_console_script_writes_every_output(tmp_path: Path) -> None:
    json_path, out = tmp_path / "analysis.json", tmp_path / "out"
    cmd = [str(SCRIPT), "analyze", "--preset", "paper", "--json", str(json_path), "--out", str(out)]
    proc = subprocess.run(cmd + SMALL_GRIDS, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    names = [
        "stability_map_alpha_T.png",
        "stability_map_alpha_beta.png",
        "estimator_bode.png",
        "disturbance_bode.png",
        "loop_gain_bode.png",
    ]
    for name in names:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    report = (out / "analysis.md").read_text()
    assert "**stable**" in report and "sufficient, not necessary" in report
    data = json.loads(json_path.read_text())
    maps = data["stability_maps"]
    assert [m["x"]["name"] + "," + m["y"]["name"] for m in maps] == ["alpha,T", "alpha,beta"]
    assert len(maps[0]["max_real_part"]) == 3 and len(maps[0]["max_real_part"][0]) == 4


@dataclass(frozen=True)
class Analyzed:
    """``scanvib analyze --preset paper`` with the small grids: its JSON and saved figures."""

    data: dict[str, Any]
    figures: list[Figure]

    def figure(self, title: str) -> Figure:
        """The one figure whose top title starts with ``title``."""
        found = [f for f in self.figures if f.axes[0].get_title().startswith(title)]
        assert len(found) == 1, title
        return found[0]


@pytest.fixture(scope="module")
def analyzed(tmp_path_factory: pytest.TempPathFactory) -> Analyzed:
    """One in-process ``analyze --json --out`` run, every figure captured as it is saved."""
    tmp = tmp_path_factory.mktemp("analyze")
    saved: list[Figure] = []
    original = Figure.savefig

    def capture(fig: Figure, *args: object, **kwargs: object) -> None:
        saved.append(fig)
        original(fig, *args, **kwargs)

    argv = ["analyze", "--preset", "paper", "--json", str(tmp / "a.json"), "--out",
            str(tmp / "out"), *SMALL_GRIDS]  # fmt: skip
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", capture)
        assert main(argv) == 0
    return Analyzed(json.loads((tmp / "a.json").read_text()), saved)


def _max_real(**controller: float) -> float:
    """max Re of the eigenvalues of the paper loop's A with these controller values, 1/s."""
    A = closed_loop_model(PRESETS["paper"].with_values("controller", **controller)).A
    return float(np.max(np.linalg.eigvals(A).real))


@pytest.mark.parametrize(("y_name", "design"), [("T", (60.0, 0.1)), ("beta", (60.0, 160.0))])
def test_map_figures_show_the_pole_maxima_and_the_design(
    analyzed: Analyzed, y_name: str, design: tuple[float, float]
) -> None:
    fig = analyzed.figure(f"max Re(p) of the closed loop over (alpha, {y_name})")
    assert len(fig.axes) == 2  # the map and its colour bar
    ax = fig.axes[0]
    assert ax.get_xscale() == "linear" and ax.get_yscale() == "log"  # 0:600:4, ...:log
    entry = next(m for m in analyzed.data["stability_maps"] if m["y"]["name"] == y_name)
    alphas = np.linspace(0.0, 600.0, 4)
    ys = np.geomspace(0.01, 0.3, 3) if y_name == "T" else np.geomspace(5.0, 500.0, 3)
    # Every cell: the largest real part of the closed-loop poles at that (α, y), computed here.
    expected = np.array([[_max_real(alpha=a, **{y_name: y}) for a in alphas] for y in ys])
    shown = np.asarray(ax.collections[0].get_array()).reshape(3, 4)
    np.testing.assert_allclose(shown, expected, rtol=1e-12)
    np.testing.assert_array_equal(shown, np.array(entry["max_real_part"]))
    star = next(line for line in ax.get_lines() if line.get_label().startswith("design"))
    assert (star.get_xdata()[0], star.get_ydata()[0]) == design


def test_estimator_bode_is_eq_11_and_the_ideal_differentiator(analyzed: Analyzed) -> None:
    """Eq. (11) from x̃_s: W/X̃_s = jω (jωT/(jωT + 1))², T = 0.1 s, against jω."""
    fig = analyzed.figure("Velocity estimate (Eq. 11)")
    mag, phase = fig.axes
    est, ideal = mag.get_lines()[:2]
    w = est.get_xdata()
    assert 0.1 <= w[0] < 0.11 and 9e3 < w[-1] <= 1e4 and w.size > 1000
    s, T = 1j * w, 0.1
    eq_11 = s * (s * T / (s * T + 1)) ** 2
    np.testing.assert_allclose(est.get_ydata(), 20 * np.log10(np.abs(eq_11)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(ideal.get_ydata(), 20 * np.log10(w), rtol=0, atol=1e-9)
    # phase: 90° for jω, and 90° + 2·(90° − atan ωT) for the estimate (anchored in (−180°, 180°])
    est_p, ideal_p = phase.get_lines()[:2]
    est_phase = 270.0 - 2 * np.degrees(np.arctan(w * T))
    np.testing.assert_allclose(est_p.get_ydata(), est_phase, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ideal_p.get_ydata(), 90.0, rtol=0, atol=1e-9)
    marks = sorted(line.get_xdata()[0] for line in mag.get_lines()[2:])
    assert marks == pytest.approx(sorted([1 / T, math.sqrt(2518.0)]), rel=1e-15)


def test_disturbance_bode_shows_the_passive_mode_and_its_removal(analyzed: Analyzed) -> None:
    """Open loop, u held: x̃̈_s/δ = s²/(s² + (c_s/m_s) s + k_s/m_s) (Table 2)."""
    mag, _ = analyzed.figure("Disturbance on the detection unit").axes
    passive, closed = mag.get_lines()
    assert passive.get_label().startswith("open loop") and closed.get_label() == "closed loop"
    w = passive.get_xdata()
    s = 1j * w
    exact = 20 * np.log10(np.abs(s**2 / (s**2 + 1.88 * s + 2518.0)))
    np.testing.assert_allclose(passive.get_ydata(), exact, rtol=0, atol=1e-8)
    peak = np.argmax(passive.get_ydata())
    assert w[peak] == pytest.approx(math.sqrt(2518.0), rel=2e-3)  # the head mode
    # the passive peak √(k_s/m_s)/(c_s/m_s) ≈ 26.7 (28.5 dB); the loop takes it below 0 dB
    assert passive.get_ydata()[peak] > 20.0 > 0.0 > closed.get_ydata()[peak]


def test_loop_gain_bode_crosses_0_db_where_the_json_says(analyzed: Analyzed) -> None:
    margins = analyzed.data["margins"]
    mag, phase = analyzed.figure("Loop gain broken at the motor input u").axes
    curve = mag.get_lines()[0]
    w, db = curve.get_xdata(), curve.get_ydata()
    k = np.flatnonzero(np.diff(np.sign(db)) != 0)
    assert k.size == 1  # one gain crossover
    i = int(k[0])  # interpolate the crossing linearly in log ω
    lw = np.log(w[i]) - db[i] * (np.log(w[i + 1]) - np.log(w[i])) / (db[i + 1] - db[i])
    assert math.exp(lw) == pytest.approx(margins["gain_crossover_rad_s"], rel=1e-4)
    phi = np.interp(lw, np.log(w), phase.get_lines()[0].get_ydata())
    assert phi + 180.0 == pytest.approx(margins["phase_margin_deg"], abs=1e-2)
    # marked: the crossover (no phase crossover: GM infinite), the 0 dB and −180° levels
    verticals = [
        ln.get_xdata()[0] for ln in mag.get_lines()[1:] if ln.get_xdata()[0] == ln.get_xdata()[1]
    ]
    assert verticals == [margins["gain_crossover_rad_s"]]
    assert margins["phase_crossover_rad_s"] is None


def test_pole_plot_points_are_the_poles_analyze_reports(analyzed: Analyzed) -> None:
    import matplotlib.pyplot as plt

    ax = analyze(PRESETS["paper"]).plot()
    try:
        closed = ax.get_lines()[0]
        shown = np.asarray(closed.get_xdata()) + 1j * np.asarray(closed.get_ydata())
    finally:
        plt.close(ax.figure)
    reported = np.array([complex(*p) for p in analyzed.data["closed_loop_poles"]])
    np.testing.assert_array_equal(np.sort_complex(shown), np.sort_complex(reported))
    eig = np.linalg.eigvals(closed_loop_model(PRESETS["paper"]).A)
    np.testing.assert_allclose(np.sort_complex(shown), np.sort_complex(eig), rtol=1e-12)
    assert analyzed.data["dominant_pole"]["re"] == pytest.approx(np.max(eig.real), rel=1e-12)


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--T", "1e-200"], "controller.T = 1e-200"),
        (["--T", "1e200"], "controller.T = 1e+200"),
        (["--set", "plant.ks_ms=1e300"], "plant.ks_ms = 1e+300"),
    ],
)
def test_values_beyond_floating_point_are_one_line(
    capsys: pytest.CaptureFixture[str], args: list[str], field: str
) -> None:
    """They used to overflow inside the analysis (an internal error); now the field is named."""
    code = main(["analyze", *args])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(f"scanvib: error: {field} is out of range") and "[1e-09, 1e+09]" in err
