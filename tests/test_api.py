"""The public API (``from scanvib import ...``) end to end, with Python values only.

Each result is checked against an expectation derived another way: the TOML
values against what the file says, the metrics against NumPy on the samples,
the poles against the eigenvalues of the closed-loop matrix and the roots of
Eq. (14), the analysis against the command line's JSON, a tuned design against
its own re-simulation, the C export against its sample rate and run length.
"""

from __future__ import annotations

import importlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

import scanvib
from scanvib import (
    PRESETS,
    Analysis,
    Config,
    ConfigError,
    ParameterError,
    ScanvibError,
    analyze,
    compute_metrics,
    export_c,
    load_config,
    simulate,
    simulate_many,
    tune,
)
from scanvib.cli import main
from scanvib.suite import suite_base

#: A short run keeps the simulations quick: 0.6 s, 1 ms step, scan window from 0.3 s.
SHORT = {"simulation.duration": 0.6, "simulation.dt": 1e-3, "simulation.window_start": 0.3}


def short(config: Config) -> Config:
    return config.with_values("simulation", duration=0.6, dt=1e-3, window_start=0.3)


# ---------------------------------------------------------------- the names


def test_every_public_name_resolves_to_the_object_of_its_room() -> None:
    rooms = {
        "simulate": "scanvib.sim.simulate",
        "simulate_many": "scanvib.sim.batch",
        "compute_metrics": "scanvib.sim.metrics",
        "SimulationResult": "scanvib.sim.results",
        "Controller": "scanvib.discrete.controller",
        "design_discrete": "scanvib.discrete.sampled",
        "analyze": "scanvib.analysis.report",
        "tune": "scanvib.tuning.tune",
        "design_config": "scanvib.tuning.design",
        "suite_base": "scanvib.suite",
        "load_suite": "scanvib.suite",
        "identify": "scanvib.identify.pipeline",
        "read_log": "scanvib.identify.logs",
        "export_c": "scanvib.export.c",
        "load_config": "scanvib.config.sources",
        "Config": "scanvib.config.params",
        "ScanvibError": "scanvib.errors",
    }
    for name in scanvib.__all__:
        assert getattr(scanvib, name) is not None, name
    for name, room in rooms.items():
        assert name in scanvib.__all__, name
        assert getattr(scanvib, name) is getattr(importlib.import_module(room), name), name
    errors = importlib.import_module("scanvib.errors")
    for name in errors.__all__:
        if isinstance(getattr(errors, name), type):
            assert name in scanvib.__all__ and issubclass(getattr(scanvib, name), ScanvibError)
    assert scanvib.__version__ == importlib.import_module("scanvib.version").__version__
    with pytest.raises(AttributeError):
        scanvib.no_such_name  # noqa: B018


def test_identify_is_the_function_even_after_its_room_is_imported() -> None:
    from scanvib.identify import logs  # the room of the same name
    from scanvib.identify.pipeline import identify

    assert logs.read_log is scanvib.read_log
    assert scanvib.identify is identify and callable(scanvib.identify)


# ---------------------------------------------------------------- configuration


def test_load_config_reads_a_toml_file_under_overrides(tmp_path: Path) -> None:
    path = tmp_path / "design.toml"
    path.write_text("[controller]\nbeta = 120.0\nalpha = 30.0\n\n[simulation]\nduration = 2.0\n")
    config = load_config(path, overrides={"controller.alpha": 45})
    assert config.controller.beta == 120.0  # from the file
    assert config.controller.alpha == 45.0  # the override wins
    assert config.simulation.duration == 2.0
    assert config.plant == PRESETS["paper"].plant  # the rest is the preset
    nested = load_config(path, overrides={"controller": {"alpha": 45}})
    assert nested == config == load_config(path, overrides=["controller.alpha=45"])
    mems = load_config(preset="mems")
    assert mems == PRESETS["mems"]


@pytest.mark.parametrize(
    ("text", "overrides", "field"),
    [
        ("[controller]\nbeta = -5.0\n", {}, "controller.beta"),
        ("[controller]\npassive_input = 3.0\n", {}, "controller.passive_input"),  # no effect
        ("", {"sensors.head_acc_bias": 0.5}, "sensors.head_acc_bias"),  # no effect
        ("[controller]\ngamma = 1.0\n", {}, "controller.gamma"),
        ("", {"controller.beta": "fast"}, "controller.beta"),
    ],
)
def test_load_config_errors_name_the_field(
    tmp_path: Path, text: str, overrides: dict[str, object], field: str
) -> None:
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(ScanvibError) as info:
        load_config(path, overrides=overrides)
    message = str(info.value)
    assert field in message and "--" not in message and "\n" not in message, message


def test_load_config_refuses_a_string_as_overrides() -> None:
    with pytest.raises(ConfigError, match="overrides"):
        load_config(overrides="controller.beta=10")  # type: ignore[arg-type]


# ---------------------------------------------------------------- simulation


def test_simulate_and_metrics_agree_with_numpy_on_the_samples() -> None:
    config = load_config(overrides=SHORT)
    result = simulate(config)
    metrics = compute_metrics(result)
    window = result.t >= config.simulation.window_start
    rel_acc = result["rel_acc"][window]
    assert metrics["vib_rms"] == pytest.approx(math.sqrt(np.mean(rel_acc**2)), rel=1e-12)
    assert metrics["vib_peak"] == pytest.approx(np.max(np.abs(rel_acc)), rel=1e-12)
    assert metrics["u_max"] == pytest.approx(np.max(np.abs(result["u"])), rel=1e-12)
    speed = config.reference.speed
    assert metrics["speed_error_final"] == pytest.approx(result["drive_vel"][-1] - speed, abs=1e-15)
    # The batch kernel gives the same metrics for the same run.
    batch = simulate_many([config, config.with_values("controller", beta=80.0)])
    assert batch.run_metrics(0) == metrics


# ---------------------------------------------------------------- analysis


def test_analyze_poles_are_the_eigenvalues_and_gs_the_roots_of_eq14() -> None:
    from scanvib.model.linear import closed_loop_model

    config = PRESETS["paper"]
    a = analyze(config)
    assert isinstance(a, Analysis)
    poles = np.sort_complex(np.array([p.value for p in a.poles]))
    eig = np.sort_complex(np.linalg.eigvals(closed_loop_model(config).A))
    np.testing.assert_allclose(poles, eig, rtol=1e-9)
    assert a.stable == bool(np.max(eig.real) < 0) and a.max_real_part == pytest.approx(
        np.max(eig.real), rel=1e-9
    )
    # G_s of Eq. (14) from Table 2 (k_s/m_s = 2518, c_s/m_s = 1.88) and α = 60, T = 0.1.
    ks, cs, alpha, T = 2518.0, 1.88, 60.0, 0.1
    quartic = [
        1.0,
        cs + alpha + 2 / T,
        ks + 2 * cs / T + 1 / T**2,
        2 * ks / T + cs / T**2,
        ks / T**2,
    ]
    np.testing.assert_allclose(
        np.sort_complex(a.gs_poles), np.sort_complex(np.roots(quartic)), rtol=1e-9
    )
    # Every real part negative ⇔ the Routh-Hurwitz conditions hold.
    assert a.gs_stable == bool(np.max(np.roots(quartic).real) < 0)


def test_analyze_to_dict_is_the_json_of_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "design.toml"
    path.write_text("[controller]\nbeta = 120.0\nT = 0.05\n")
    config = load_config(path)
    q_z = np.diag([1.0, 2.0, 3.0, 4.0])
    expected = analyze(config, beta_range=(1.0, 1e4), Q_beta=2.0, Q_z=q_z).to_dict()
    argv = ["analyze", "--config", str(path), "--beta-range", "1:1e4", "--q-beta", "2"]
    assert main([*argv, "--q-z", "1,2,3,4"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["parameters"]["controller"]["beta"] == 120.0
    for key, value in expected.items():
        assert json.dumps(printed[key], sort_keys=True) == json.dumps(
            json.loads(json.dumps(value, default=str)), sort_keys=True
        ), key
    assert set(printed) == {"scanvib_version", "parameters", *expected}


def test_analyze_refuses_bad_inputs_naming_them() -> None:
    for kwargs, name in (
        ({"Q_beta": -1.0}, "Q_beta"),
        ({"Q_z": np.eye(3)}, "Q_z"),
        ({"beta_range": (10.0, 1.0)}, "beta range"),
    ):
        with pytest.raises(ParameterError, match=name) as info:
            analyze(PRESETS["paper"], **kwargs)  # type: ignore[arg-type]
        assert "--" not in str(info.value)


def test_analysis_plots_itself() -> None:
    plt = pytest.importorskip("matplotlib.pyplot")
    a = analyze(PRESETS["paper"])
    ax = a.plot()
    x, y = ax.get_lines()[0].get_data()
    np.testing.assert_array_equal(x + 1j * y, [p.value for p in a.poles])
    plt.close(ax.figure)


# ---------------------------------------------------------------- design search


def short_suite() -> Config:
    """The suite's base rig (mems, 1 kHz, |u| <= 0.3) on 1.5 s scans scored from 0.5 s."""
    return suite_base().with_values("simulation", duration=1.5, window_start=0.5)


def test_tune_with_python_values_writes_nothing_and_meets_its_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    base = short_suite()
    soft = {"plant.ks_ms": 0.8 * base.plant.ks_ms}
    u_limit = base.actuator.u_max  # 0.3: the rig's saturation, the limit must hold as run
    result = tune(
        base, scenarios=["flat"], seeds=1, u_max=u_limit, perturb=[soft],
        ranges={"controller.beta": (20.0, 300.0)}, starts=2, maxiter=0, confirm=0,
    )  # fmt: skip
    assert list(tmp_path.iterdir()) == []  # the library writes no file
    best = result.best
    assert best.feasible and result.evaluations == len(result.candidates) == 3  # start + 2
    assert best.objective == min(e.objective for e in result.candidates)
    assert result.start.objective >= best.objective
    alpha, beta, T = best.values
    assert 20.0 <= beta <= 300.0
    assert result.config == base.with_values("controller", kind="paper", alpha=alpha, beta=beta,
                                             T=T)  # fmt: skip
    # Re-simulated alone on the scenario (flat: the base rig; seed 0 = sensors 1000, plate
    # 2000), on both plants, with the passive input of the same runs as the reference.
    run = result.config.with_values("sensors", seed=1000).with_values("surface", seed=2000)
    plants = [run, run.with_values("plant", ks_ms=soft["plant.ks_ms"])]
    m = [compute_metrics(simulate(c)) for c in plants]
    passive = [
        compute_metrics(simulate(c.with_values("controller", kind="passive", passive_input=None)))
        for c in plants
    ]
    db = [20.0 * math.log10(a["vib_rms"] / p["vib_rms"]) for a, p in zip(m, passive, strict=True)]
    flat = best.metrics["flat"]
    assert all(x["u_max"] <= u_limit for x in m)  # the design keeps its limit
    assert flat["u_max"] == max(x["u_max"] for x in m)
    assert flat["vib_rms"] == pytest.approx(max(x["vib_rms"] for x in m), rel=1e-9)
    assert best.per_scenario["flat"] == pytest.approx(max(db), rel=1e-9, abs=1e-9)
    # The objective, by the formula of scanvib.tuning.suite_objective on these metrics.
    speed = max(x["speed_error_rms"] for x in m) / (0.02 * base.reference.speed)
    cycles = float(np.mean([float(x["limit_cycle"]) > 0.5 for x in m]))
    penalty = 10.0 * max(0.0, max(db) - 1.0) + 10.0 * cycles + 10.0 * max(0.0, speed - 1.0)
    assert best.penalty == pytest.approx(penalty, rel=1e-9, abs=1e-9)
    assert best.objective == pytest.approx(max(db) + penalty, rel=1e-9, abs=1e-9)
    (tmp_path / "design.toml").write_text(result.to_toml())
    assert load_config(tmp_path / "design.toml") == result.config


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"u_max": -1.0}, "u_max = -1.0 is out of range; allowed: a number > 0"),
        ({"speed_error": 0.0}, "speed_error = 0.0 is out of range"),
        ({"pole_rate": math.inf}, "pole_rate = inf is out of range"),
        ({"u_max": "1"}, "u_max = '1' is invalid"),
        ({"starts": -1}, "starts = -1 is out of range"),
        ({"starts": 100000}, "starts = 100000 is out of range; allowed: 0 to 1000"),
        ({"maxiter": 3}, "maxiter = 3 is out of range"),
        ({"family": "pid"}, "family = 'pid' is invalid; allowed: paper, rig"),
        ({"scenarios": ["nope"]}, "scenario 'nope' is unknown"),
        ({"ranges": {"alpha": (0.0, 1.0)}}, "ranges key 'alpha' is invalid"),
        ({"ranges": {"controller.T": "0.1:1"}}, "ranges['controller.T'] = '0.1:1' is invalid"),
        ({"ranges": {"controller.T": (0.5, 0.1)}}, "ranges['controller.T'] = 0.5:0.1 is invalid"),
        ({"perturb": ["plant.d=1"]}, "perturb[0] = 'plant.d=1' is invalid"),
        ({"perturb": [{"controller.beta": 5.0}]}, "perturb[0] key controller.beta is not a plant"),
        ({"perturb": [{"plant.ks_ms": -3.0}]}, "plant.ks_ms = -3.0 is out of range"),
        ({"maxiter": 1000000000}, "maxiter 1000000000, starts 8, seeds 4) is too large"),
    ],
)
def test_tune_refuses_bad_inputs_naming_the_argument_before_any_run(
    monkeypatch: pytest.MonkeyPatch, kwargs: dict[str, object], message: str
) -> None:
    import scanvib.tuning.suite_objective as objective

    def refuse(*args, **kw):  # type: ignore[no-untyped-def]
        raise AssertionError("a design was simulated before the inputs were checked")

    monkeypatch.setattr(objective, "simulate_many", refuse)
    with pytest.raises(ScanvibError) as info:
        tune(short_suite(), **kwargs)  # type: ignore[arg-type]
    text = str(info.value)
    assert text.startswith(message) or message in text, text
    assert "--" not in text and "\n" not in text, text


# ---------------------------------------------------------------- C export


def test_export_c_takes_a_float_rate_and_writes_the_run(tmp_path: Path) -> None:
    config = PRESETS["mems"].with_values("simulation", duration=0.5, window_start=0.2)
    files, vectors = export_c(config, tmp_path / "ctrl", sample_rate=800.0, precision="float32")
    names = {f.name for f in files}
    assert names == {"scanvib_ctrl.h", "scanvib_ctrl.c", "test_vectors.c", "vectors.csv",
                     "README.md", "manifest.json"}  # fmt: skip
    assert all(f.parent == tmp_path / "ctrl" and f.stat().st_size > 0 for f in files)
    header = (tmp_path / "ctrl" / "scanvib_ctrl.h").read_text()
    assert "#define SCANVIB_CTRL_SAMPLE_RATE_HZ 800.0" in header
    assert "typedef float scanvib_real;" in header
    assert vectors.summary["samples"] == round(0.5 * 800.0)  # one vector per sample
    manifest = json.loads((tmp_path / "ctrl" / "manifest.json").read_text())
    assert manifest["sample_rate_hz"] == 800.0 and manifest["precision"] == "float32"


@pytest.mark.parametrize(
    ("rate", "message"),
    [
        ("1000", "controller.sample_rate = '1000' is invalid"),  # text is the CLI's to parse
        (-1.0, "controller.sample_rate = -1.0 is out of range"),
        (math.nan, "controller.sample_rate = nan is out of range"),
    ],
)
def test_export_c_refuses_a_bad_rate_before_writing(
    tmp_path: Path, rate: object, message: str
) -> None:
    with pytest.raises(ParameterError, match=message.replace("(", r"\(")):
        export_c(PRESETS["mems"], tmp_path / "ctrl", sample_rate=rate)  # type: ignore[arg-type]
    assert not (tmp_path / "ctrl").exists()
