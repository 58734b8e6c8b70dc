"""The comparison harness (`scanvib compare`): fairness, perturbation, table, CLI.

Expected values are derived here from Table 2 and the definitions in the
module docstring of scanvib.studies.compare, not read back from the harness.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from scipy.optimize import brentq

from cli_run import run
from scanvib.cli import main
from scanvib.config.params import PRESETS, Config
from scanvib.discrete.baselines import pi_design
from scanvib.discrete.sampled import design_discrete
from scanvib.sim.hybrid import run_design
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.results import SimulationResult
from scanvib.sim.simulate import simulate
from scanvib.studies.compare import (
    METHODS,
    Comparison,
    Scenario,
    build_cell,
    method_config,
    run_cell,
    run_compare,
    scenarios,
)
from scanvib.studies.compare_report import FINISH_SLACK, PLOT_POINTS, recommended
from scanvib.suite import build_scenario, read_scenario, shipped_folder, suite_base

#: The scenarios of the short CLI run (the raster job is run short in its own tests).
SCENARIOS = ("flat", "rough", "mode_-20", "coulomb")
#: Short runs for the CLI: 1.2 s scans.
SHORT = ("--duration", "1.2", "--set", "simulation.window_start=0.4",
         *(x for s in SCENARIOS for x in ("--scenario", s)))  # fmt: skip


def short_base() -> Config:
    """The suite's base rig (mems, 1 kHz, |u| ≤ 0.3) with 1.2 s runs."""
    return suite_base().with_values("simulation", duration=1.2, window_start=0.4)


def paper_short() -> Config:
    """The paper's plant and ideal sensors, 1.2 s runs."""
    return PRESETS["paper"].with_values("simulation", duration=1.2, window_start=0.4)


def short_raster(base: Config) -> Scenario:
    """The shipped raster scenario cut to one line of 10 mm."""
    spec = read_scenario(shipped_folder() / "raster.toml")
    scan = {"pattern": "raster", "lines": 1, "line_length": 0.01}
    return build_scenario(dataclasses.replace(spec, overrides={"scan": scan}), base)


def hand_rig() -> Config:
    """The comparison's base rig as the module docstring of scanvib.studies.compare states
    it, built by hand: the mems preset at 1 kHz with the causal hold (no computation delay)
    and |u| <= 0.3; here with the 1.2 s runs of SHORT."""
    rig = PRESETS["mems"].with_values("controller", sample_rate=1000.0, delay=False)
    rig = rig.with_values("actuator", u_max=0.3)
    return rig.with_values("simulation", duration=1.2, window_start=0.4)


def hand_cell(scenario: str, method: str) -> Config:
    """The configuration of a (scenario, method) cell of the short CLI run, built by hand:
    the shipped scenario file's sections on :func:`hand_rig`, then the method's controller
    (``paper``: Eq. (17), no feed-forward; ``passive``: velocity-matched input, α = 0 as
    for every baseline)."""
    config = hand_rig()
    raw = tomllib.loads((shipped_folder() / f"{scenario}.toml").read_text())
    assert {"mode_error", "nominal"}.isdisjoint(raw.pop("scenario"))  # the plant is the model
    for section, values in raw.items():
        config = config.with_values(section, **values)
    if method == "paper":
        return config.with_values("controller", kind="paper", feedforward=False)
    assert method == "passive"
    return config.with_values("controller", kind="passive", passive_input=None, alpha=0.0)


#: Cells recomputed through the public simulator, outside the comparison's code.
HAND_CELLS = (("rough", "paper"), ("flat", "passive"))


@dataclasses.dataclass(frozen=True)
class CompareRun:
    """What one short ``scanvib compare`` run left: its folder and the figures it saved."""

    out: Path
    figures: dict[str, Figure]  #: by scenario name (the start of the top panel's title)


@pytest.fixture(scope="module")
def compare_run(tmp_path_factory: pytest.TempPathFactory) -> CompareRun:
    """One short ``scanvib compare`` run, with every figure it saved captured."""
    out = tmp_path_factory.mktemp("compare") / "out"
    saved: list[Figure] = []
    original = Figure.savefig

    def capture(fig: Figure, *args: object, **kwargs: object) -> None:
        saved.append(fig)
        original(fig, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", capture)
        assert main(["compare", *SHORT, "--out", str(out)]) == 0
    figures = {f.axes[0].get_title().split(":")[0]: f for f in saved}
    assert len(figures) == len(saved)
    return CompareRun(out, figures)


@pytest.fixture(scope="module")
def written(compare_run: CompareRun) -> Path:
    """The output folder of one short ``scanvib compare`` run."""
    return compare_run.out


@pytest.fixture(scope="module")
def hand_results() -> dict[tuple[str, str], SimulationResult]:
    """:data:`HAND_CELLS` run by :func:`scanvib.sim.simulate.simulate`."""
    return {cell: simulate(hand_cell(*cell)) for cell in HAND_CELLS}


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def test_every_method_in_a_scenario_shares_seed_limits_and_rate() -> None:
    base = short_base().with_values("controller", sample_rate=500.0)
    base = base.with_values("actuator", u_max=0.7, rate_max=50.0)
    base = base.with_values("sensors", seed=7).with_values("surface", seed=3)
    for scenario in [*scenarios(base), short_raster(base)]:
        cells = [build_cell(scenario, m) for m in METHODS]
        for section in ("plant", "sensors", "surface", "actuator", "faults"):
            values = {json.dumps(getattr(c.config, section).to_dict()) for c in cells}
            assert len(values) == 1, (scenario.name, section)
        config = cells[0].config
        assert config.sensors.seed == 7 and config.surface.seed == 3
        for c in cells:
            assert c.design.u_max == config.actuator.u_max
            assert c.design.rate_max == 50.0
            assert c.design.period == pytest.approx(1 / 500.0, rel=0, abs=0)
    # No shipped scenario changes the rig's input limit or sensors: they are the base's.
    for scenario in scenarios(base):
        assert scenario.config.actuator.u_max == 0.7
        s = scenario.config.sensors
        assert s.enabled and s.head_acc_noise == PRESETS["mems"].sensors.head_acc_noise


@pytest.mark.parametrize(("name", "factor"), [("mode_-20", 0.8), ("mode_+20", 1.2)])
def test_mode_error_perturbs_the_plant_and_keeps_the_nominal_designs(
    name: str, factor: float
) -> None:
    by_name = {s.name: s for s in scenarios(short_base())}
    ks = PRESETS["paper"].plant.ks_ms
    f_n, zeta = math.sqrt(ks) / (2 * math.pi), 1.88 / (2 * math.sqrt(ks))  # Table 2
    for method in METHODS:
        cell, nominal = build_cell(by_name[name], method), build_cell(by_name["flat"], method)
        assert cell.config.plant.ks_ms == pytest.approx(ks * factor**2, rel=1e-15)
        assert cell.design_config.plant.ks_ms == ks
        for key in ("Ad", "Bd", "Cu", "Du", "Fu"):
            assert np.array_equal(getattr(cell.design, key), getattr(nominal.design, key))
        assert np.array_equal(cell.command, nominal.command)
        if method == "pi_zvd":  # ZVD lasts one damped period of the nominal mode
            assert cell.shaper.duration == pytest.approx(1 / (f_n * math.sqrt(1 - zeta**2)))
    # The check has teeth: a notch designed on the perturbed plant would differ.
    cell = build_cell(by_name[name], "pi_notch")
    assert not np.allclose(pi_design(cell.config, notch=True).Ad, cell.design.Ad)
    # ... and the plant that is simulated is the perturbed one.
    assert run_cell(cell).result.config.plant.ks_ms == pytest.approx(ks * factor**2)


def test_cli_writes_every_file(written: Path) -> None:
    out = written
    expected = {f"overlay_{s}.png" for s in SCENARIOS}
    expected |= {"comparison.csv", "params.json", "report.md"}
    assert {p.name for p in out.iterdir()} == expected
    for name in expected:
        assert (out / name).stat().st_size > 0
    info = json.loads((out / "params.json").read_text())
    assert info["scanvib_version"] and len(info["cells"]) == len(SCENARIOS) * len(METHODS)
    assert info["cells"]["mode_-20/pi"]["config"]["plant"]["ks_ms"] == pytest.approx(2518.0 * 0.64)
    report = (out / "report.md").read_text()
    assert "## Recommendation" in report
    for s in SCENARIOS:
        assert f"- **{s}**" in report and f"![{s}:" in report


def test_table_has_one_row_per_cell_and_matches_independent_runs(
    written: Path, hand_results: dict[tuple[str, str], SimulationResult]
) -> None:
    out = written
    rows = list(csv.DictReader((out / "comparison.csv").open()))
    pairs = [(r["scenario"], r["method"]) for r in rows]
    assert pairs == [(s, m) for s in SCENARIOS for m in METHODS]
    report = (out / "report.md").read_text().splitlines()
    for s, m in pairs:
        assert sum(line.startswith(f"| {s} | {m} |") for line in report) == 1
    for r in rows:
        assert r["status"] == "ok"
        for key in ("vib_rms", "vib_peak", "speed_error_max", "u_max", "vib_rms_end"):
            assert math.isfinite(float(r[key])), (r["scenario"], r["method"], key)
    # Cells recomputed from the configuration up, through the public simulator (not the
    # comparison's cells, designs or batch), with the same seeds: every metric is the same.
    finished = {}
    for (scenario, method), result in hand_results.items():
        row = next(r for r in rows if (r["scenario"], r["method"]) == (scenario, method))
        expected = compute_metrics(result)
        for key, value in expected.items():
            assert (float(row[key]) if row[key] else None) == value, (scenario, method, key)
        # ... and the main ones from their definitions (scanvib.sim.metrics, compare).
        t, end = result.t, result.t[-1]
        window, last = t >= 0.4, t >= 0.4 + 0.75 * (end - 0.4)
        acc = result["rel_acc"]
        # finished at the first output sample at which x_t reaches D = V_d·T/2 (if it does)
        reached = result["drive_pos"] >= result.config.reference.speed * end / 2
        by_hand = {
            "vib_rms": _rms(acc[window]),
            "vib_peak": float(np.max(np.abs(acc[window]))),
            "vib_rms_end": _rms(acc[last]),
            "u_max": float(np.max(np.abs(result["u"]))),
            "speed_error_max": float(np.max(np.abs(result["drive_vel"] - result["ref_vel"]))),
        }
        assert (row["finish_time"] == "") == (not reached.any())  # passive lags: not in 1.2 s
        if reached.any():
            by_hand["finish_time"] = float(t[np.argmax(reached)])
        for key, value in by_hand.items():
            assert float(row[key]) == pytest.approx(value, rel=1e-12), (scenario, method, key)
        finished[scenario, method] = bool(reached.any())
    # Eq. (17) tracks V_d; the passive drive lags m_t/c_t ≈ 1.8 s: x_t(1.2 s) ≈ 0.016 m < D.
    assert finished == {("rough", "paper"): True, ("flat", "passive"): False}


def test_recommendation_is_the_rule_applied_to_the_table(written: Path) -> None:
    """The rule of scanvib.studies.compare_report applied by hand to comparison.csv: among the
    methods that finished within 10 % of the fastest, the lowest vib_rms wins; the quoted
    ratios are the table's."""
    rows = list(csv.DictReader((written / "comparison.csv").open()))
    report = (written / "report.md").read_text()
    for s in SCENARIOS:
        mine = [r for r in rows if r["scenario"] == s and r["status"] == "ok"]
        vib = {r["method"]: float(r["vib_rms"]) for r in mine}
        fin = {r["method"]: float(r["finish_time"]) for r in mine if r["finish_time"]}
        limit = 1.10 * min(fin.values())
        ranked = sorted((m for m in fin if fin[m] <= limit), key=lambda m: vib[m])
        pick, second = ranked[0], ranked[1]
        line = next(x for x in report.splitlines() if x.startswith(f"- **{s}**"))
        assert (
            f": use `{pick}` (vib_rms {vib[pick]:.3g} m/s², finished at {fin[pick]:.3g} s)." in line
        )
        assert f"`{second}`, {vib[second] / vib[pick]:.3g}× the vibration." in line
        if pick != "paper":
            assert f"Eq. (17): {vib['paper'] / vib[pick]:.3g}× the vibration of `{pick}`" in line
        assert vib[pick] < vib[second]  # no tie: the rule alone decides


def test_overlays_show_every_run_of_the_table(
    compare_run: CompareRun, hand_results: dict[tuple[str, str], SimulationResult]
) -> None:
    """Each overlay: x̃̈_s (top) and 1000·ẋ_t (bottom), one line per method in table order;
    a recomputed cell's lines are its simulated series (decimated to <= 4000 rows)."""
    rows = list(csv.DictReader((compare_run.out / "comparison.csv").open()))
    assert sorted(compare_run.figures) == sorted(SCENARIOS)
    for s in SCENARIOS:
        fig = compare_run.figures[s]
        acc_ax, vel_ax = fig.axes
        assert acc_ax.get_xscale() == "linear" and vel_ax.get_xlabel() == "t  [s]"
        for ax in (acc_ax, vel_ax):
            assert [line.get_label() for line in ax.get_lines()] == list(METHODS)
        peaks = {r["method"]: float(r["vib_peak"]) for r in rows if r["scenario"] == s}
        for line in acc_ax.get_lines():
            x, y = line.get_xdata(), line.get_ydata()
            slow = line.get_label() == "passive_slow"  # twice the run, twice the window
            assert x[0] == 0.0 and (2.4 if slow else 1.2) - 3e-3 <= x[-1] <= (2.4 if slow else 1.2)
            inside = x >= (0.8 if slow else 0.4)
            assert 0.0 < np.max(np.abs(y[inside])) <= peaks[line.get_label()]
    for (s, method), result in hand_results.items():
        k = max(1, result.t.size // PLOT_POINTS)
        acc_ax, vel_ax = compare_run.figures[s].axes
        acc = next(x for x in acc_ax.get_lines() if x.get_label() == method)
        vel = next(x for x in vel_ax.get_lines() if x.get_label() == method)
        np.testing.assert_array_equal(acc.get_xdata(), result.t[::k])
        np.testing.assert_array_equal(acc.get_ydata(), result["rel_acc"][::k])
        np.testing.assert_array_equal(vel.get_ydata(), 1e3 * result["drive_vel"][::k])


def _passive_finish(distance: float, speed: float, tau: float) -> float:
    """Root of x_t(t) = V (t − τ(1 − e^{−t/τ})) = D: the passive drive of Eq. (1)."""
    return brentq(lambda t: speed * (t - tau * (1 - math.exp(-t / tau))) - distance, 0, 1e3)


@pytest.mark.parametrize("duration", [3.0, 40.0])
def test_slow_passive_takes_about_twice_as_long(duration: float) -> None:
    base = PRESETS["paper"].with_values("simulation", duration=duration, save_every=1)
    step = scenarios(base)[0]
    v, tau, dt = base.reference.speed, 1 / base.plant.ct_mt, base.simulation.dt
    distance = v * duration / 2  # the definition: D = V_d·T/2
    times = {}
    for method, speed in (("passive", v), ("passive_slow", v / 2)):
        cell = build_cell(step, method)
        measured = run_cell(cell).metrics["finish_time"]
        exact = _passive_finish(distance, speed, tau)
        # The first output sample at or after the exact crossing.
        assert exact - 1e-9 <= measured <= exact + dt + 1e-9
        times[method] = measured
    a = distance / v
    ratio = times["passive_slow"] / times["passive"]
    # t ≈ D/V + τ for D/V ≫ τ: the ratio (2a + τ)/(a + τ) tends to 2 from below.
    assert 1.0 < ratio < 2.0
    if a > 10 * tau:
        assert ratio == pytest.approx((2 * a + tau) / (a + tau), abs=0.01) and ratio > 1.9


def test_slow_passive_scans_the_same_path_over_twice_the_time() -> None:
    by_name = {s.name: s for s in scenarios(short_base())}
    step = build_cell(by_name["flat"], "passive_slow").config.simulation
    assert (step.duration, step.window_start) == (2 * 1.2, 2 * 0.4)
    cell = build_cell(short_raster(short_base()), "passive_slow")
    scan, v = cell.config.scan, PRESETS["paper"].reference.speed
    moving = np.flatnonzero(cell.command != 0.0)
    # Two passes of 10 mm at V_d/2 and one dwell between them; the last dwell is at rest.
    job = 2 * scan.line_length / (v / 2) + scan.dwell
    assert (moving[-1] + 1) * cell.design.period == pytest.approx(job, abs=1.5e-3)


def test_open_loop_input_is_the_section_4_passive_run_on_a_step() -> None:
    base = paper_short().with_values("controller", sample_rate=1000.0)
    cell = build_cell(scenarios(base)[0], "passive")
    mine = run_design(cell.config, cell.design, cell.command)
    theirs = simulate(base.with_values("controller", kind="passive", passive_input=None))
    assert np.max(np.abs(mine["u"] - 0.05)) == 0.0  # (c_t/b_t)·V_d with Table 2
    assert np.allclose(mine.data[:, :8], theirs.data[:, :8], rtol=0, atol=1e-15)


def test_the_recommendation_follows_the_numbers() -> None:
    cmp = run_compare(paper_short(), only=["flat"], methods=["paper", "pi", "passive"])
    outcomes = cmp.outcomes["flat"]
    pick = recommended(outcomes)
    vib = {m: o.metrics["vib_rms"] for m, o in outcomes.items()}
    fin = {m: o.metrics["finish_time"] for m, o in outcomes.items()}
    fast = min(t for t in fin.values() if t is not None)
    ok = [m for m in outcomes if fin[m] is not None and fin[m] <= (1 + FINISH_SLACK) * fast]
    assert pick == min(ok, key=lambda m: vib[m])

    def doctored(method: str, **values: float | None) -> Comparison:
        o = outcomes[method]
        new = dict(outcomes) | {method: dataclasses.replace(o, metrics=o.metrics | values)}
        return Comparison(cmp.base, cmp.scenarios, {"flat": new})

    other = next(m for m in ok if m != pick)
    assert recommended(doctored(other, vib_rms=0.0).outcomes["flat"]) == other
    late = (1 + FINISH_SLACK) * fast * 1.01
    assert recommended(doctored(other, vib_rms=0.0, finish_time=late).outcomes["flat"]) == pick
    assert recommended(doctored(pick, finish_time=None).outcomes["flat"]) != pick


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (["--speed", "-1"], "reference.speed = -1.0 is out of range"),
        (["--scenario", "nope"], "scenario 'nope' is unknown"),
        (["--method", "lqr"], "method 'lqr' is unknown"),
        (["--set", "plant.mass=1"], "unknown key plant.mass"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_no_files(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, args: list[str], text: str
) -> None:
    out = tmp_path / "out"
    code, stdout, err = run(capsys, "compare", *args, "--out", str(out))
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("scanvib: error:") and text in err
    assert stdout == "" and not out.exists()


# --- issue 11: settings the comparison sets, sizes checked before any run -----------------


def _cells(base: Config) -> list:
    from scanvib.config.effect import effective_dict
    from scanvib.studies.compare import scenarios

    return [effective_dict(method_config(s.config, m)) for s in scenarios(base) for m in METHODS]


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("controller.kind", "passive"),
        ("controller.feedforward", True),
        ("controller.passive_input", 3.0),
    ],
)
def test_study_sets_keys_have_no_effect_on_any_cell(key: str, value: object) -> None:
    from scanvib.studies.compare import STUDY_SETS

    assert key in STUDY_SETS
    section, name = key.split(".")
    base = short_base()
    assert _cells(base.with_values(section, **{name: value})) == _cells(base)


@pytest.mark.parametrize(
    ("key", "value"),
    [("controller.alpha", 30.0), ("controller.beta", 99.0), ("scan.line_length", 0.02),
     ("surface.rms", 2e-5), ("plant.d", 0.5)],
)  # fmt: skip
def test_other_keys_reach_some_cell(key: str, value: float) -> None:
    from scanvib.studies.compare import STUDY_SETS, study_configs

    assert key not in STUDY_SETS
    section, name = key.split(".")
    base = short_base()
    assert _cells(base.with_values(section, **{name: value})) != _cells(base)
    assert len(study_configs(base)) == 7 * len(METHODS)  # the seven shipped scenarios


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (("--duration", "1e7"), "simulation.duration = 1e+07 s"),
        (
            (
                "--preset",
                "mems",
                "--set",
                "scan.lines=1000000000",
                "--set",
                "scan.pattern='raster'",
            ),
            "scan.lines = 1000000000",
        ),
    ],
)
def test_oversized_comparison_is_refused_before_any_run(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    flags,
    named,
) -> None:
    import scanvib.studies.compare as compare_module

    def refuse(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("a cell ran before the size check")

    monkeypatch.setattr(compare_module, "run_design", refuse)
    monkeypatch.setattr(compare_module, "simulate_many", refuse)
    out = tmp_path / "c"
    code, _, err = run(capsys, "compare", *flags, "--out", str(out))
    assert code == 2
    assert err.count("\n") == 1 and named in err and "too large" in err, err
    assert not out.exists()


def test_comparison_cost_is_the_sum_of_its_cells(monkeypatch: pytest.MonkeyPatch) -> None:
    from scanvib.errors import ParameterError
    from scanvib.sim.budget import run_cost
    from scanvib.studies.compare import check_cost_of, scenarios

    chosen = scenarios(short_base())
    seconds = sum(run_cost(method_config(s.config, m))[1] for s in chosen for m in METHODS)
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(1.02 * seconds))
    check_cost_of(chosen, list(METHODS))
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(0.98 * seconds))
    with pytest.raises(ParameterError, match="the comparison"):
        check_cost_of(chosen, list(METHODS))


# --- issue 13: each scenario's cells in one batch ---------------------------------------------


def _nan(value: float | None) -> bool:
    return value is not None and math.isnan(value)


@pytest.mark.parametrize("bound", [None, 0.01])
def test_batched_cells_equal_single_runs(bound: float | None) -> None:
    """run_cells (simulate_many with designs and shapers) equals run_cell cell by cell,
    also for runs that diverge (bound: x_t passes 1 cm well inside the run)."""
    from scanvib.studies.compare import run_cells

    base = short_base()
    if bound is not None:
        base = base.with_values("simulation", divergence_bound=bound)
    by_name = {s.name: s for s in scenarios(base)}
    cells = [build_cell(by_name["flat"], m) for m in ("paper", "pi_zvd", "pi_ei", "passive_slow")]
    cells.append(build_cell(short_raster(base), "pi_notch"))
    batched = run_cells(cells, threads=2)
    for cell, got in zip(cells, batched, strict=True):
        want = run_cell(cell)
        assert got.status == want.status and got.ok == want.ok == (bound is None)
        assert got.metrics.keys() == want.metrics.keys()
        for key, value in want.metrics.items():
            same = got.metrics[key] == value or (_nan(got.metrics[key]) and _nan(value))
            assert same, (cell.method, key, got.metrics[key], value)
        if want.ok:
            np.testing.assert_array_equal(got.result.data, want.result.data)
            assert got.result.config == cell.config


def test_the_rig_method_is_the_rule_or_the_design_given() -> None:
    from scanvib.studies.compare import study_sets
    from scanvib.suite import suite_base
    from scanvib.tuning.design import design_config

    base = suite_base()
    flat = scenarios(base)[0]
    ruled = build_cell(flat, "rig")
    assert ruled.design_config == design_config(flat.nominal)
    # A base that is a rig controller (scanvib design's output, edited) is run as given.
    mine = design_config(base).with_values("design", damping=0.1)
    cell = build_cell(scenarios(mine)[0], "rig")
    assert cell.design_config.design.damping == 0.1
    assert np.array_equal(cell.design.Cu, design_discrete(cell.design_config).Cu)
    assert "design.damping" in study_sets(base) and "design.damping" not in study_sets(mine)
