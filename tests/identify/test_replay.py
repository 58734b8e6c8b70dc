"""Replaying a log through the sampled controller, open loop (issue 7)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from scanvib.cli import main
from scanvib.config.params import PRESETS
from scanvib.discrete.sampled import substeps
from scanvib.identify.logs import log_from_samples, write_log
from scanvib.identify.replay import REPLAY_COLUMNS, replay
from scanvib.model.loop import COLUMNS
from scanvib.sim.simulate import simulate
from scanvib.tuning.design import design_config

#: The mems rig without the standstill calibration, so the simulator's controller uses zero
#: offsets, as the replay of a log without a standstill does.
RIG = PRESETS["mems"].with_values("sensors", calibrate_bias=False)


def test_replay_reproduces_the_closed_loop_controller_exactly() -> None:
    config = RIG.with_values("simulation", duration=1.5)
    result = simulate(config)
    log = log_from_samples(result.samples)
    table, summary = replay(config, log)
    col = {name: i for i, name in enumerate(REPLAY_COLUMNS)}
    # same controller, same readings: the same commands, bit for bit
    np.testing.assert_array_equal(table[:, col["u"]], result.samples[:, 5])
    np.testing.assert_array_equal(table[:, col["u_log"]], log.u)
    # the error signals the simulator recorded at each sample
    rows = np.arange(log.n) * substeps(1e-3, config.simulation.dt)
    for name in ("err_vel", "err_acc", "ref_vel", "ref_acc"):
        np.testing.assert_allclose(table[:, col[name]], result.data[rows, COLUMNS.index(name)],
                                   rtol=0, atol=1e-12)  # fmt: skip
    # w is the estimate of Eq. (11) behind err_acc = ẍ_t - α w - v̇_td
    alpha = config.controller.alpha
    w = (log.drive_acc - table[:, col["ref_acc"]] - table[:, col["err_acc"]]) / alpha
    np.testing.assert_allclose(table[:, col["w"]], w, atol=1e-12)
    assert summary["fault_fraction"] == 0.0 and summary["offsets_m_s2"]["drive"] == 0.0
    assert summary["u_peak"] == pytest.approx(np.max(np.abs(result.samples[:, 5])))


def test_replay_calibrates_offsets_from_the_standstill() -> None:
    n = 3000
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(0)
    u = np.where(t >= 1.0, 0.1, 0.0)
    from scanvib.identify.logs import Log

    log = Log(t, u, np.zeros(n), 0.3 + rng.normal(0, 0.05, n), -0.2 + rng.normal(0, 0.05, n))
    table, summary = replay(PRESETS["mems"], log)
    assert summary["offsets_m_s2"]["drive"] == pytest.approx(0.3, abs=0.01)
    assert summary["offsets_m_s2"]["head"] == pytest.approx(-0.2, abs=0.01)
    rel = table[:, REPLAY_COLUMNS.index("rel_acc")]
    assert abs(np.mean(rel)) < 0.01
    passive = PRESETS["mems"].with_values("controller", kind="passive", passive_input=0.25)
    table, _ = replay(passive, log)
    assert np.all(table[:, REPLAY_COLUMNS.index("u")] == 0.25)


def test_cli_replay_with_column_mapping(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = simulate(RIG.with_values("simulation", duration=1.2))
    write_log(tmp_path / "rig.csv", log_from_samples(result.samples))
    text = (tmp_path / "rig.csv").read_text().splitlines()
    text[0] = "time,u,encoder_v,accel_drive,accel_x"
    (tmp_path / "renamed.csv").write_text("\n".join(text) + "\n")
    out = tmp_path / "replay.csv"
    code = main(["replay", str(tmp_path / "renamed.csv"), "--preset", "mems",
                 "--set", "sensors.calibrate_bias=false", "--set", "controller.sample_rate=500",
                 "--columns", "t=time", "--columns", "drive_vel=encoder_v",
                 "--columns", "drive_acc=accel_drive", "--columns", "head_acc=accel_x",
                 "--out", str(out)])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "warning: controller.sample_rate = 500 Hz but the log is sampled at 1000 Hz" in (
        captured.err
    )
    summary = json.loads(captured.out)
    lines = out.read_text().splitlines()
    assert lines[0] == ",".join(REPLAY_COLUMNS) and len(lines) == 1 + 1200
    side = json.loads((tmp_path / "replay.json").read_text())
    assert side["replay"] == summary and side["log"].endswith("renamed.csv")
    code = main(["replay", str(tmp_path / "renamed.csv"), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "has no column 't'" in err and err.count("\n") == 1


@pytest.fixture(scope="module")
def calibrated_run() -> tuple:
    """A closed-loop mems run whose controller calibrated its offsets before the log starts."""
    config = PRESETS["mems"].with_values("simulation", duration=1.5)
    result = simulate(config)
    return config, result, log_from_samples(result.samples)


def test_offsets_given_explicitly_reproduce_the_calibrated_controller(
    calibrated_run: tuple,
) -> None:
    from scanvib.rig.sensors import build

    config, result, log = calibrated_run
    assert log.u[1] != log.u[0]  # the log has no standstill: the calibration was before it
    offsets = build(config.sensors, 1000.0, config.simulation.duration).offsets
    warnings: list[str] = []
    table, summary = replay(config, log, warn=warnings.append, offsets=tuple(offsets))
    np.testing.assert_array_equal(table[:, REPLAY_COLUMNS.index("u")], result.samples[:, 5])
    assert summary["offsets_m_s2"] == {"drive": offsets[0], "head": offsets[1]}
    assert summary["offsets_source"] == "argument" and warnings == []
    rel = table[:, REPLAY_COLUMNS.index("rel_acc")]
    np.testing.assert_array_equal(rel, (log.head_acc - offsets[1]) - (log.drive_acc - offsets[0]))


def test_no_standstill_warns_and_takes_the_configured_offsets(calibrated_run: tuple) -> None:
    config, result, log = calibrated_run
    warnings: list[str] = []
    _, summary = replay(config, log, warn=warnings.append)
    bias = (config.sensors.drive_acc_bias, config.sensors.head_acc_bias)
    assert summary["offsets_m_s2"] == {"drive": bias[0], "head": bias[1]}
    assert summary["offsets_source"] == "configuration"
    assert len(warnings) == 1 and "does not start with a standstill" in warnings[0]
    assert f"sensors.drive_acc_bias = {bias[0]:g}" in warnings[0]
    assert "--offsets DRIVE,HEAD" in warnings[0] and "\n" not in warnings[0]
    recorded = float(np.max(np.abs(result.samples[:, 5])))
    # the configured offsets are within the calibration noise of the simulator's: the replayed
    # commands stay of the recorded size, where zero offsets make them hundreds of times larger
    assert summary["u_peak"] < 3.0 * recorded
    _, zero = replay(config, log, offsets=(0.0, 0.0))
    assert zero["u_peak"] > 50.0 * recorded


def test_no_standstill_and_no_configured_offsets_warns_that_none_are_removed() -> None:
    n = 400
    t = np.arange(n) * 1e-3
    from scanvib.identify.logs import Log

    u = np.linspace(0.0, 0.2, n)  # moves from the first sample
    log = Log(t, u, np.zeros(n), np.full(n, 0.3), np.full(n, -0.1), source="r.csv")
    warnings: list[str] = []
    _, summary = replay(PRESETS["paper"].with_values("controller", sample_rate=1000.0), log,
                        warn=warnings.append)  # fmt: skip
    assert summary["offsets_m_s2"] == {"drive": 0.0, "head": 0.0}
    assert len(warnings) == 1 and "log 'r.csv' does not start with a standstill" in warnings[0]
    assert "no accelerometer offset is removed" in warnings[0]


def test_explicit_offsets_take_precedence_over_the_standstill() -> None:
    from scanvib.identify.logs import Log

    n = 3000
    t = np.arange(n) * 1e-3
    u = np.where(t >= 1.0, 0.1, 0.0)
    log = Log(t, u, np.zeros(n), np.full(n, 0.3), np.full(n, -0.2))
    warnings: list[str] = []
    config = PRESETS["mems"].with_values("controller", stuck_samples=0)  # readings are constant
    _, summary = replay(config, log, warn=warnings.append, offsets=(0.25, -0.5))
    assert summary["offsets_m_s2"] == {"drive": 0.25, "head": -0.5} and warnings == []
    _, summary = replay(config, log, warn=warnings.append)
    assert summary["offsets_m_s2"]["drive"] == pytest.approx(0.3, rel=1e-12)
    assert summary["offsets_m_s2"]["head"] == pytest.approx(-0.2, rel=1e-12)
    assert summary["offsets_source"] == "standstill" and warnings == []


def test_a_log_quieter_than_its_sensors_turns_the_stuck_check_off() -> None:
    """Constant readings under the noisy mems model would all look stuck: warned, not flagged."""
    from scanvib.identify.logs import Log

    n = 2000
    t = np.arange(n) * 1e-3
    log = Log(t, np.where(t >= 0.6, 0.1, 0.0), np.zeros(n), np.full(n, 0.3), np.full(n, -0.2))
    warnings: list[str] = []
    _, summary = replay(PRESETS["mems"], log, warn=warnings.append)
    assert summary["fault_fraction"] == 0.0
    assert len(warnings) == 1 and "repeat exactly in 100% of the samples" in warnings[0]
    # The same log with the check forced on (as before) is flagged from the 25th repeat on.
    from scanvib.identify.replay import replay_design

    ctrl = replay_design(PRESETS["mems"], 1000.0)
    flags = []
    for _ in range(n):
        ctrl.step(0.0, 0.3, -0.2, 0.05)
        flags.append(ctrl.fault)
    assert any(flags)


@pytest.mark.parametrize(
    ("offsets", "text"),
    [
        ((float("nan"), 0.0), "replay offsets drive = nan m/s² is out of range"),
        ((0.0, float("inf")), "replay offsets head = inf m/s² is out of range"),
        ((0.0, 2e5), "replay offsets head = 200000.0 m/s² is out of range"),
        ((1.0,), "replay offsets = (1.0,) is invalid"),
        (("a", "b"), "replay offsets = ('a', 'b') is invalid"),
        ((1.0, 2.0, 3.0), "replay offsets = (1.0, 2.0, 3.0) is invalid"),
    ],
)
def test_bad_offsets_are_one_line(offsets: tuple, text: str, calibrated_run: tuple) -> None:
    from scanvib.errors import ParameterError

    config, _, log = calibrated_run
    with pytest.raises(ParameterError) as info:
        replay(config, log, offsets=offsets)
    assert str(info.value).startswith(text) and "\n" not in str(info.value)


def test_replay_reproduces_the_rig_controller_of_scanvib_design() -> None:
    # The designed controller (controller.kind = 'rig') replays through the same design path.
    config = design_config(RIG).with_values("simulation", duration=1.5)
    result = simulate(config)
    table, _ = replay(config, log_from_samples(result.samples))
    col = {name: i for i, name in enumerate(REPLAY_COLUMNS)}
    np.testing.assert_array_equal(table[:, col["u"]], result.samples[:, 5])
    # Its recorded errors are the plain tracking errors (no virtual-damping term).
    rows = np.arange(table.shape[0]) * substeps(1e-3, config.simulation.dt)
    data = result.data[rows]
    np.testing.assert_allclose(
        table[:, col["err_vel"]],
        data[:, COLUMNS.index("err_vel")],
        rtol=0,
        atol=1e-12,
    )
    encoder = result.samples[:, 1]
    np.testing.assert_allclose(table[:, col["err_vel"]], encoder - table[:, col["ref_vel"]],
                               rtol=0, atol=1e-15)  # fmt: skip
