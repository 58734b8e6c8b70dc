"""Identification (issue 7): accuracy on synthetic MEMS logs, round trip, refusals, report.

The accuracy requirement: logs made by the simulator with the ``mems``
sensors (noise, ±0.49 m/s² offsets, ±3 % scale errors, LSB, range) while
playing a ``testplan`` input, from plant parameters other than the paper's,
come back with k_s/m_s within 2 %, c_s/m_s within 15 %, b_t/m_t and c_t/m_t
within 5 %, and d within 20 % -- judged as |d̂ - d| ≤ 0.2·max(d, D_FLOOR):
below D_FLOOR = 0.1 m/s² the tolerance stays at 0.02 m/s² absolute. A dead
zone that small shifts the head's acceleration by at most 0.02 m/s², a sixth
of the per-sample noise of these accelerometers (σ ≈ 0.12 m/s² on x̃̈_s) and
1e-3 of their range, so no relative tolerance is meaningful there.

The draws are a seeded Latin hypercube over k_s/m_s 500-10000 (log),
c_s/m_s 0.5-20 (log), d 0-2, b_t/m_t and c_t/m_t 0.2-2 (log), so every fifth
of each range is visited once; one more case has no dead zone at all. The
test plan is built from a rough guess of the drive (±20 %), as on a rig.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from scanvib.cli import main
from scanvib.config.params import PRESETS, Config
from scanvib.identify.base import Z95, IdentifyError
from scanvib.identify.drive import fit_drive
from scanvib.identify.logs import Log, log_from_samples, read_log, write_log
from scanvib.identify.pipeline import Identification, identify
from scanvib.identify.report import params_toml, write_report
from scanvib.identify.testplan import TestPlan, make_plan
from scanvib.sim.openloop import play

D_FLOOR = 0.1
TOLERANCE = {"bt_mt": 0.05, "ct_mt": 0.05, "ks_ms": 0.02, "cs_ms": 0.15}


def draws(n: int = 5, seed: int = 7) -> list[tuple[dict[str, float], np.ndarray]]:
    """A seeded Latin hypercube of plants, and a ±20 % guess factor of (b_t/m_t, c_t/m_t)."""
    rng = np.random.default_rng(seed)

    def strata(lo: float, hi: float, log: bool) -> np.ndarray:
        u = (rng.permutation(n) + rng.uniform(size=n)) / n
        return np.exp(np.log(lo) + u * np.log(hi / lo)) if log else lo + u * (hi - lo)

    cols = {"ks_ms": strata(500, 10000, True), "cs_ms": strata(0.5, 20, True),
            "d": strata(0.0, 2.0, False), "bt_mt": strata(0.2, 2, True),
            "ct_mt": strata(0.2, 2, True)}  # fmt: skip
    guess = rng.uniform(0.8, 1.2, size=(n, 2))
    return [({k: float(v[i]) for k, v in cols.items()}, guess[i]) for i in range(n)]


CASES = [*draws(), ({"ks_ms": 1800.0, "cs_ms": 1.0, "d": 0.0, "bt_mt": 0.7, "ct_mt": 0.9},
                    np.array([1.1, 0.85]))]  # fmt: skip


def rig(plant: dict[str, float], seed: int) -> Config:
    """The simulated rig: the mems preset with this plant and sensor seed."""
    return PRESETS["mems"].with_values("plant", **plant).with_values("sensors", seed=seed)


def plan_for(plant: dict[str, float], guess: np.ndarray, duration: float = 30.0) -> TestPlan:
    rough = PRESETS["mems"].with_values(
        "plant", bt_mt=plant["bt_mt"] * guess[0], ct_mt=plant["ct_mt"] * guess[1]
    )
    return make_plan(rough, u_max=3.0 / rough.plant.bt_mt, speed_max=0.1, duration=duration)


def synthetic_log(plant: dict[str, float], guess: np.ndarray, seed: int,
                  duration: float = 30.0) -> Log:  # fmt: skip
    plan = plan_for(plant, guess, duration)
    return log_from_samples(play(rig(plant, seed), plan.t, plan.u).samples)


def check(estimates: dict[str, float], truth: dict[str, float]) -> list[str]:
    """The requirement's failures (empty: all within tolerance)."""
    bad = []
    for name, tol in TOLERANCE.items():
        if abs(estimates[name] / truth[name] - 1.0) > tol:
            bad.append(f"{name}: {estimates[name]:.5g} vs {truth[name]:.5g} (tol {tol:.0%})")
    if abs(estimates["d"] - truth["d"]) > 0.2 * max(truth["d"], D_FLOOR):
        bad.append(f"d: {estimates['d']:.4g} vs {truth['d']:.4g}")
    return bad


@pytest.mark.parametrize("case", range(len(CASES)))
def test_accuracy_on_mems_logs(case: int, tmp_path: Path) -> None:
    plant, guess = CASES[case]
    assert plant["ks_ms"] != 2518.0  # never the paper's plant
    path = tmp_path / "rig.csv"
    write_log(path, synthetic_log(plant, guess, seed=100 + case))
    result = identify([read_log(path)], PRESETS["paper"])
    found = {n: e.value for n, e in result.estimates.items()}
    errors = {n: f"{100 * (found[n] / plant[n] - 1):+.2f}%" if plant[n] else f"{found[n]:.3g}"
              for n in found}  # fmt: skip
    print(f"case {case}: truth {plant}\n  estimate {found}\n  error {errors}")
    assert not check(found, plant)
    fit = result.fit
    assert fit.rms < 1.1 * fit.sigma_rel  # the residual is the sensor noise
    # The head accelerometer's gain γ = 1 + s_head (the preset's scale error, -3 %). A 95 %
    # interval misses now and then, and test_coverage judges its rate over many draws; here one
    # case is held to its interval widened to the 1 - 1e-4 level, which it misses by chance with
    # probability 1e-4.
    truth = 1.0 + PRESETS["mems"].sensors.head_acc_scale
    widened = fit.gain.half_width * float(stats.norm.ppf(1.0 - 0.5e-4)) / Z95
    assert abs(fit.gain.value - truth) <= widened, (fit.gain, truth)
    assert result.drive.delay == 0


def test_round_trip_identify_simulate_identify(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plant, guess = CASES[0]
    plan = plan_for(plant, guess)
    plan_csv = tmp_path / "plan.csv"
    np.savetxt(plan_csv, np.column_stack([plan.t, plan.u]), delimiter=",", header="t,u",
               comments="")  # fmt: skip
    write_log(tmp_path / "rig.csv", log_from_samples(play(rig(plant, 5), plan.t, plan.u).samples))
    assert main(["identify", str(tmp_path / "rig.csv"), "--preset", "mems",
                 "--out", str(tmp_path / "rig.toml")]) == 0  # fmt: skip
    first = tomllib.loads((tmp_path / "rig.toml").read_text())
    # The TOML is a full configuration: simulate takes it as it is.
    assert main(["simulate", "--config", str(tmp_path / "rig.toml"), "--preset", "mems",
                 "--set", "sensors.seed=6", "--controller", "open-loop",
                 "--input", str(plan_csv), "--log", str(tmp_path / "again.csv")]) == 0  # fmt: skip
    assert main(["identify", str(tmp_path / "again.csv"), "--preset", "mems",
                 "--out", str(tmp_path / "again.toml")]) == 0  # fmt: skip
    second = tomllib.loads((tmp_path / "again.toml").read_text())
    assert not check(second["plant"], first["plant"])
    assert not check(first["plant"], plant)
    out = capsys.readouterr().out
    assert "ks_ms  =" in out and "wrote" in out


TWO_LOG_PLANT = {"ks_ms": 4200.0, "cs_ms": 4.0, "d": 0.8, "bt_mt": 1.1, "ct_mt": 0.7}


@pytest.fixture(scope="module")
def two_logs() -> Identification:
    """One identification from two 14 s logs of TWO_LOG_PLANT (shared by several tests)."""
    logs = [synthetic_log(TWO_LOG_PLANT, np.array([1.0, 1.0]), seed=s, duration=14.0)
            for s in (1, 2)]  # fmt: skip
    return identify(logs, PRESETS["mems"])


def test_two_logs_and_the_report(two_logs: Identification, tmp_path: Path) -> None:
    plant, result = TWO_LOG_PLANT, two_logs
    assert not check({n: e.value for n, e in result.estimates.items()}, plant)
    written = write_report(result, tmp_path / "fit")
    names = {p.name for p in written}
    assert names == {"overlay.png", "psd.png", "residuals.png", "report.md", "identify.json"}
    report = (tmp_path / "fit" / "report.md").read_text()
    assert "| `ks_ms` |" in report and "Goodness of fit" in report and "ring-down" in report
    data = json.loads((tmp_path / "fit" / "identify.json").read_text())
    assert data["scanvib_version"] and data["parameters"]["plant"]["ks_ms"] == pytest.approx(
        result.estimates["ks_ms"].value
    )
    rows = {r["parameter"]: r for r in data["identification"]["parameters"]}
    for name, truth in plant.items():
        lo, hi = rows[name]["final"]["ci95"]
        # the interval holds the truth, and is no wider than the accuracy the identification
        # is required to reach (an interval wider than that would say nothing)
        assert lo <= truth <= hi, (name, lo, truth, hi)
        assert 0.0 < 0.5 * (hi - lo) <= TOLERANCE.get(name, 0.2) * truth, (name, lo, hi)
        # it includes the model-error term: the distance to the independent early estimate
        stages = rows[name]["stages"]
        early = stages.get("drive (Eq. 1)") or stages["ring-down"]
        assert 0.5 * (hi - lo) >= abs(rows[name]["final"]["value"] - early["value"]) * (1 - 1e-12)
    assert set(rows["ks_ms"]["stages"]) == {"Welch PSD", "ring-down"}
    assert len(data["identification"]["logs"]) == 2
    text = params_toml(result)
    assert text.startswith("# scanvib identify") and tomllib.loads(text)["plant"]["d"] > 0


def test_input_delay_is_found() -> None:
    plant = {"ks_ms": 3000.0, "cs_ms": 3.0, "d": 0.5, "bt_mt": 0.6, "ct_mt": 1.2}
    log = synthetic_log(plant, np.array([1.0, 1.0]), seed=3, duration=14.0)
    late = Log(log.t, np.concatenate([log.u[2:], [0.0, 0.0]]), log.drive_vel, log.drive_acc,
               log.head_acc)  # fmt: skip
    drive = fit_drive([late])
    assert drive.delay == 2
    assert drive.bt_mt.value == pytest.approx(0.6, rel=1e-3)
    assert drive.ct_mt.value == pytest.approx(1.2, rel=1e-3)
    cal, sensors = drive.calibrations[0], PRESETS["mems"].sensors  # the log's own sensors
    assert cal.drive_offset == pytest.approx(sensors.drive_acc_bias, abs=0.01)
    assert cal.drive_scale == pytest.approx(sensors.drive_acc_scale, abs=0.005)


def test_logs_without_information_are_refused() -> None:
    n = 5000
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(0)
    still = Log(t, np.zeros(n), np.zeros(n), rng.normal(0, 0.1, n), rng.normal(0, 0.1, n))
    with pytest.raises(IdentifyError, match="the drive never moved"):
        identify([still], PRESETS["paper"])
    u = np.where((t > 1) & (t < 1.2), 1.0, 0.0)
    vel = np.cumsum(u) * 1e-3
    rigid = Log(t, u, vel, u + rng.normal(0, 0.1, n), u + rng.normal(0, 0.1, n))
    with pytest.raises(IdentifyError, match="rings down too little"):
        identify([rigid], PRESETS["paper"])


@pytest.mark.parametrize(
    ("content", "text"),
    [
        ("t,u,drive_vel,drive_acc\n" + "0,0,0,0\n" * 200, "has no column 'head_acc'"),
        ("t,u,drive_vel,drive_acc,head_acc\n" + "0,0,0,0,0\n" * 200, "time does not increase"),
        ("t,u,drive_vel,drive_acc,head_acc\n0,0,0,0,nan\n", "non-finite value"),
        ("t,u,drive_vel,drive_acc,head_acc\n0,0,0,0,0\n", "at least 100 are needed"),
        ("t,u,drive_vel,drive_acc,head_acc\n" + "".join(
            f"{i * 1e-3},{1e300 if i == 150 else 0},0,0,0\n" for i in range(300)),
         "row 151, column 'u' = 1e+300 is out of range; allowed: |u| <= 1e+06 input units"),
        ("t,u,drive_vel,drive_acc,head_acc\n" + "".join(
            f"{i * 1e-9},{int(i > 50)},{i * 1e-3},0.1,0.2\n" for i in range(300)),
         "is sampled at 1e+09 Hz, out of range; allowed: 10 Hz to 100000 Hz"),
        ("t,u,drive_vel,drive_acc,head_acc\n" + "\x00\x01\x02" * 50, "is a binary file"),
    ],
)  # fmt: skip
def test_cli_refuses_bad_logs_with_one_line(
    content: str, text: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    code = main(["identify", str(path), "--out", str(tmp_path / "p.toml")])
    err = capsys.readouterr().err
    assert code == 2 and text in err and err.count("\n") == 1
    assert not (tmp_path / "p.toml").exists()


CONTROLLER_TOML = """[controller]
alpha = 30.0
sample_rate = 500.0
[sensors]
seed = 3
"""


@pytest.mark.parametrize(
    ("base", "source"),
    [
        ("mems", None),
        ("paper", None),
        ("controller-toml", None),
        ("mems", "rig\n[controller]\nkind = 'passive'\n.csv"),
        ("controller-toml", "a.csv\r\n[plant]\nd = 5 #"),
    ],
    ids=["mems", "paper", "with [controller]", "newline name", "crlf name"],
)
def test_params_toml_always_loads_back(
    base: str, source: str | None, two_logs: Identification, tmp_path: Path
) -> None:
    from dataclasses import replace

    from scanvib.config.effect import effective_dict
    from scanvib.config.sources import build, load_toml

    cfg_file = tmp_path / "base.toml"
    cfg_file.write_text(CONTROLLER_TOML)
    config = build("mems", cfg_file) if base == "controller-toml" else PRESETS[base]
    config = replace(config, plant=two_logs.config.plant)
    logs = two_logs.logs if source is None else [replace(two_logs.logs[0], source=source)]
    result = replace(two_logs, config=config, logs=logs)
    out = tmp_path / "p.toml"
    out.write_text(params_toml(result))
    data = load_toml(out)
    # every section that takes effect once, nothing else ([design] is a comment block here)
    assert sorted(data) == sorted(effective_dict(config))
    assert out.read_text().count("\n[controller]\n") == 1
    # scanvib loads it as the identified configuration, whatever the preset underneath
    for name in ("paper", "mems"):
        loaded = build(name, out)
        assert effective_dict(loaded) == effective_dict(config)
        assert loaded.plant == config.plant
    if base == "controller-toml":
        assert data["controller"]["alpha"] == 30.0 and data["controller"]["sample_rate"] == 500.0


@pytest.mark.parametrize(
    ("name", "value", "half", "text"),
    [
        ("bt_mt", 2.8e-301, 1e-300, "plant.bt_mt = 2.8e-301 ± 1e-300 (95 %) is not distinguish"),
        ("ks_ms", 50.0, 60.0, "plant.ks_ms = 50 ± 60 (95 %) is not distinguishable from 0"),
        ("d", float("nan"), 0.1, "plant.d = nan ± 0.1 is not finite"),
        ("cs_ms", 1.0, float("inf"), "plant.cs_ms = 1 ± inf is not finite"),
        ("cs_ms", -0.5, 0.1, "the identified plant is out of range: plant.cs_ms"),
        ("ct_mt", -1.0, 0.1, "the identified plant is out of range: plant.ct_mt"),
    ],
)
def test_meaningless_estimates_are_refused(name: str, value: float, half: float,
                                           text: str) -> None:  # fmt: skip
    from scanvib.identify.base import Estimate
    from scanvib.identify.pipeline import check_estimates

    theta = {n: Estimate(1.0, 0.01) for n in ("bt_mt", "ct_mt", "ks_ms", "cs_ms", "d")}
    check_estimates(theta)  # sound estimates pass
    theta[name] = Estimate(value, half)
    with pytest.raises(IdentifyError) as info:
        check_estimates(theta)
    assert str(info.value).startswith(text) or text in str(info.value)
    assert "\n" not in str(info.value)


def test_in_memory_logs_with_absurd_values_are_refused() -> None:
    from scanvib.identify.logs import LogError

    n = 2000
    t = np.arange(n) * 1e-3
    u = np.where(t > 0.5, 1.0, 0.0)
    u[1500] = 1e300
    log = Log(t, u, np.cumsum(u) * 1e-3, np.zeros(n), np.zeros(n), source="mem")
    with pytest.raises(LogError, match=r"log 'mem': row 1501, column 'u' = 1e\+300 is out of"):
        identify([log], PRESETS["paper"])
    fast = Log(t * 1e-6, np.where(t > 0.5, 1.0, 0.0), t, np.zeros(n), np.zeros(n), source="ns")
    with pytest.raises(LogError, match=r"log 'ns' is sampled at 1e\+09 Hz, out of range"):
        identify([fast], PRESETS["paper"])
    with pytest.raises(IdentifyError, match="no logs"):
        identify([], PRESETS["paper"])


def test_identification_size_is_checked_before_work(monkeypatch: pytest.MonkeyPatch) -> None:
    import time

    from scanvib.errors import ParameterError

    n = 5000
    t = np.arange(n) * 1e-3
    log = Log(t, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", "1")  # 5000 samples need about 7.5 s
    start = time.perf_counter()
    with pytest.raises(ParameterError) as info:
        identify([log, log], PRESETS["paper"])
    assert time.perf_counter() - start < 1.0
    assert str(info.value).startswith("identify on 2 log(s) of 10000 samples in all is too large")
    assert "allowed: at most" in str(info.value)


def test_progress_bar_names_the_stages_and_counts_the_evaluations(
    capsys: pytest.CaptureFixture[str],
) -> None:
    plant = {"ks_ms": 900.0, "cs_ms": 2.0, "d": 0.5, "bt_mt": 0.7, "ct_mt": 0.9}
    rig_200 = Config().with_values("plant", **plant).with_values("controller", sample_rate=200.0)
    plan = make_plan(rig_200, u_max=4.0, speed_max=0.1, duration=13.2)
    log = log_from_samples(play(rig_200, plan.t, plan.u).samples)
    quiet = identify([log], Config(), max_nfev=2)
    assert capsys.readouterr().err == ""  # auto: stderr is not a terminal under pytest
    shown = identify([log], Config(), max_nfev=2, progress=True)
    err = capsys.readouterr().err
    for stage in ("stage 1: drive, Eq. (1)", "stages 2-3: spring mode and dead zone",
                  "stage 4: refinement", "free runs of the fitted plant"):  # fmt: skip
        assert f", {stage}]" in err, stage
    # One tick per residual evaluation: the starting point (stage 3 found d), then the fit's.
    total = 1 + 2
    assert f"/{total} [" in err and shown.fit.iterations <= 2
    assert shown.summary() == quiet.summary()  # the bar changes nothing
