"""The robustness Monte Carlo (`scanvib robustness`).

Expected values are derived here (steady state of Eq. 17 under a b_t/m_t
mismatch, the stability criterion recounted from the table, single runs of
``simulate``), not taken from scanvib.studies.robustness.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from cli_run import run
from scanvib.config.sources import build
from scanvib.sim.metrics import METRIC_NAMES, compute_metrics
from scanvib.sim.simulate import simulate
from scanvib.studies.experiment import ideal_sensors
from scanvib.studies.robustness import (
    COLUMNS,
    RATIOS,
    ROBUSTNESS_DEFAULTS,
    WindowCounts,
    classify,
    draw,
    head_rms,
    run_draws,
    run_one,
    run_robustness,
    simulate_mismatched,
    window_counts,
)

SHORT = {"simulation": {"duration": 1.5, "window_start": 0.5}}
SHORT_FLAGS = ("--duration", "1.5", "--set", "simulation.window_start=0.5")


@pytest.fixture(scope="module")
def base():  # type: ignore[no-untyped-def]
    return build("mems", None, SHORT, [], ROBUSTNESS_DEFAULTS)


@pytest.fixture(scope="module")
def study(base):  # type: ignore[no-untyped-def]
    return run_robustness(base, runs=8, spread=0.3, seed=3, workers=1)


def metric_row(metrics: dict) -> np.ndarray:
    return np.array([math.nan if metrics[k] is None else metrics[k] for k in METRIC_NAMES])


def test_same_seed_same_table_and_other_seed_differs(base, study) -> None:  # type: ignore[no-untyped-def]
    again = run_robustness(base, runs=8, spread=0.3, seed=3, workers=1)
    np.testing.assert_array_equal(again.table, study.table)
    other = run_robustness(base, runs=8, spread=0.3, seed=4, workers=1)
    cols = [COLUMNS.index(f"factor_{r}") for r in RATIOS]
    assert not np.array_equal(other.table[:, cols], study.table[:, cols])
    assert not np.array_equal(other.column("vib_rms"), study.column("vib_rms"))


def test_table_does_not_depend_on_the_number_of_threads_or_chunks(  # type: ignore[no-untyped-def]
    base, study, monkeypatch: pytest.MonkeyPatch
) -> None:
    import scanvib.studies.robustness as rob

    threaded = run_robustness(base, runs=8, spread=0.3, seed=3, workers=2)
    np.testing.assert_array_equal(threaded.table, study.table)
    monkeypatch.setattr(rob, "CHUNK_PER_THREAD", 3)  # chunks of 3, 3 and 2 runs
    np.testing.assert_array_equal(run_robustness(base, 8, 0.3, 3, 1).table, study.table)


def test_perturbed_parameters_stay_within_the_spread(base, study) -> None:  # type: ignore[no-untyped-def]
    for r in RATIOS:
        f = study.column(f"factor_{r}")
        assert np.all((f >= 0.7) & (f <= 1.3)), (r, f)
        assert np.max(np.abs(f - 1.0)) > 0.03  # the spread is used, not ignored
        np.testing.assert_allclose(study.column(r), getattr(base.plant, r) * f, rtol=1e-15)
    assert len(set(study.column("sensor_seed"))) == 8  # a new sensor seed per run


def test_spread_zero_with_ideal_sensors_equals_the_nominal_run(base) -> None:  # type: ignore[no-untyped-def]
    ideal = ideal_sensors(base)
    nominal = metric_row(compute_metrics(simulate(ideal)))
    zero = run_robustness(ideal, runs=3, spread=0.0, seed=1, workers=1)
    for i in range(3):
        row = np.array([zero.table[i, COLUMNS.index(k)] for k in METRIC_NAMES])
        np.testing.assert_array_equal(row, nominal)
    assert np.all(zero.table[:, [COLUMNS.index(f"factor_{r}") for r in RATIOS]] == 1.0)


def test_spread_zero_runs_equal_simulate_with_their_sensor_seed(base) -> None:  # type: ignore[no-untyped-def]
    zero = run_robustness(base, runs=2, spread=0.0, seed=5, workers=1)
    for i in range(2):
        seed = int(zero.column("sensor_seed")[i])
        expected = metric_row(compute_metrics(simulate(base.with_values("sensors", seed=seed))))
        row = np.array([zero.table[i, COLUMNS.index(k)] for k in METRIC_NAMES])
        np.testing.assert_array_equal(row, expected)


@pytest.mark.parametrize("limits", [None, (1.0, 1.05)])
def test_fraction_stable_matches_a_recount_of_the_table(  # type: ignore[no-untyped-def]
    base, study, monkeypatch: pytest.MonkeyPatch, limits: tuple[float, float] | None
) -> None:
    level_limit, growth_limit = 3.0, 3.0  # the documented criterion
    if limits is not None:  # tighter limits, so that both classes occur
        import scanvib.studies.robustness as rb

        level_limit, growth_limit = limits
        monkeypatch.setattr(rb, "LEVEL_LIMIT", level_limit)
        monkeypatch.setattr(rb, "GROWTH_LIMIT", growth_limit)
        study = run_robustness(base, runs=8, spread=0.3, seed=3, workers=1)
    col = study.column
    nominal_vib = study.nominal["vib_rms"]
    np.testing.assert_allclose(col("level"), col("vib_rms") / nominal_vib, rtol=1e-14)
    growth = col("vib_rms_tail") / col("vib_rms_head")
    np.testing.assert_allclose(col("growth"), growth, rtol=1e-14)
    count = 0
    for i in range(len(study.table)):
        unstable = (
            math.isfinite(col("diverged_at")[i])
            or not math.isfinite(col("vib_rms")[i])
            or col("vib_rms")[i] > level_limit * nominal_vib
            or (growth[i] > growth_limit and col("vib_rms_tail")[i] > nominal_vib)
        )
        count += not unstable
        assert col("stable")[i] == (0.0 if unstable else 1.0)
    assert 0.0 <= study.fraction_stable <= 1.0
    assert study.fraction_stable == count / len(study.table)
    if limits is not None:
        assert 0 < count < len(study.table)


def test_a_far_mismatched_loop_is_flagged_unstable(base) -> None:  # type: ignore[no-untyped-def]
    # b_t/m_t at 4 × the design: the loop limit-cycles against the saturation.
    from scanvib.discrete.sampled import design_discrete
    from scanvib.sim.hybrid import simulate_sampled

    nominal = compute_metrics(simulate(base))["vib_rms"]
    plant = dataclasses.replace(base.plant, bt_mt=4 * 0.55)
    # Run anyway (past the simulator's pre-run check), it vibrates far above the nominal ...
    truth = dataclasses.replace(base, plant=plant)
    far = simulate_sampled(truth, design=design_discrete(base), check_loop=False)
    assert compute_metrics(far)["vib_rms"] > 3.0 * nominal
    # ... and the study takes it as a failed run: refused as unstable before it starts.
    result, failed_at = simulate_mismatched(base, plant)
    assert result is None and failed_at == 0.0
    assert not classify(failed_at, math.nan, math.nan, math.nan)


def test_the_controller_stays_designed_on_the_nominal_plant(base) -> None:  # type: ignore[no-untyped-def]
    # Linear plant, perfect sensors, flat plate, no saturation. In steady state
    # Eq. (17) gives u = -β·e_v·(m_t/b_t)_design and the drive ẋ = (b_t/c_t)_true·u,
    # so with k = (b_t)_true/(b_t)_design the speed error is -c_t/(c_t + kβ)·V_d.
    values = {"plant": {"linear": True}, "surface": {"profile": "none"}}
    values |= {"actuator": {"u_max": math.inf}, "simulation": {"duration": 3.0}}
    cfg = ideal_sensors(build("mems", None, values, [], ROBUSTNESS_DEFAULTS))
    v, ct, beta = cfg.reference.speed, 0.55, 160.0
    for k in (0.5, 2.0):
        plant = dataclasses.replace(cfg.plant, bt_mt=k * 0.55)
        result, diverged_at = simulate_mismatched(cfg, plant)
        assert math.isnan(diverged_at)
        error = result["drive_vel"][-1] - v
        assert error == pytest.approx(-ct / (ct + k * beta) * v, rel=1e-4)
        redesigned = simulate(dataclasses.replace(cfg, plant=plant))["drive_vel"][-1] - v
        assert redesigned == pytest.approx(-ct / (ct + beta) * v, rel=1e-4)


def test_a_diverged_run_is_unstable(base) -> None:  # type: ignore[no-untyped-def]
    tight = base.with_values("simulation", divergence_bound=0.02)  # x_t passes 2 cm at ≈ 0.5 s
    row = run_one(tight, np.ones(len(RATIOS)), 7)
    assert 0.0 < row["diverged_at"] < tight.simulation.duration
    assert all(math.isnan(row[k]) for k in METRIC_NAMES)
    assert not classify(row["diverged_at"], 1.0, 1.0, 1.0)
    assert classify(math.nan, 1.0, 1.0, 1.0)


def test_cli_writes_every_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "rob"
    argv = ("robustness", "--out", str(out), "--runs", "4", "--workers", "1", *SHORT_FLAGS)
    code, stdout, _ = run(capsys, *argv)
    assert code == 0
    for name in ("runs.csv", "histogram.png", "params.json", "report.md"):
        assert (out / name).stat().st_size > 0, name
    with open(out / "runs.csv", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 4 and list(rows[0]) == list(COLUMNS)
    stable = sum(float(r["stable"]) for r in rows)
    params = json.loads((out / "params.json").read_text(encoding="utf-8"))
    assert params["scanvib_version"] and params["robustness"]["runs"] == 4
    assert params["robustness"]["spread"] == 0.3
    assert params["summary"]["fraction_stable"] == stable / 4
    assert f"stable: {int(stable)}/4" in stdout
    assert f"**{int(stable)}/4 runs stable" in (out / "report.md").read_text(encoding="utf-8")


@pytest.mark.parametrize(
    "flags",
    [
        ("--runs", "0"),
        ("--spread", "-1"),
        ("--spread", "1"),
        ("--spread", "nan"),
        ("--seed", "-2"),
        ("--runs", "x"),
        ("--speed", "-1"),
    ],
)
def test_cli_bad_input_is_one_line_and_writes_nothing(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, flags: tuple[str, ...]
) -> None:
    out = tmp_path / "never"
    code, stdout, err = run(capsys, "robustness", "--out", str(out), *flags)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("scanvib"), err
    assert stdout == ""
    assert not out.exists()


# --- issue 11: the seed the study draws, sizes checked before any run ---------------------


def test_sensor_seed_of_each_run_is_drawn_not_the_users(
    base, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    """sensors.seed reaches only the nominal run: every Monte Carlo run gets a drawn one."""
    import scanvib.studies.robustness as rob

    assert frozenset({"sensors.seed"}) == rob.STUDY_SETS
    from scanvib.sim.batch import BatchResult

    seen: list[int] = []

    def record(configs, designs, threads):  # type: ignore[no-untyped-def]
        seen.extend(c.sensors.seed for c in configs)
        n = len(configs)  # "diverged at 1 s": nothing is simulated
        return BatchResult(np.full((n, len(METRIC_NAMES)), math.nan), np.ones(n))

    monkeypatch.setattr(rob, "simulate_many", record)
    for user_seed in (0, 12345):
        rob.run_robustness(base.with_values("sensors", seed=user_seed), runs=3, seed=4, workers=1)
    _, drawn = rob.draw(3, rob.DEFAULT_SPREAD, 4)
    assert seen == [int(s) for s in drawn] * 2  # the same draws, whatever sensors.seed is


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (("--runs", "1000000000"), "runs = 1000000000"),
        (("--duration", "1e7"), "simulation.duration = 1e+07 s"),
    ],
)
def test_oversized_study_is_refused_before_any_run(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    flags: tuple[str, ...],
    named: str,
) -> None:
    import scanvib.studies.robustness as rob

    def refuse(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("a run started before the size check")

    monkeypatch.setattr(rob, "simulate", refuse)
    monkeypatch.setattr(rob, "simulate_many", refuse)
    out = tmp_path / "never"
    code, stdout, err = run(capsys, "robustness", "--out", str(out), *flags)
    assert code == 2 and stdout == ""
    assert err.count("\n") == 1 and named in err and "too large" in err, err
    assert not out.exists()


def test_study_time_is_runs_plus_the_nominal(base, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    from scanvib.errors import ParameterError
    from scanvib.sim.budget import run_cost
    from scanvib.studies.robustness import check_options

    seconds = 301 * run_cost(base)[1]  # 300 runs and the nominal one
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(1.02 * seconds))
    check_options(300, 0.3, 0, 1, base)
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(0.98 * seconds))
    with pytest.raises(ParameterError, match="runs = 300 is too large"):
        check_options(300, 0.3, 0, 1, base)


def test_study_where_every_run_failed_writes_without_raw_warnings(base, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Empty histograms used to make matplotlib warn 'No artists with labels' on stderr."""
    import warnings

    from scanvib.studies.robustness import Robustness
    from scanvib.studies.robustness_report import summary, write_robustness

    table = np.full((4, len(COLUMNS)), np.nan)
    table[:, COLUMNS.index("run")] = np.arange(4)
    table[:, COLUMNS.index("sensor_seed")] = 1.0
    table[:, COLUMNS.index("diverged_at")] = 0.0  # all refused as unstable
    table[:, COLUMNS.index("stable")] = 0.0
    nominal = {"vib_rms": math.nan, "speed_error_final": math.nan, "speed_error_rms": math.nan,
               "growth": math.nan}  # fmt: skip
    study = Robustness(base, 0.3, 0, table, nominal)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        written = write_robustness(study, tmp_path / "r")
    assert all(p.exists() for p in written)
    assert summary(study)["diverged"] == 4
    assert "4 failed" in (tmp_path / "r" / "report.md").read_text(encoding="utf-8")


def test_progress_bar_counts_the_nominal_run_and_every_draw(
    base, capsys: pytest.CaptureFixture[str]
) -> None:  # type: ignore[no-untyped-def]
    run_robustness(base, runs=2, spread=0.1, seed=1, workers=1)
    assert capsys.readouterr().err == ""  # auto: stderr is not a terminal under pytest
    run_robustness(base, runs=2, spread=0.1, seed=1, workers=1, progress=True)
    err = capsys.readouterr().err
    assert "robustness:   0%|          | 0/3" in err
    assert ", nominal run]" in err and ", 2 runs on 1 thread]" in err
    said: list[str] = []
    run_robustness(base, runs=2, spread=0.1, seed=1, workers=1, progress=said.append)
    assert said == ["nominal run", "2 runs on 1 thread"]
    assert capsys.readouterr().err == ""


# --- issue 13: the draws go through the batch kernel ---------------------------------------


def test_batch_rows_equal_single_runs(base) -> None:  # type: ignore[no-untyped-def]
    """run_draws (simulate_many with the nominal design) gives the bits of one
    simulate_sampled(truth, design=design_discrete(nominal)) + compute_metrics per draw."""
    factors, seeds = draw(4, 0.3, 11)
    factors[3, 0] = 4.0  # b_t/m_t at 4 × the design: refused as an unstable sampled loop
    table = run_draws(base, factors, seeds, threads=2)
    for i in range(4):
        plant = dataclasses.replace(
            base.plant, **{r: getattr(base.plant, r) * factors[i, j] for j, r in enumerate(RATIOS)}
        )
        result, diverged_at = simulate_mismatched(
            base.with_values("sensors", seed=int(seeds[i])), plant
        )
        metrics = (
            metric_row(compute_metrics(result))
            if result is not None
            else np.full(len(METRIC_NAMES), math.nan)
        )
        expected = {"diverged_at": diverged_at} | dict(zip(METRIC_NAMES, metrics, strict=True))
        expected |= {r: getattr(plant, r) for r in RATIOS}
        row = dict(zip(COLUMNS, table[i], strict=True))
        for k, v in expected.items():
            assert row[k] == v or (math.isnan(row[k]) and math.isnan(v)), (i, k, row[k], v)
        for k, v in run_one(base, factors[i], int(seeds[i])).items():
            assert row[k] == v or (math.isnan(row[k]) and math.isnan(v)), (i, k, row[k], v)
    assert table[3, COLUMNS.index("diverged_at")] == 0.0  # the refused run
    assert np.all(np.isnan(table[:3, COLUMNS.index("diverged_at")]))


@pytest.mark.parametrize(
    ("duration", "window_start", "save_every", "dt", "rate"),
    [(1.5, 0.5, 1, 1e-4, 1000.0), (1.2345, 0.3, 3, 1e-4, 1000.0), (1.0, 0.25, 7, 3e-4, 750.0)],
)
def test_window_counts_and_head_rms_follow_the_trajectory(  # type: ignore[no-untyped-def]
    base, duration: float, window_start: float, save_every: int, dt: float, rate: float
) -> None:
    sim = {"duration": duration, "window_start": window_start, "save_every": save_every, "dt": dt}
    cfg = base.with_values("simulation", **sim).with_values("controller", sample_rate=rate)
    result = simulate(cfg)
    t, a = result.t, result["rel_acc"]
    in_window = t >= window_start
    # The last third of the window, t >= t_3; counted on the rows, not derived from the config.
    t_3 = window_start + (2.0 / 3.0) * (t[-1] - window_start)
    in_tail = t >= t_3
    counts = window_counts(cfg)
    assert counts == WindowCounts(int(in_window.sum()), int(in_tail.sum()))
    assert 0 < counts.tail < counts.window
    m = compute_metrics(result)
    head = head_rms(m["vib_rms"], m["vib_rms_tail"], counts)
    direct = math.sqrt(np.mean(a[in_window & ~in_tail] ** 2))
    assert head == pytest.approx(direct, rel=1e-12)
    assert m["vib_rms_tail"] == pytest.approx(math.sqrt(np.mean(a[in_tail] ** 2)), rel=1e-12)


def test_an_interrupt_keeps_the_chunks_that_finished(  # type: ignore[no-untyped-def]
    base, study, monkeypatch: pytest.MonkeyPatch
) -> None:
    import scanvib.studies.robustness as rob

    real, calls = rob.simulate_many, []

    def interrupted(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(rob, "simulate_many", interrupted)
    monkeypatch.setattr(rob, "CHUNK_PER_THREAD", 3)
    partial = run_robustness(base, runs=8, spread=0.3, seed=3, workers=1)
    assert partial.interrupted and partial.requested == 8 and len(partial.table) == 6
    np.testing.assert_array_equal(partial.table, study.table[:6])  # the same draws
    calls[:] = [1, 1]  # the next call, the first chunk, is interrupted
    with pytest.raises(KeyboardInterrupt):
        run_robustness(base, runs=8, spread=0.3, seed=3, workers=1)


def test_cli_writes_the_runs_that_finished_when_interrupted(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import scanvib.studies.robustness as rob

    real, calls = rob.simulate_many, []

    def interrupted(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(rob, "simulate_many", interrupted)
    monkeypatch.setattr(rob, "CHUNK_PER_THREAD", 1)
    out = tmp_path / "rob"
    argv = ("robustness", "--out", str(out), "--runs", "3", "--workers", "1", *SHORT_FLAGS)
    code, stdout, err = run(capsys, *argv)
    assert code == 130 and "interrupted: 1 of 3 runs finished" in err
    assert "stable: " in stdout and "/1 (" in stdout
    with open(out / "runs.csv", encoding="utf-8") as handle:
        assert len(list(csv.DictReader(handle))) == 1
    assert "**Interrupted**: 1 of 3 runs finished." in (out / "report.md").read_text("utf-8")
    assert json.loads((out / "params.json").read_text("utf-8"))["summary"]["interrupted"]
