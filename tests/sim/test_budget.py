"""The size-and-cost check (scanvib.sim.budget): estimates against real runs, limits, messages."""

from __future__ import annotations

import time

import pytest

from scanvib.config.params import PRESETS
from scanvib.errors import ParameterError
from scanvib.rig.scan import job_duration
from scanvib.sim.budget import check_cost, check_job, check_run, memory_limit, run_cost, time_limit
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


# --- a raster job that could not be run in full (scan.lines): one rule everywhere ---------

#: A sampled raster run of 1.5 s (the start of its job).
RASTER = (
    PRESETS["mems"]
    .with_values("scan", pattern="raster")
    .with_values("simulation", duration=1.5, window_start=0.5)
)


def _per_line_seconds(config) -> float:  # type: ignore[no-untyped-def]
    """Compute of one raster line run in full, metrics only: a run as long as the line."""
    line = job_duration(config.with_values("scan", lines=1))
    return run_cost(config.with_values("simulation", duration=line), trajectory=False)[1]


def test_the_job_limit_is_what_running_it_in_full_would_cost(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", "600")
    most = 600.0 / _per_line_seconds(RASTER)  # lines a full run could take in the limit
    check_run(RASTER.with_values("scan", lines=int(0.9 * most)))
    with pytest.raises(ParameterError) as refused:
        check_run(RASTER.with_values("scan", lines=int(1.1 * most) + 1))
    text = str(refused.value)
    assert text.startswith(f"scan.lines = {int(1.1 * most) + 1} is too large"), text
    allowed = int(text.rsplit("scan.lines <= ", 1)[1].split()[0])
    assert 0.9 * most <= allowed <= 1.1 * most, (allowed, most)
    check_job(RASTER.with_values("scan", lines=allowed))  # the limit it names is allowed
    with pytest.raises(ParameterError, match=r"^scan\.lines"):
        check_job(RASTER.with_values("scan", lines=allowed + 1))


def test_a_huge_raster_job_is_refused_alike_for_a_short_run_a_batch_and_the_full_job() -> None:
    """simulate (a run of its start), a batch, and compare (the whole job) say the same."""
    job = RASTER.with_values("scan", lines=10**9)
    whole = job_duration(RASTER.with_values("scan", lines=10**6))  # far too long already
    full = job.with_values("simulation", duration=whole)  # as compare runs a scenario
    messages = []
    for config, runs in ((job, 1), (job, 40), (full, 1)):
        start = time.perf_counter()
        with pytest.raises(ParameterError) as refused:
            check_run(config, runs=runs, trajectory=False)
        assert time.perf_counter() - start < 0.5
        messages.append(str(refused.value).split(":")[0])
    assert messages == ["scan.lines = 1000000000 is too large"] * 3
    with pytest.raises(ParameterError, match=r"^scan\.lines = 1000000000 .*allowed: scan\.lines"):
        simulate(job)


def test_lines_past_the_end_of_a_run_do_not_change_it() -> None:
    """Why refusing a job too long to run loses nothing: a run covers only its start."""
    covered = 1.5 / job_duration(RASTER.with_values("scan", lines=1))  # lines the run reaches
    few, many = (RASTER.with_values("scan", lines=n) for n in (int(covered) + 2, 10**5))
    assert (simulate(few).data == simulate(many).data).all()


def test_the_step_pattern_has_no_job_to_check() -> None:
    check_job(PRESETS["mems"].with_values("scan", lines=10**9))
