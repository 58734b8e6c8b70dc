"""Section 5 in simulation (`scanvib experiment`): the study and its command.

Expected values are derived here from Table 2 and from the simulated
trajectories with numpy, not taken from scanvib.studies.experiment.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from cli_run import run
from scanvib.cli import build_parser
from scanvib.cli.common import config_from_args
from scanvib.config.sources import build
from scanvib.rig.surface import disturbance_table
from scanvib.sim.metrics import METRIC_NAMES, NONE_WHEN_NAN, compute_metrics
from scanvib.sim.results import SimulationResult
from scanvib.studies.experiment import (
    EXPERIMENT_DEFAULTS,
    PAIRS,
    run_experiment,
)

SHORT = {"simulation": {"duration": 2.0, "window_start": 0.5}}
SHORT_FLAGS = ("--duration", "2", "--set", "simulation.window_start=0.5", "--seeds", "2")
FILES = (
    "fig6a.png",
    "fig6b.png",
    "fig7a.png",
    "fig7b.png",
    "fig7_ideal.png",
    "metrics.csv",
    "seeds.csv",
    "params.json",
    "report.md",
)


@pytest.fixture(scope="module")
def exp():  # type: ignore[no-untyped-def]
    base = build("mems", None, SHORT, [], EXPERIMENT_DEFAULTS)
    return run_experiment(base, seeds=2)


def window_rms(result) -> float:  # type: ignore[no-untyped-def]
    w = result.t >= result.config.simulation.window_start
    return float(np.sqrt(np.mean(result["rel_acc"][w] ** 2)))


def test_base_is_the_section_5_setup(exp) -> None:  # type: ignore[no-untyped-def]
    b = exp.base
    assert b.reference.speed == 0.06  # V_d of Section 5
    assert b.controller.sample_rate == 1000.0 and b.sensors.enabled  # preset mems
    assert b.surface.profile != "none"  # uneven plate
    assert math.isfinite(b.actuator.u_max)  # saturation
    assert b.simulation.duration == 2.0  # the caller's value wins over the default


def test_short_study_gives_finite_metrics(exp) -> None:  # type: ignore[no-untyped-def]
    for run_ in exp.runs:
        m = exp.metrics[run_.name]
        for key, value in m.items():
            if key in (*NONE_WHEN_NAN, "reduction_db") and value is None:
                continue
            assert value is not None and math.isfinite(value), (run_.name, key, value)
    assert len(exp.seeds) == 2
    assert all(math.isfinite(v) for row in exp.seeds for v in row.values())


def by_definition(result: SimulationResult) -> dict[str, float]:
    """The metrics of a run from their definitions (scanvib.sim.metrics, extra_metrics)."""
    cfg = result.config
    t, u, vel, acc = result.t, result["u"], result["drive_vel"], result["rel_acc"]
    start, end, speed = cfg.simulation.window_start, t[-1], cfg.reference.speed
    w = t >= start
    tail = t >= start + (2.0 / 3.0) * (end - start)
    err = vel - result["ref_vel"]
    line = np.polyfit(t[w], result["rel_pos"][w], 1)
    return {
        "vib_rms": np.sqrt(np.mean(acc[w] ** 2)),
        "vib_peak": np.max(np.abs(acc[w])),
        "vib_rms_tail": np.sqrt(np.mean(acc[tail] ** 2)),
        "rel_pos_pp_detrended": np.ptp(result["rel_pos"][w] - np.polyval(line, t[w])),
        "speed_error_final": vel[-1] - speed,
        "speed_error_max": np.max(np.abs(err)),
        "speed_error_rms": np.sqrt(np.mean(err[w] ** 2)),
        "u_max": np.max(np.abs(u)),
        "u_energy": np.trapezoid(u**2, t),
        "u_std": np.std(u[w]),
        "saturated_fraction": np.mean(np.abs(u) >= cfg.actuator.u_max),
        "speed_error_mean": np.mean(vel[w]) - speed,
        "speed_std": np.std(vel[w]),
    }


def test_reported_metrics_follow_their_definitions(exp) -> None:  # type: ignore[no-untyped-def]
    for run_ in exp.runs:
        expected = by_definition(exp.results[run_.name])
        for key, value in expected.items():
            reported = exp.metrics[run_.name][key]
            assert reported == pytest.approx(value, rel=1e-9, abs=1e-15), (run_.name, key)
    # the scan window holds a vibration the passive head does feel on the plate
    assert exp.metrics["passive"]["vib_rms"] > 1e-3
    assert exp.metrics["controlled"]["saturated_fraction"] > 0.0  # u_max = 0.3 acts


def test_runs_are_what_their_names_say(exp) -> None:  # type: ignore[no-untyped-def]
    """Each run rebuilt from the base as the module docstring describes it, through simulate."""
    from scanvib.sim.simulate import simulate

    b = exp.base
    ideal = {"enabled": False}  # perfect readings (the stuck check is then off too)
    configs = {
        "controlled": b.with_values("controller", kind="paper"),
        "passive": b.with_values("controller", kind="passive"),
        "controlled_ideal": b.with_values("sensors", **ideal),
        "passive_ideal": b.with_values("sensors", **ideal).with_values(
            "controller", kind="passive"
        ),
        "controlled_unsaturated": b.with_values("actuator", u_max=math.inf),
        "controlled_flat": b.with_values("surface", profile="none"),
        "passive_flat": b.with_values("surface", profile="none").with_values(
            "controller", kind="passive"
        ),
    }
    assert set(configs) == set(exp.results)
    for name, config in configs.items():
        np.testing.assert_array_equal(simulate(config).data, exp.results[name].data, name)


def test_seed_spread_rows_are_consistent_and_reproducible(exp) -> None:  # type: ignore[no-untyped-def]
    b = exp.base
    for k, row in enumerate(exp.seeds):
        assert (row["surface_seed"], row["sensor_seed"]) == (b.surface.seed + k, b.sensors.seed + k)
        vp, vc, vi = row["vib_passive"], row["vib_controlled"], row["vib_controlled_ideal"]
        assert row["db_mems"] == pytest.approx(20.0 * math.log10(vp / vc), rel=1e-12)
        assert row["db_ideal"] == pytest.approx(20.0 * math.log10(vp / vi), rel=1e-12)
    first = exp.seeds[0]
    for key, name in (("vib_passive", "passive"), ("vib_controlled", "controlled"),
                      ("vib_controlled_ideal", "controlled_ideal")):  # fmt: skip
        assert first[key] == exp.metrics[name]["vib_rms"], key
    # another plate and sensor seed changes every vibration figure ...
    for key in ("vib_passive", "vib_controlled", "vib_controlled_ideal"):
        assert abs(exp.seeds[1][key] / first[key] - 1.0) > 1e-6, key
    # ... the same seeds reproduce them, and plate k is the base with its seeds + k
    again = run_experiment(b, seeds=2)
    assert again.seeds == exp.seeds and again.metrics == exp.metrics
    shifted = b.with_values("surface", seed=b.surface.seed + 1)
    shifted = shifted.with_values("sensors", seed=b.sensors.seed + 1)
    assert run_experiment(shifted, seeds=1).seeds == [exp.seeds[1]]


def test_passive_input_is_the_velocity_matched_input(exp) -> None:  # type: ignore[no-untyped-def]
    # Table 2: c_t/m_t = b_t/m_t = 0.55, so (c_t/b_t)·V_d = V_d = 0.06.
    expected = 0.55 / 0.55 * 0.06
    for name in ("passive", "passive_ideal", "passive_flat"):
        u = exp.results[name]["u"]
        assert exp.results[name].config.controller.kind == "passive"
        np.testing.assert_array_equal(u, np.full(u.shape, expected))
    assert np.std(exp.results["controlled"]["u"]) > 1e-3  # the controlled input moves


def test_controlled_and_passive_see_the_same_plate_and_sensors(exp) -> None:  # type: ignore[no-untyped-def]
    c, p = exp.results["controlled"].config, exp.results["passive"].config
    assert c.surface == p.surface and c.sensors.seed == p.sensors.seed
    table_c, table_p = disturbance_table(c.surface), disturbance_table(p.surface)
    np.testing.assert_array_equal(table_c.accel, table_p.accel)
    assert np.std(table_c.accel) > 0.0  # the plate is uneven
    # the plate does act on the passive head: flat and uneven runs differ
    assert window_rms(exp.results["passive"]) != window_rms(exp.results["passive_flat"])


def test_reduction_db_is_recomputed_from_the_trajectories(exp) -> None:  # type: ignore[no-untyped-def]
    for _, ctrl, pas in PAIRS:
        rms_c, rms_p = window_rms(exp.results[ctrl]), window_rms(exp.results[pas])
        assert exp.metrics[ctrl]["vib_rms"] == pytest.approx(rms_c, rel=1e-12)
        assert exp.metrics[ctrl]["reduction_db"] == pytest.approx(
            20.0 * math.log10(rms_p / rms_c), rel=1e-12, abs=1e-12
        )
    first = exp.seeds[0]
    rms_c, rms_p = window_rms(exp.results["controlled"]), window_rms(exp.results["passive"])
    assert first["db_mems"] == pytest.approx(20.0 * math.log10(rms_p / rms_c), rel=1e-12)


def test_ideal_runs_use_perfect_sensors(exp) -> None:  # type: ignore[no-untyped-def]
    s = exp.results["controlled_ideal"].config.sensors
    assert not s.enabled and s.drive_acc_bias == 0.0 and s.head_acc_bias == 0.0
    assert exp.results["controlled_ideal"].config.controller.stuck_samples == 0
    # perfect readings: no sensor noise in u, so the input is smoother than with MEMS
    assert exp.metrics["controlled_ideal"]["u_std"] < exp.metrics["controlled"]["u_std"]


def test_layering_preset_defaults_file_flags_set(tmp_path: Path) -> None:
    toml = tmp_path / "rig.toml"
    toml.write_text("[reference]\nspeed = 0.07\n[surface]\nrms = 5e-6\n", encoding="utf-8")
    parse = build_parser().parse_args
    cfg = config_from_args(parse(["experiment", "--out", "x"]), EXPERIMENT_DEFAULTS)
    assert cfg.reference.speed == 0.06 and cfg.controller.sample_rate == 1000.0
    args = parse(["experiment", "--out", "x", "--config", str(toml)])
    cfg = config_from_args(args, EXPERIMENT_DEFAULTS)
    assert cfg.reference.speed == 0.07 and cfg.surface.rms == 5e-6  # file beats defaults
    args = parse(["experiment", "--out", "x", "--config", str(toml), "--speed", "0.08"])
    cfg = config_from_args(args, EXPERIMENT_DEFAULTS)
    assert cfg.reference.speed == 0.08  # flag beats file
    args = parse(["experiment", "--out", "x", "--speed", "0.08", "--set", "reference.speed=0.09"])
    assert config_from_args(args, EXPERIMENT_DEFAULTS).reference.speed == 0.09


def test_cli_writes_every_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "exp"
    code, stdout, _ = run(capsys, "experiment", "--out", str(out), *SHORT_FLAGS)
    assert code == 0
    for name in FILES:
        assert (out / name).stat().st_size > 0, name
    assert not list(out.glob(".*.tmp"))
    params = json.loads((out / "params.json").read_text(encoding="utf-8"))
    assert params["scanvib_version"]
    assert params["parameters"]["reference"]["speed"] == 0.06
    assert params["parameters"]["simulation"]["duration"] == 2.0
    assert set(params["runs"]) >= {"controlled", "passive", "controlled_ideal", "passive_ideal"}
    with open(out / "metrics.csv", encoding="utf-8") as handle:
        rows = {r["run"]: r for r in csv.DictReader(handle)}
    vc, vp = float(rows["controlled"]["vib_rms"]), float(rows["passive"]["vib_rms"])
    db = float(rows["controlled"]["reduction_db"])
    assert db == pytest.approx(20.0 * math.log10(vp / vc), rel=1e-12, abs=1e-12)
    assert f"{db:+.2f}" in (out / "report.md").read_text(encoding="utf-8")
    assert f"{db:+.2f} dB" in stdout


@pytest.mark.parametrize(
    "flags",
    [("--speed", "-1"), ("--seeds", "0"), ("--seeds", "x"), ("--set", "surface.rms=-1e-6")],
)
def test_cli_bad_input_is_one_line_and_writes_nothing(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, flags: tuple[str, ...]
) -> None:
    out = tmp_path / "never"
    code, stdout, err = run(capsys, "experiment", "--out", str(out), *flags)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("scanvib"), err
    assert stdout == ""
    assert not out.exists()


def test_cli_continuous_preset_is_rejected(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "never"
    # The defaults sample any preset at 1 kHz (the suite's base rig); a continuous one is refused.
    code, _, err = run(capsys, "experiment", "--out", str(out), "--preset", "paper",
                       "--set", "controller.sample_rate=0")  # fmt: skip
    assert code == 2 and err.count("\n") == 1 and "sample_rate" in err
    assert not out.exists()


def test_other_commands_keep_their_preset() -> None:
    # the experiment's preset default must not leak into the other commands
    assert build_parser().parse_args(["config"]).preset == "paper"
    assert build_parser().parse_args(["experiment", "--out", "x"]).preset == "mems"


# --- issue 11: settings the experiment sets, sizes checked before any run -----------------


def _short_base():  # type: ignore[no-untyped-def]
    return build("mems", None, SHORT, [], EXPERIMENT_DEFAULTS)


def _runs_of(base) -> list:  # type: ignore[no-untyped-def]
    from scanvib.config.effect import effective_dict
    from scanvib.studies.experiment import experiment_runs

    return [(r.name, effective_dict(r.config)) for r in experiment_runs(base)]


def test_study_sets_keys_have_no_effect_on_any_run() -> None:
    from scanvib.studies.experiment import STUDY_SETS

    assert frozenset({"controller.kind"}) == STUDY_SETS
    base = _short_base()
    assert _runs_of(base.with_values("controller", kind="passive")) == _runs_of(base)


@pytest.mark.parametrize(
    ("section", "name", "value"),
    [("actuator", "u_max", 0.5), ("surface", "seed", 7), ("sensors", "seed", 7),
     ("controller", "beta", 99.0)],
)  # fmt: skip
def test_other_keys_reach_the_runs(section: str, name: str, value: object) -> None:
    base = _short_base()
    assert _runs_of(base.with_values(section, **{name: value})) != _runs_of(base)


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (("--seeds", "1000000000"), "seeds = 1000000000"),
        (("--duration", "1e7"), "simulation.duration = 1e+07 s"),
    ],
)
def test_oversized_experiment_is_refused_before_any_run(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    flags: tuple[str, ...],
    named: str,
) -> None:
    import scanvib.studies.experiment as experiment_module

    def refuse(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("a run started before the size check")

    monkeypatch.setattr(experiment_module, "simulate", refuse)
    monkeypatch.setattr(experiment_module, "simulate_many", refuse)
    out = tmp_path / "never"
    code, stdout, err = run(capsys, "experiment", "--out", str(out), *flags)
    assert code == 2 and stdout == ""
    assert err.count("\n") == 1 and named in err and "too large" in err, err
    assert not out.exists()


def test_experiment_cost_counts_three_runs_a_further_plate(monkeypatch: pytest.MonkeyPatch) -> None:
    from scanvib.errors import ParameterError
    from scanvib.sim.budget import run_cost
    from scanvib.studies.experiment import check_options, experiment_runs

    base = _short_base()
    each = [run_cost(r.config)[1] for r in experiment_runs(base)]
    seconds = sum(each) + 9 * sum(each[:3])  # 10 plates
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(1.02 * seconds))
    check_options(base, 10)
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", str(0.98 * seconds))
    with pytest.raises(ParameterError, match="seeds = 10"):
        check_options(base, 10)


def test_progress_bar_counts_the_runs_and_the_seed_spread(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import scanvib.studies.experiment as study_module
    from scanvib.model.loop import COLUMNS
    from scanvib.sim.batch import BatchResult

    base = build("mems", None, SHORT, [], EXPERIMENT_DEFAULTS)
    runs = study_module.experiment_runs(base)
    spread_runs: list[object] = []

    def fake(configs, keep_trajectories=False):  # type: ignore[no-untyped-def]
        n = len(configs)  # nothing is simulated: every metric 1, one row of zeros
        if not keep_trajectories:
            spread_runs.extend(configs)
        rows = [np.zeros((1, len(COLUMNS)))] * n if keep_trajectories else None
        return BatchResult(np.ones((n, len(METRIC_NAMES))), np.full(n, math.nan), rows)

    monkeypatch.setattr(study_module, "simulate_many", fake)
    monkeypatch.setattr(study_module, "extra_metrics", lambda r: {})
    monkeypatch.setattr(study_module, "PLATES_PER_CHUNK", 1)
    run_experiment(base, seeds=3)
    assert capsys.readouterr().err == ""  # auto: not a terminal
    run_experiment(base, seeds=3, progress=True)
    total = len(runs) + 3 * 2  # three runs on each of the two further plates
    err = capsys.readouterr().err
    assert f"experiment:   0%|          | 0/{total}" in err
    assert f", {len(runs)} main runs]" in err and "plates 3–3 of 3]" in err
    said: list[str] = []
    run_experiment(base, seeds=3, progress=said.append)
    assert said == [f"{len(runs)} main runs"] + [
        f"seed spread: plates {k}–{k} of 3" for k in (2, 3)
    ]
    assert len(spread_runs) == 3 * 6


# --- issue 13: the runs go through the batch kernel ---------------------------------------


def test_batch_runs_equal_single_runs(exp) -> None:  # type: ignore[no-untyped-def]
    """The main runs and the seed spread (simulate_many) equal simulate() + compute_metrics."""
    from scanvib.sim.simulate import simulate
    from scanvib.studies.experiment import experiment_runs, extra_metrics

    for name in ("controlled", "passive_flat"):
        run_ = next(r for r in exp.runs if r.name == name)
        single = simulate(run_.config)
        np.testing.assert_array_equal(exp.results[name].data, single.data)
        expected = compute_metrics(single) | extra_metrics(single)
        assert {k: exp.metrics[name][k] for k in expected} == expected
    plate = exp.base.with_values("surface", seed=exp.base.surface.seed + 1)
    plate = plate.with_values("sensors", seed=exp.base.sensors.seed + 1)
    row = exp.seeds[1]
    for key, run_ in zip(("vib_controlled", "vib_passive", "vib_controlled_ideal"),
                         experiment_runs(plate)[:3], strict=True):  # fmt: skip
        assert row[key] == compute_metrics(simulate(run_.config))["vib_rms"], key
