"""Test plans and open-loop runs (issue 7): limits, parts, playing, the CLI."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from scanvib.cli import main
from scanvib.cli.parsing import parse_band
from scanvib.config.params import PRESETS, SensorParams
from scanvib.errors import ParameterError
from scanvib.identify.logs import LOG_COLUMNS, read_log
from scanvib.identify.testplan import TestPlan, make_plan, mls, predict_speed
from scanvib.model.loop import COLUMNS
from scanvib.sim.hybrid import SAMPLE_COLUMNS
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.openloop import hold_resample, input_config, open_loop_design, play
from scanvib.sim.simulate import simulate

RIG = PRESETS["mems"].with_values("plant", bt_mt=0.9, ct_mt=0.4, ks_ms=3000.0, cs_ms=2.0, d=0.6)


@pytest.fixture(scope="module")
def plan() -> TestPlan:
    return make_plan(RIG, u_max=3.0, speed_max=0.08, duration=20.0, band=(2.0, 30.0))


def test_plan_keeps_the_input_and_speed_limits(plan: TestPlan) -> None:
    assert np.max(np.abs(plan.u)) <= 3.0 + 1e-12
    assert np.max(np.abs(plan.speed)) <= 0.08
    assert plan.t.size == 20000 and plan.t[1] == pytest.approx(1e-3)
    v = predict_speed(RIG, plan.u, 1e-3)
    assert np.max(np.abs(v)) <= 0.08 and abs(v[-1]) < 1e-9  # ends at rest
    # played on the simulated drive, the speed stays within the limit too
    ideal = replace(RIG, sensors=SensorParams())
    run = play(ideal, plan.t, plan.u)
    assert np.max(np.abs(run["drive_vel"])) <= 0.08 * (1 + 1e-9)
    # a drive 20 % stronger than the model still stays under the limit (the 20 % margin)
    strong = ideal.with_values("plant", bt_mt=0.9 * 1.2)
    assert np.max(np.abs(play(strong, plan.t, plan.u)["drive_vel"])) <= 0.08


def test_plan_parts(plan: TestPlan) -> None:
    names = [p[0] for p in plan.parts]
    assert names[0] == "standstill" and names[-1] == "rest"
    assert sum(n.startswith("step") for n in names) == 4
    assert any(n.startswith("chirp 2-30 Hz") for n in names)
    assert any(n.startswith("PRBS") for n in names)
    t, u = plan.t, plan.u
    assert np.all(u[t < 1.0] == 0.0)
    step1 = next(p for p in plan.parts if p[0].startswith("step 1"))
    assert np.max(u[(t >= step1[1]) & (t < step1[2])]) == pytest.approx(3.0)
    prbs = next(p for p in plan.parts if p[0].startswith("PRBS"))
    core = u[(t >= prbs[1]) & (t < prbs[2])]
    levels = np.unique(np.round(np.abs(core[np.abs(core) > 1e-9]), 9))
    assert levels.size <= 3  # ± one amplitude (and the last braking samples)
    chirp = next(p for p in plan.parts if p[0].startswith("chirp"))
    cu = u[(t >= chirp[1]) & (t < chirp[1] + 0.9 * (chirp[2] - chirp[1]))]
    crossings = np.flatnonzero(np.diff(np.sign(cu)) != 0)
    first, last = np.diff(crossings[:6]).mean(), np.diff(crossings[-6:]).mean()
    assert last < first / 4  # the sweep goes up in frequency
    info = plan.summary()
    assert info["predicted_peak_speed_m_s"] <= 0.08 and info["samples"] == 20000
    lo, hi = info["predicted_travel_m"]
    assert -0.2 < lo <= 0.0 <= hi < 0.2


def test_mls_is_maximal_and_balanced() -> None:
    for order in (5, 8, 11):
        seq = mls(order)
        assert seq.size == 2**order - 1 and seq.sum() == 2 ** (order - 1)
    with pytest.raises(ParameterError, match="PRBS order 4"):
        mls(4)


@pytest.mark.parametrize("order", range(5, 12))
def test_mls_has_the_two_valued_autocorrelation(order: int) -> None:
    """A maximal-length sequence of period N = 2^n − 1 in ±1 has the circular
    autocorrelation N at lag 0 and −1 at every other lag: checked exactly, in integers,
    at every lag (a shorter period or a flipped bit breaks it)."""
    bits = mls(order).astype(np.int64)
    assert set(np.unique(bits)) == {0, 1}
    s = 2 * bits - 1
    n = 2**order - 1
    lags = np.array([np.roll(s, k) for k in range(n)])  # row k: s shifted by k
    expected = np.full(n, -1, dtype=np.int64)
    expected[0] = n
    np.testing.assert_array_equal(lags @ s, expected)


@pytest.mark.parametrize(
    ("kwargs", "text"),
    [
        ({"u_max": 0.0}, "testplan u_max = 0.0 is out of range"),
        ({"u_max": float("nan")}, "testplan u_max = nan"),
        ({"speed_max": -1.0}, "testplan speed_max = -1.0"),
        ({"duration": 5.0}, "testplan duration = 5 s is too short for this plan; allowed: >="),
        ({"band": (30.0, 2.0)}, "band = 30:2 Hz is out of range"),
        ({"band": (1.0, 400.0)}, "f2 <= rate/4 = 250 Hz"),
        ({"acc_max": 0.0}, "testplan acc_max = 0.0"),
        ({"duration": 10.0, "speed_max": 2.0}, "is too short for this plan"),
    ],
)
def test_bad_plan_arguments(kwargs: dict, text: str) -> None:
    args = {"u_max": 3.0, "speed_max": 0.08, **kwargs}
    with pytest.raises(ParameterError) as info:
        make_plan(RIG, **args)
    assert text in str(info.value)


def test_parse_band() -> None:
    assert parse_band("1.5:40") == (1.5, 40.0)
    for bad in ("40", "a:b", "1:2:3"):
        with pytest.raises(ParameterError, match="allowed: F1:F2"):
            parse_band(bad)


def test_open_loop_design_applies_the_input() -> None:
    d = open_loop_design(RIG)
    assert d.period == pytest.approx(1e-3) and not d.anti_windup
    assert np.all(d.Ad == 0) and np.all(d.Cu == 0) and list(d.Du) == [0, 0, 0, 1]
    t = np.arange(0, 2.0, 2e-3)  # a 500 Hz input, held
    u = np.where((t > 0.5) & (t < 0.7), 1.0, 0.0)
    np.testing.assert_array_equal(hold_resample(t, u, 1000.0)[::2], u)
    run = play(replace(RIG, sensors=SensorParams()), t, u)
    assert run.samples.shape == (1999, len(SAMPLE_COLUMNS))
    np.testing.assert_array_equal(run.samples[:, 5], hold_resample(t, u, 1000.0))
    # the encoder reading follows the exact held-input drive model
    v = predict_speed(RIG, run.samples[:, 5], 1e-3)[:-1]
    np.testing.assert_allclose(run.samples[:, 1], v, atol=1e-12)
    with pytest.raises(ParameterError, match="open-loop run"):
        open_loop_design(PRESETS["paper"])
    config = input_config(PRESETS["paper"], t)
    assert config.controller.sample_rate == pytest.approx(500.0)
    assert config.simulation.duration == pytest.approx(2.0)


def test_cli_testplan_simulate_open_loop_and_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rig = ["--preset", "mems", "--set", "plant.ks_ms=3000", "--set", "plant.d=0.6"]
    plan_csv, log_csv = tmp_path / "plan.csv", tmp_path / "rig.csv"
    code = main(["testplan", *rig, "--out", str(plan_csv), "--u-max", "3", "--speed-max", "0.08",
                 "--duration", "14", "--band", "2:30"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0 and "standstill" in out and "predicted peak speed" in out
    lines = plan_csv.read_text().splitlines()
    assert lines[0] == "t,u" and len(lines) == 1 + 14000
    side = json.loads((tmp_path / "plan.json").read_text())
    assert side["plan"]["limits"]["u_max"] == 3.0 and side["scanvib_version"]
    code = main(["simulate", *rig, "--controller", "open-loop", "--input", str(plan_csv),
                 "--log", str(log_csv), "--out", str(tmp_path / "run.csv")])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["u_max"] == pytest.approx(3.0)
    log = read_log(log_csv)
    assert log_csv.read_text().splitlines()[0] == ",".join(LOG_COLUMNS)
    assert log.n == 14000 and log.rate == pytest.approx(1000.0)
    np.testing.assert_array_equal(log.u, np.loadtxt(plan_csv, delimiter=",", skiprows=1)[:, 1])
    # The encoder logs Eq. (1) under the held plan input, integrated exactly here:
    # v[k+1] = a v[k] + g u[k], a = e^{−c h}, g = (b/c)(1 − a), rounded to its resolution.
    drive, resolution = PRESETS["mems"].plant, PRESETS["mems"].sensors.encoder_resolution
    a = math.exp(-drive.ct_mt / log.rate)
    exact = lfilter([0.0, drive.bt_mt / drive.ct_mt * (1.0 - a)], [1.0, -a], log.u)
    assert np.max(np.abs(exact)) > 1000 * resolution  # the plan moves the drive
    assert np.max(np.abs(log.drive_vel - exact)) <= 0.5 * resolution * (1 + 1e-9)
    # sensor readings, not true states: the offsets are in the log
    assert np.mean(log.drive_acc[:900]) == pytest.approx(0.49, abs=0.02)
    assert np.mean(log.head_acc[:900]) == pytest.approx(-0.49, abs=0.02)
    assert json.loads((tmp_path / "rig.json").read_text())["parameters"]["plant"]["d"] == 0.6
    assert (tmp_path / "run.csv").read_text().splitlines()[0].endswith(",fault")
    # a closed-loop sampled run can be logged too
    code = main(["simulate", *rig, "--duration", "1.5", "--log", str(tmp_path / "cl.csv")])
    assert code == 0 and read_log(tmp_path / "cl.csv").n == 1500


@pytest.mark.parametrize(
    ("argv", "text"),
    [
        (["--log", "x.csv"], "simulate --log needs a sampled controller"),
        (["--controller", "open-loop"], "--controller open-loop and --input FILE.csv go together"),
        (["--input", "plan.csv"], "go together"),
        (["--preset", "mems", "--controller", "open-loop", "--input", "nope.csv"],
         "log 'nope.csv' cannot be read"),
    ],
)  # fmt: skip
def test_cli_simulate_refusals(
    argv: list[str], text: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    code = main(["simulate", *argv])
    err = capsys.readouterr().err
    assert code == 2 and text in err and err.count("\n") == 1
    assert not (tmp_path / "x.csv").exists()


def test_plain_simulate_writes_the_library_run_and_the_exact_drive(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``simulate`` without --log/--input writes what the public simulator gives, and its
    drive columns are Eq. (1) under the constant velocity-matched input, solved by hand."""
    target = tmp_path / "a.csv"
    argv = ["simulate", "--controller", "passive", "--duration", "0.3", "--set",
            "simulation.window_start=0.1", "--out", str(target)]  # fmt: skip
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    config = PRESETS["paper"].with_values("controller", kind="passive")
    config = config.with_values("simulation", duration=0.3, window_start=0.1)
    result = simulate(config)
    lines = target.read_text().splitlines()
    assert lines[0] == ",".join(COLUMNS)  # no fault column: a continuous run
    data = np.loadtxt(target, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data, result.data)  # %.17g round-trips every bit
    metrics = compute_metrics(result)
    assert printed.keys() == metrics.keys()
    for key, value in metrics.items():  # None and NaN are null in JSON
        want = None if value is None or not math.isfinite(value) else value
        assert printed[key] == want, key
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "a.json"]
    # Eq. (1) with u = (c_t/b_t)·V_d from rest: ẋ_t = V_d (1 − e^{−ct}),
    # x_t = V_d (t − (1 − e^{−ct})/c), c = c_t/m_t (Table 2: 0.55 1/s); RK4 at 0.1 ms is
    # exact to rounding here (a one-step lag would be 3e-6 m/s off).
    c, v_d = config.plant.ct_mt, config.reference.speed
    t = data[:, COLUMNS.index("t")]
    np.testing.assert_allclose(data[:, COLUMNS.index("u")], c / config.plant.bt_mt * v_d,
                               rtol=1e-15)  # fmt: skip
    np.testing.assert_allclose(data[:, COLUMNS.index("drive_vel")],
                               v_d * -np.expm1(-c * t), rtol=0, atol=1e-14)  # fmt: skip
    np.testing.assert_allclose(data[:, COLUMNS.index("drive_pos")],
                               v_d * (t + np.expm1(-c * t) / c), rtol=0, atol=1e-14)  # fmt: skip
    assert t[-1] == pytest.approx(0.3) and data[-1, COLUMNS.index("drive_vel")] > 1e-3


def test_cli_testplan_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["testplan", "--out", str(tmp_path / "p.csv"), "--u-max", "3",
                 "--speed-max", "0.1", "--band", "x"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "testplan band 'x' is invalid" in err
    with pytest.raises(SystemExit) as info:
        main(["testplan", "--out", str(tmp_path / "p.csv")])
    assert info.value.code == 2 and "--u-max" in capsys.readouterr().err
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.parametrize("rate", [0, 0.0, -5.0, float("nan"), float("inf"), 1e9, 100001.0])
def test_one_rule_for_the_rate(rate: float) -> None:
    with pytest.raises(ParameterError) as info:
        make_plan(RIG, u_max=3.0, speed_max=0.08, rate=rate)
    assert str(info.value) == (
        f"testplan rate = {rate!r} is out of range; allowed: > 0 and <= 100000 Hz"
    )


def test_rate_defaults_to_the_controller_only_when_not_given() -> None:
    plan = make_plan(RIG.with_values("controller", sample_rate=500.0), u_max=3.0,
                     speed_max=0.08, duration=20.0, band=(2.0, 30.0))  # fmt: skip
    assert plan.limits["rate_hz"] == 500.0 and plan.t[1] == pytest.approx(2e-3)
    continuous = replace(PRESETS["paper"], plant=RIG.plant)
    assert continuous.controller.sample_rate == 0.0
    plan = make_plan(continuous, u_max=3.0, speed_max=0.08, duration=20.0, band=(2.0, 30.0))
    assert plan.limits["rate_hz"] == 1000.0


@pytest.mark.parametrize(
    ("duration", "rate"), [(1e7, 1000.0), (1e6, 1000.0), (1e5, 1e5), (3e4, 1e5)]
)
def test_plan_size_is_checked_before_allocation(duration: float, rate: float) -> None:
    import time

    start = time.perf_counter()
    with pytest.raises(ParameterError) as info:
        make_plan(RIG, u_max=3.0, speed_max=0.08, duration=duration, rate=rate)
    assert time.perf_counter() - start < 1.0
    message = str(info.value)
    assert message.startswith(f"testplan duration = {duration:g} s at rate = {rate:g} Hz")
    assert "is too large" in message and "allowed: duration × rate <=" in message
    assert f"({duration * rate:.3g} samples)" in message


def test_duration_beyond_a_readable_log_is_refused() -> None:
    with pytest.raises(ParameterError) as info:
        make_plan(RIG, u_max=3.0, speed_max=0.08, duration=2e7)
    assert str(info.value) == (
        "testplan duration = 20000000.0 is out of range; allowed: > 0 and <= 1e+07 s"
    )


@pytest.mark.parametrize(
    "limits",
    [
        {"u_max": 3.0, "speed_max": 0.08},
        {"u_max": 1.0, "speed_max": 0.5},
        {"u_max": 0.5, "speed_max": 0.3, "band": (0.5, 5.0), "rate": 37.3},
        {"u_max": 2.0, "speed_max": 0.2, "rate": 20000.0},
    ],
)
def test_too_short_gives_the_real_minimum_once(limits: dict) -> None:
    import re

    minima = set()
    for duration in (1.0, 10.0, 13.2, 14.5, 15.2, 15.3):
        try:
            make_plan(RIG, duration=duration, **limits)
        except ParameterError as exc:
            text = str(exc)
            assert text.startswith(f"testplan duration = {duration:g} s is too short for this plan")
            found = re.search(r"allowed: >= ([0-9.]+) s$", text)
            assert found, text
            minima.add(float(found.group(1)))
    assert len(minima) == 1  # every try names the same minimum
    shortest = minima.pop()
    plan = make_plan(RIG, duration=shortest, **limits)  # the minimum itself works
    assert plan.t.size == round(shortest * plan.limits["rate_hz"])
    with pytest.raises(ParameterError, match=f"allowed: >= {shortest:g} s"):
        make_plan(RIG, duration=round(shortest - 0.1, 6), **limits)  # 0.1 s less does not


@pytest.mark.parametrize(
    "text", ["30:2", "5:5", "nan:3", "1:nan", "-1:3", "0:3", "1:inf", "-inf:3", "0.001:3"]
)
def test_every_bad_band_is_one_line(text: str) -> None:
    with pytest.raises(ParameterError) as info:
        parse_band(text)
    message = str(info.value)
    assert "\n" not in message and "is out of range; allowed: 0.01 Hz <= f1 < f2" in message


def test_band_above_the_plan_rate_is_one_line() -> None:
    with pytest.raises(ParameterError) as info:
        make_plan(RIG, u_max=3.0, speed_max=0.08, rate=100.0, band=parse_band("1:30"))
    assert str(info.value) == (
        "testplan band = 1:30 Hz is out of range; allowed: 0.01 Hz <= f1 < f2 <= rate/4 = 25 Hz "
        "(finite)"
    )
