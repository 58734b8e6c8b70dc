"""`scanvib tune`: the chosen design meets every constraint when re-simulated."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from scanvib.analysis.stability import max_real_part
from scanvib.cli import main
from scanvib.config.params import PRESETS, Config
from scanvib.config.sources import build
from scanvib.errors import SimulationError
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.simulate import simulate

#: A short run (1.5 s, 0.5 ms step, window from 0.8 s) keeps the search quick.
FAST = ["--duration", "1.5", "--dt", "5e-4", "--set", "simulation.window_start=0.8"]
LIMITS = ["--u-max", "0.6", "--speed-error", "2e-3", "--pole-rate", "3"]
SEARCH = ["--coarse", "4", "--maxiter", "15"]
PERTURB = ["--perturb", "plant.ks_ms=*0.8,plant.d=*0.5", "--perturb", "plant.bt_mt=*1.2"]


def short(config: Config) -> Config:
    return config.with_values("simulation", duration=1.5, dt=5e-4, window_start=0.8)


def plants(config: Config) -> list[Config]:
    """The nominal plant and the two perturbed ones of PERTURB."""
    p = PRESETS["paper"].plant
    return [
        config,
        config.with_values("plant", ks_ms=p.ks_ms * 0.8, d=p.d * 0.5),
        config.with_values("plant", bt_mt=p.bt_mt * 1.2),
    ]


def worst(config: Config) -> tuple[float, bool]:
    """Worst-case vib_rms over the plants, and whether every constraint holds."""
    rms, ok = [], True
    for c in plants(config):
        try:
            m = compute_metrics(simulate(c))
        except SimulationError:  # a failed run (unstable loop, divergence): infeasible
            return math.inf, False
        ok &= m["u_max"] <= 0.6 and abs(m["speed_error_final"]) <= 2e-3  # type: ignore[operator]
        ok &= max_real_part(c) <= -3.0
        rms.append(m["vib_rms"])
    return max(rms), ok  # type: ignore[type-var]


def test_chosen_design_meets_every_constraint_on_every_plant(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, report = tmp_path / "design.toml", tmp_path / "report.json"
    argv = ["tune", *FAST, *LIMITS, *PERTURB, *SEARCH, "--out", str(out), "--report", str(report)]
    assert main(argv) == 0
    assert "chosen" in capsys.readouterr().out
    design = build(config_file=out)  # the TOML that `simulate --config` reads
    assert design.plant == PRESETS["paper"].plant
    chosen_rms, chosen_ok = worst(design)
    assert chosen_ok  # re-simulated: every limit holds on every plant
    # The paper's design peaks at u ≈ 0.76 > 0.6, so the search had to move.
    _, paper_ok = worst(short(PRESETS["paper"]))
    assert not paper_ok
    # The search starts from the coarse grid (4 points a gain: α linear in
    # [0, 200], β and T logarithmic in [5, 400] and [0.01, 1]); the answer
    # can be no worse than the best feasible grid design.
    k = np.arange(4) / 3
    grid = itertools.product(200.0 * k, 5.0 * 80.0**k, 0.01 * 100.0**k)
    feasible = []
    for a, b, t in grid:
        values = {"alpha": float(a), "beta": float(b), "T": float(t)}
        rms, ok = worst(short(PRESETS["paper"]).with_values("controller", **values))
        if ok:
            feasible.append(rms)
    assert feasible, "the test's constraints leave no grid design feasible"
    assert chosen_rms <= min(feasible) * (1 + 1e-12)
    assert '"feasible": true' in report.read_text()
    capsys.readouterr()
    assert main(["simulate", "--config", str(out)]) == 0


def test_impossible_constraints_are_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "design.toml"
    argv = ["tune", *FAST, "--u-max", "1e-4", "--coarse", "2", "--maxiter", "0"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no design meets the constraints" in err
    assert not out.exists()


@pytest.mark.parametrize(
    "bad",
    [
        ["--u-max", "-1"],
        ["--alpha-range", "5"],
        ["--beta-range", "0:10"],  # β is searched on a log scale
        ["--T-range", "0.5:0.1"],
        ["--perturb", "controller.beta=5"],
        ["--perturb", "plant.ks_ms=*fast"],
        ["--perturb", "plant.ks_ms=-3"],
        ["--controller", "passive"],
        ["--coarse", "1"],
    ],
)
def test_bad_tune_input_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], bad: list[str]
) -> None:
    out = tmp_path / "design.toml"
    assert main(["tune", *FAST, *bad, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert not out.exists()


def test_speed_limit_holds_in_the_worst_case_over_perturbed_plants(tmp_path: Path) -> None:
    """Doubling c_t/m_t doubles the final speed error ≈ (c_t/m_t)/β · V_d, so
    the perturbed plant, not the nominal one, sets the bound on β."""
    out = tmp_path / "design.toml"
    argv = ["tune", *FAST, "--speed-error", "3e-4", "--perturb", "plant.ct_mt=*2"]
    assert main([*argv, "--coarse", "3", "--maxiter", "20", "--out", str(out)]) == 0
    design = build(config_file=out)
    doubled = design.with_values("plant", ct_mt=2 * design.plant.ct_mt)
    for config in (design, doubled):
        assert abs(compute_metrics(simulate(config))["speed_error_final"]) <= 3e-4  # type: ignore[arg-type]


def test_each_design_is_judged_by_its_worst_plant() -> None:
    from scanvib.cli.parsing import parse_perturbation
    from scanvib.tuning.tune import Evaluator, TuneSpec

    base = short(PRESETS["paper"])
    # Doubled drive damping gives the largest u and speed error, the softer
    # strip the largest vibration: no single plant is the worst in everything.
    scenarios = tuple(parse_perturbation(p, base) for p in ("plant.ct_mt=*2", "plant.ks_ms=*0.8"))
    assert scenarios[0] == {"plant": {"ct_mt": 1.1}}
    spec = TuneSpec(u_max=0.7, speed_error=1e-2, pole_rate=1.0, scenarios=scenarios)
    judged = Evaluator(base, spec).evaluate([(60.0, 160.0, 0.1)])[0]
    configs = [
        base,
        base.with_values("plant", ct_mt=1.1),
        base.with_values("plant", ks_ms=2518.0 * 0.8),
    ]
    metrics = [compute_metrics(simulate(c)) for c in configs]
    assert judged.vib_rms == max(m["vib_rms"] for m in metrics)  # type: ignore[type-var]
    assert judged.u_max == max(m["u_max"] for m in metrics)  # type: ignore[type-var]
    assert judged.speed_error == max(abs(m["speed_error_final"]) for m in metrics)  # type: ignore[arg-type]
    assert judged.pole_real == max(max_real_part(c) for c in configs)
    assert judged.feasible == (judged.u_max <= 0.7)  # the other two limits are loose


# --- issue 11: effort checked before any run; settings the search sets; no raw warnings ---


@pytest.fixture
def no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    import scanvib.tuning.tune as tune_module

    def refuse(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("a design was simulated before the effort was checked")

    monkeypatch.setattr(tune_module, "simulate_many", refuse)


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (["--coarse", "100000"], "coarse = 100000 (1000000000000000 designs on 1 plant(s))"),
        (["--coarse", "3000", *PERTURB], "coarse = 3000 (27000000000 designs on 3 plant(s))"),
        (["--maxiter", "1000000000"], "maxiter = 1000000000 (4 refinements"),
        (["--duration", "1e9"], "simulation.duration = 1e+09 s"),
    ],
)
def test_huge_search_is_refused_before_any_run(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    no_simulation: None,
    flags: list[str],
    named: str,
) -> None:
    out = tmp_path / "design.toml"
    assert main(["tune", *flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err and "limit" in err, err
    assert not out.exists()


def test_search_time_estimate_counts_every_design(monkeypatch: pytest.MonkeyPatch) -> None:
    """(coarse³ + 1 + (starts + 1)·maxiter) designs × plants × steps × the RK4 step cost."""
    from scanvib.errors import ParameterError
    from scanvib.sim.budget import SECONDS_PER_RK4_STEP
    from scanvib.tuning.tune import TuneSpec, check_effort

    base = short(PRESETS["paper"])
    per_design = (1.5 / 5e-4) * SECONDS_PER_RK4_STEP
    designs = 10**3 + 1 + 4 * 20
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(1.05 * designs * per_design))
    check_effort(base, TuneSpec(coarse=10, maxiter=20))
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(0.95 * designs * per_design))
    with pytest.raises(ParameterError, match="maxiter = 20"):
        check_effort(base, TuneSpec(coarse=10, maxiter=20))
    scenarios = ({"plant": {"d": 0.5}},)  # two plants: twice the time
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(1.05 * designs * per_design))
    with pytest.raises(ParameterError, match="on 2 plant"):
        check_effort(base, TuneSpec(coarse=10, maxiter=20, scenarios=scenarios))


@pytest.mark.parametrize("maxiter", ["1", "2", "4"])
def test_maxiter_that_cobyla_would_raise_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_simulation: None, maxiter: str
) -> None:
    """SciPy raises maxiter < 5 to 5 with a raw UserWarning: the setting could not take effect."""
    out = tmp_path / "design.toml"
    assert main(["tune", *FAST, "--coarse", "2", "--maxiter", maxiter, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"maxiter = {maxiter} is out of range" in err
    assert ">= 5" in err and not out.exists()


def test_search_leaks_no_raw_warning(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import warnings

    out = tmp_path / "design.toml"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["tune", *FAST, "--coarse", "2", "--maxiter", "5", "--out", str(out)]) == 0
    assert "warning" not in capsys.readouterr().err.lower()


def test_study_sets_are_the_gains_the_search_overrides() -> None:
    from scanvib.tuning.tune import STUDY_SETS, Evaluator, TuneSpec

    assert frozenset({"controller.alpha", "controller.beta", "controller.T"}) == STUDY_SETS
    design = (12.0, 34.0, 0.25)
    for key in STUDY_SETS:  # a user's value never reaches a simulated run
        name = key.split(".")[1]
        mine = PRESETS["paper"].with_values("controller", **{name: 7.0})
        a = Evaluator(mine, TuneSpec()).configs(design)
        b = Evaluator(PRESETS["paper"], TuneSpec()).configs(design)
        assert a == b
    other = PRESETS["paper"].with_values("controller", feedforward=True)  # not set by the search
    assert Evaluator(other, TuneSpec()).configs(design) != Evaluator(
        PRESETS["paper"], TuneSpec()
    ).configs(design)


def test_user_gain_is_refused_by_tune(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "design.toml"
    assert main(["tune", *FAST, "--beta", "99", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "controller.beta" in err and "no effect" in err, err
    assert not out.exists()
