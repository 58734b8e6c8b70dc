"""The claims of Section 4 and the steady-state error, as quantitative checks.

The thresholds here are fixed from the paper's wording, independently of
scanvib.studies.paper's own claim checks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scanvib.config.params import Config
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.simulate import simulate
from scanvib.studies.paper import run_study


@pytest.fixture(scope="module")
def runs() -> dict:
    from scanvib.config.params import PRESETS

    base = PRESETS["paper"]
    out = {}
    for beta in (5.0, 10.0, 160.0):
        out[beta] = simulate(base.with_values("controller", beta=beta))
    out["passive"] = simulate(base.with_values("controller", kind="passive"))
    return out


def test_peak_velocity_error_shrinks_with_beta(runs: dict) -> None:
    peaks = [np.max(np.abs(runs[b]["err_vel"])) for b in (5.0, 10.0, 160.0)]
    assert peaks[0] > peaks[1] > peaks[2]
    # β = 160 is more than five times better than β = 5 (Fig. 4a shows ~10×).
    assert peaks[2] < peaks[0] / 5


def test_drive_follows_reference_at_beta_160(runs: dict, paper: Config) -> None:
    r = runs[160.0]
    v = paper.reference.speed
    window = r.t >= 1.0
    assert np.max(np.abs(r["drive_vel"] - r["ref_vel"])[window]) < 0.01 * v
    assert np.max(np.abs(r["err_vel"])[window]) < 0.01 * v
    # and the speed error over the whole run is far below that of β = 5
    e5 = np.max(np.abs(runs[5.0]["drive_vel"] - runs[5.0]["ref_vel"]))
    e160 = np.max(np.abs(r["drive_vel"] - r["ref_vel"]))
    assert e160 < e5


def test_passive_vibration_is_far_larger(runs: dict) -> None:
    controlled = compute_metrics(runs[160.0])
    passive = compute_metrics(runs["passive"])
    ratio = passive["vib_rms"] / controlled["vib_rms"]
    assert ratio > 10.0, ratio  # at least 20 dB
    assert passive["rel_pos_pp_detrended"] > 10 * controlled["rel_pos_pp_detrended"]


@pytest.mark.parametrize("beta", [5.0, 20.0, 160.0])
@pytest.mark.parametrize("linear", [True, False])
def test_steady_state_speed_error_matches_formula(paper: Config, beta: float, linear: bool) -> None:
    config = paper.with_values("controller", beta=beta).with_values("plant", linear=linear)
    config = config.with_values("simulation", duration=20.0, save_every=100)
    m = compute_metrics(simulate(config))
    a, v = paper.plant.ct_mt, paper.reference.speed
    expected = -a / (beta + a) * v  # docs/model.md, "No integral action"
    assert m["speed_error_final"] == pytest.approx(expected, rel=1e-6)


def test_feedforward_removes_the_steady_state_error(paper: Config) -> None:
    config = paper.with_values("controller", beta=5.0, feedforward=True)
    linear = config.with_values("plant", linear=True).with_values("simulation", duration=20.0)
    assert abs(compute_metrics(simulate(linear))["speed_error_final"]) < 1e-9
    # On the dead-zone plant over the paper's 3 s it still cuts the error tenfold.
    with_ff = compute_metrics(simulate(config))["speed_error_final"]
    without = compute_metrics(simulate(config.with_values("controller", feedforward=False)))
    assert abs(with_ff) < 0.1 * abs(without["speed_error_final"])


def test_study_reports_every_claim_as_holding(paper: Config) -> None:
    study = run_study(paper)
    assert len(study.claims) == 5
    assert all(c.holds for c in study.claims), [c.text for c in study.claims if not c.holds]
    lit = study.metrics["passive_literal"]
    # Inconsistency 1: u = 29.2 drives towards 29.2 m/s, nowhere near 0.05 m/s.
    assert lit["speed_error_final"] + paper.reference.speed > 100 * paper.reference.speed
    assert math.isfinite(study.metrics["beta_160_ff"]["vib_rms"])


# --- issue 11: settings the study sets, sizes checked before any run ----------------------


def _runs_of(base: Config) -> list:
    from scanvib.config.effect import effective_dict
    from scanvib.studies.paper import paper_runs

    # What each run is, as params.json records it: the fields that take effect.
    return [(r.name, effective_dict(r.config)) for r in paper_runs(base)]


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("controller.kind", "passive"),
        ("controller.beta", 1e12),
        ("controller.feedforward", True),
        ("controller.passive_input", 3.0),
    ],
)
def test_study_sets_keys_have_no_effect_on_any_run(paper: Config, key: str, value: object) -> None:
    from scanvib.studies.paper import STUDY_SETS

    assert key in STUDY_SETS
    section, name = key.split(".")
    assert _runs_of(paper.with_values(section, **{name: value})) == _runs_of(paper)


@pytest.mark.parametrize(
    ("key", "value"),
    [("controller.alpha", 30.0), ("controller.T", 0.2), ("simulation.duration", 4.0),
     ("plant.d", 0.5)],
)  # fmt: skip
def test_other_keys_reach_the_runs(paper: Config, key: str, value: float) -> None:
    from scanvib.studies.paper import STUDY_SETS

    assert key not in STUDY_SETS
    section, name = key.split(".")
    assert _runs_of(paper.with_values(section, **{name: value})) != _runs_of(paper)


def test_paper_beta_is_refused_not_ignored(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    from cli_run import run

    out = tmp_path / "p"
    code, stdout, err = run(capsys, "paper", "--beta", "1e12", "--out", str(out))
    assert code == 2 and stdout == ""
    assert err.count("\n") == 1 and "controller.beta = 1e+12 has no effect" in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (("--duration", "1e6"), "simulation.duration = 1e+06 s"),
        (("--dt", "1e-9"), "simulation.dt = 1e-09 s"),
    ],
)
def test_oversized_study_is_refused_before_any_run(
    tmp_path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, flags, named
) -> None:
    import scanvib.studies.paper as paper_module
    from cli_run import run

    def refuse(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("a run started before the size check")

    monkeypatch.setattr(paper_module, "simulate", refuse)
    out = tmp_path / "p"
    code, _, err = run(capsys, "paper", *flags, "--out", str(out))
    assert code == 2
    assert err.count("\n") == 1 and named in err and "limit" in err, err
    assert not out.exists()


def test_study_cost_is_the_sum_of_its_runs(paper: Config, monkeypatch: pytest.MonkeyPatch) -> None:
    """Six runs of the base duration and the 60 s long run, at the RK4 step cost."""
    from scanvib.errors import ParameterError
    from scanvib.sim.budget import SECONDS_PER_RK4_STEP
    from scanvib.studies.paper import LONG_RUN, check_study

    dt = paper.simulation.dt
    seconds = (6 * paper.simulation.duration + LONG_RUN) / dt * SECONDS_PER_RK4_STEP
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(1.02 * seconds))
    check_study(paper)
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(0.98 * seconds))
    with pytest.raises(ParameterError, match="the paper study"):
        check_study(paper)


def test_progress_bar_counts_the_runs(
    paper: Config, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import scanvib.studies.paper as study_module

    simulated: list[str] = []
    monkeypatch.setattr(study_module, "simulate", lambda c: simulated.append(c) or c)
    monkeypatch.setattr(study_module, "compute_metrics", lambda r: {})
    monkeypatch.setattr(study_module, "check_claims", lambda results, metrics: [])
    names = [r.name for r in study_module.paper_runs(paper)]
    run_study(paper)
    assert capsys.readouterr().err == ""  # auto: not a terminal
    run_study(paper, progress=True)
    err = capsys.readouterr().err
    assert f"paper study:   0%|          | 0/{len(names)}" in err
    assert all(f", {name}]" in err for name in names)  # the bar names the run being computed
    said: list[str] = []
    run_study(paper, progress=said.append)
    assert said == names and len(simulated) == 3 * len(names)
    assert capsys.readouterr().err == ""
