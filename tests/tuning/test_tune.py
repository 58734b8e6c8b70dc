"""`scanvib tune` on the long-scan suite: the written design is what was measured, and no
worse than the start; every flag takes effect or is refused in one line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from scanvib.cli import main
from scanvib.config.sources import build
from scanvib.discrete.sampled import design_discrete
from scanvib.errors import ScanvibError
from scanvib.sim.hybrid import run_design
from scanvib.sim.metrics import compute_metrics
from scanvib.suite import SEED_OFFSETS, load_suite, suite_base
from scanvib.tuning.tune import max_candidates, tune, tune_spec

#: Short runs (the mechanics do not depend on the length): 1.5 s scored from 0.5 s.
FAST = ["--duration", "1.5", "--set", "simulation.window_start=0.5"]
SMALL = ["--scenario", "flat", "--scenario", "coulomb", "--seeds", "1", "--starts", "2"]


def short_base():  # type: ignore[no-untyped-def]
    return suite_base().with_values("simulation", duration=1.5, window_start=0.5)


def rerun_vib(config, scenario: str, seed: int = 0) -> float:  # type: ignore[no-untyped-def]
    """vib_rms of the written design re-simulated alone on a scenario (seeded as tune does)."""
    s = load_suite(config, only=[scenario])[0]
    a, b = SEED_OFFSETS
    run = s.config.with_values("sensors", seed=a + seed).with_values("surface", seed=b + seed)
    model = s.nominal.with_values("sensors", seed=a + seed).with_values("surface", seed=b + seed)
    return compute_metrics(run_design(run, design_discrete(model)))["vib_rms"]  # type: ignore[return-value]


@pytest.mark.parametrize("family", ["paper", "rig"])
def test_written_design_is_the_measured_best_and_no_worse_than_the_start(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], family: str
) -> None:
    out, report = tmp_path / "design.toml", tmp_path / "report.json"
    argv = ["tune", *FAST, *SMALL, "--family", family, "--maxiter", "8", "--confirm", "1",
            "--out", str(out), "--report", str(report)]  # fmt: skip
    assert main(argv) == 0
    assert "chosen" in capsys.readouterr().out
    data = json.loads(report.read_text())
    chosen, start = data["chosen"], data["start"]
    # The search: every candidate on 1 seed; None is a candidate with a failed run (+inf).
    search = data["candidates"]
    assert all(c["failed_runs"] > 0 for c in search if c["objective_db"] is None)
    assert len(search) == data["candidates_simulated"] <= 1 + 2 + 2 * (8 + 1)
    best_search = min(c["objective_db"] for c in search if c["objective_db"] is not None)
    # The confirmation: the start and the search's 5 best, on 1 + 1 seeds; the chosen is
    # the least there, so never worse than the start (measured on the same seeds).
    confirmed = data["confirmed"]
    assert confirmed[0]["objective_db"] == start["objective_db"]
    assert 2 <= len(confirmed) <= 6
    assert chosen["objective_db"] == min(c["objective_db"] for c in confirmed)
    assert chosen["objective_db"] <= start["objective_db"]
    assert any(c["objective_db"] == best_search for c in search)
    # The TOML is a complete config running the chosen values on the suite's rig.
    design = build(config_file=out)
    assert design.controller.kind == family and design.controller.sample_rate == 1000.0
    assert design.actuator.u_max == 0.3 and design.sensors == suite_base().sensors
    keys = [k for k in chosen if k.startswith(("controller.", "design."))]
    for key in keys:
        section, name = key.split(".")
        assert getattr(getattr(design, section), name) == pytest.approx(chosen[key], rel=1e-12)
    # Re-simulated alone on both seeds, the written design gives the worst vib_rms reported.
    for name in ("flat", "coulomb"):
        vib = max(rerun_vib(design, name, seed) for seed in (0, 1))
        assert vib == pytest.approx(chosen["metrics"][name]["vib_rms"], rel=1e-9)


def test_library_tune_writes_nothing_and_reports_the_start(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    result = tune(short_base(), scenarios=["flat"], seeds=1, starts=1, maxiter=0, confirm=0)
    assert list(tmp_path.iterdir()) == []
    assert result.evaluations == 2 and result.optimizer_message == "no refinement"
    assert result.start.values == (60.0, 160.0, 0.1)
    assert result.best.objective <= result.start.objective
    assert max_candidates(result.spec) == 2


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--family", "rig", "--alpha-range", "0:5"], "--alpha-range is for --family paper"),
        (
            ["--family", "rig", "--range", "controller.beta=1:5"],
            "--range key 'controller.beta' is invalid for family rig",
        ),
        (["--range", "design.damping=0:1"], "--range key 'design.damping' is invalid for family"),
        (["--controller", "passive"], "controller.kind = passive cannot be tuned"),
        (["--controller", "rig", "--family", "paper"], "controller.kind = rig has no effect"),
        (["--set", "design.damping=1"], "design.damping = 1 has no effect"),
        (["--seeds", "0"], "--seeds 0 is out of range"),
        (["--starts", "-1"], "--starts -1 is out of range"),
        (["--confirm", "51"], "--confirm 51 is out of range; allowed: 0 to 50"),
        (["--maxiter", "3"], "--maxiter 3 is out of range"),
        (["--family", "rig", "--maxiter", "6"], "--maxiter 6 is out of range"),
        (["--u-max", "-1"], "--u-max -1.0 is out of range"),
        (["--beta-range", "5:100"], "does not hold the start controller.beta = 160"),
        (["--T-range", "0:1"], "is out of range; allowed: lo > 0"),
        (["--range", "design.damping"], "--range 'design.damping' is invalid"),
        (["--scenario", "nowhere"], "scenario 'nowhere' is unknown"),
        (["--perturb", "controller.beta=3"], "--perturb key controller.beta is not a plant key"),
        (
            ["--maxiter", "1000000000"],
            "runs of 7 scenarios; --maxiter 1000000000, --starts 8, --seeds 4) is too large",
        ),
    ],
)
def test_refusals_are_one_line_exit_2_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
    argv: list[str], message: str,
) -> None:  # fmt: skip
    import scanvib.tuning.suite_objective as objective

    def refuse(*args, **kw):  # type: ignore[no-untyped-def]
        raise AssertionError("a run was simulated before the inputs were checked")

    monkeypatch.setattr(objective, "simulate_many", refuse)
    code = main(["tune", *argv, "--out", str(tmp_path / "d.toml")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "d.toml").exists()


def test_perturbed_plants_multiply_the_runs_and_count_in_the_worst_case() -> None:
    soft = {"plant.ks_ms": 0.8 * short_base().plant.ks_ms}
    spec = tune_spec(short_base(), scenarios=["flat"], seeds=2, perturb=[soft], maxiter=0)
    from scanvib.tuning.suite_objective import suite_runs

    runs = suite_runs(short_base(), spec)
    assert [(r.seed, r.plant) for r in runs] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert runs[1].config.plant.ks_ms == soft["plant.ks_ms"]
    assert runs[1].nominal.plant.ks_ms == short_base().plant.ks_ms  # designs stay on the model
    with pytest.raises(ScanvibError, match=r"perturb\[0\] key controller.beta"):
        tune_spec(short_base(), perturb=[{"controller.beta": 1.0}])
    assert math.isfinite(spec.start[0])
