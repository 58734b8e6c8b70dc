"""The size-and-cost check (scanvib.sim.budget): estimates against real runs, limits, messages."""

from __future__ import annotations

import time

import pytest

from scanvib.config.params import PRESETS
from scanvib.errors import ParameterError
from scanvib.sim.budget import check_cost, check_run, memory_limit, run_cost, time_limit
from scanvib.sim.simulate import simulate


@pytest.mark.parametrize(
    ("preset", "values"),
    [
        ("paper", {"duration": 2.0}),
        ("paper", {"duration": 2.0, "save_every": 7}),
        ("mems", {"duration": 2.0}),
        ("mems", {"duration": 1.0, "dt": 5e-5}),
    ],
)
def test_memory_estimate_covers_the_run(preset: str, values: dict[str, float]) -> None:
    """The estimate is at least what the result holds, and not wildly more (≤ 6×)."""
    config = PRESETS[preset].with_values("simulation", **values, window_start=0.5)
    result = simulate(config)
    held = result.data.nbytes + sum(
        a.nbytes for a in (result.fault, result.samples) if a is not None
    )
    nbytes, seconds = run_cost(config)
    assert held <= nbytes <= 6 * held + 1e6
    assert seconds > 0


def test_limits_come_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SCANVIB_MEMORY_LIMIT", "1e6")
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", "2")
    assert memory_limit() == 1e6 and time_limit() == 2.0
    config = PRESETS["paper"].with_values("simulation", duration=10.0)  # 1e5 rows ≈ 9.6 MB
    with pytest.raises(ParameterError, match=r"simulation\.duration = 10 s .*limit of 1 MB"):
        check_run(config)
    monkeypatch.setenv("SCANVIB_MEMORY_LIMIT", "nope")
    with pytest.raises(ParameterError, match="SCANVIB_MEMORY_LIMIT = 'nope'"):
        memory_limit()


def test_time_limit_names_the_estimate(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", "60")
    with pytest.raises(ParameterError, match=r"^runs = 1e\+06 .*about 2\.78 h of compute.*1 min"):
        check_cost("runs = 1e+06", seconds=1e4, allowed="fewer runs")


@pytest.mark.parametrize(
    ("preset", "section", "values", "field"),
    [
        ("paper", "simulation", {"duration": 1e9}, "simulation.duration"),
        ("paper", "simulation", {"dt": 1e-9}, "simulation.dt"),
        ("mems", "sensors", {"drive_acc_rate": 1e13}, "sensors.drive_acc_rate"),
        ("paper", "controller", {"sample_rate": 1e9}, "controller.sample_rate"),
    ],
)
def test_huge_runs_are_refused_at_once(
    preset: str, section: str, values: dict[str, float], field: str
) -> None:
    config = PRESETS[preset].with_values(section, **values)
    start = time.perf_counter()
    with pytest.raises(ParameterError, match=field.replace(".", r"\.")):
        check_run(config)
    assert time.perf_counter() - start < 0.5
