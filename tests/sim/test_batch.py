"""The batch kernel against single runs: the same bits, run by run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scanvib.config.params import Config
from scanvib.errors import ConfigError, ParameterError, SimulationError
from scanvib.sim.batch import RunTable, simulate_many
from scanvib.sim.metrics import METRIC_NAMES, compute_metrics
from scanvib.sim.simulate import simulate


def short(config: Config, **sim: float) -> Config:
    """A cheap variant: 0.6 s at a 0.5 ms step, scan window from 0.3 s."""
    values = {"duration": 0.6, "dt": 5e-4, "window_start": 0.3, **sim}
    return config.with_values("simulation", **values)


def variety(paper: Config) -> list[Config]:
    """Runs that differ in every section, including the time grid."""
    base = short(paper)
    return [
        base,
        base.with_values("controller", beta=5.0),
        base.with_values("controller", alpha=20.0, T=0.05),
        base.with_values("controller", feedforward=True),
        base.with_values("controller", kind="passive"),
        base.with_values("controller", kind="passive", passive_input=0.3),
        base.with_values("plant", linear=True),
        base.with_values("plant", d=0.2, ks_ms=1800.0, cs_ms=3.0, ct_mt=0.7, bt_mt=0.4),
        base.with_values("reference", omega=20.0, xi=0.7, speed=0.08),
        short(paper, dt=2e-4),
        short(paper, dt=1e-3, duration=0.9, window_start=0.45),
        short(paper, save_every=7),
        short(paper, save_every=50, window_start=0.59),  # one or two window samples
    ]


def single(config: Config) -> dict[str, float | None]:
    return compute_metrics(simulate(config))


def divergent(paper: Config) -> Config:
    """A passive run at the literal u = 29.2: the drive runs away past the bound."""
    config = short(paper, duration=3.0, window_start=1.0, divergence_bound=40.0)
    return config.with_values("controller", kind="passive", passive_input=29.2)


def test_batch_equals_single_runs_exactly(paper: Config) -> None:
    configs = variety(paper)
    batch = simulate_many(configs)
    assert len(batch) == len(configs)
    for i, config in enumerate(configs):
        expected = single(config)
        got = batch.run_metrics(i)
        assert got == expected, (i, got, expected)  # exact, not approximate
        assert math.isnan(batch.diverged_at[i])


def test_serial_path_and_threads_give_the_same_bits(paper: Config) -> None:
    configs = variety(paper)
    parallel = simulate_many(configs)
    serial = simulate_many(configs, parallel=False)
    one_thread = simulate_many(configs, threads=1)
    np.testing.assert_array_equal(parallel.metrics, serial.metrics)
    np.testing.assert_array_equal(parallel.metrics, one_thread.metrics)


def test_trajectories_equal_simulate_output(paper: Config) -> None:
    configs = [*variety(paper)[:3], short(paper, save_every=7), short(paper, dt=1e-3)]
    batch = simulate_many(configs, keep_trajectories=True)
    assert batch.trajectories is not None
    for config, data in zip(configs, batch.trajectories, strict=True):
        np.testing.assert_array_equal(data, simulate(config).data)
    assert simulate_many(configs).trajectories is None


def test_divergent_run_is_reported_and_does_not_stop_the_batch(paper: Config) -> None:
    bad = divergent(paper)
    with pytest.raises(SimulationError) as info:
        simulate(bad)
    t_fail = float(str(info.value).split("t = ")[1].split(" s")[0])
    good = short(paper)
    batch = simulate_many([good, bad, good], keep_trajectories=True)
    assert batch.diverged_at[1] == pytest.approx(t_fail, rel=1e-5)
    # The free drive moves at (b_t/c_t)·29.2 = 29.2 m/s after its 1/c_t = 1.8 s lag,
    # so it passes 40 m between 1.8 s and 3 s.
    assert 1.8 < batch.diverged_at[1] < 3.0
    assert np.all(np.isnan(batch.metrics[1]))
    assert batch.run_metrics(0) == single(good) == batch.run_metrics(2)
    assert np.all(np.isnan(batch.diverged_at[[0, 2]]))
    traj = batch.trajectories[1]  # type: ignore[index]
    assert traj[-1, 0] < batch.diverged_at[1] <= traj[-1, 0] + bad.simulation.dt * 1.0001


def test_reference_solver_rows_use_the_reference_path(paper: Config) -> None:
    ref = short(paper, duration=0.3, window_start=0.1, solver="reference", save_every=10)
    batch = simulate_many([short(paper), ref])
    assert batch.run_metrics(1) == single(ref)
    assert batch.run_metrics(0) == single(short(paper))


def test_sampled_controller_runs_equal_their_single_runs(paper: Config) -> None:
    sampled = short(paper).with_values("controller", sample_rate=1000.0)
    batch = simulate_many([short(paper), sampled])
    assert batch.run_metrics(1) == single(sampled)
    assert batch.run_metrics(0) == single(short(paper))
    assert batch.run_metrics(0) != batch.run_metrics(1)


def test_run_table_equals_config_list(paper: Config) -> None:
    base = short(paper)
    table = RunTable(
        base,
        {
            "controller.beta": [5.0, 160.0, 40.0],
            "simulation.dt": [5e-4, 2e-4, 1e-3],
            "controller.kind": ["paper", "passive", "paper"],
        },
    )
    configs = [
        base.with_values("controller", beta=5.0),
        base.with_values("controller", beta=160.0, kind="passive").with_values(
            "simulation", dt=2e-4
        ),
        base.with_values("controller", beta=40.0).with_values("simulation", dt=1e-3),
    ]
    assert table.configs() == configs
    from_table = simulate_many(table)
    from_tuple = simulate_many((base, dict(table.columns)))
    np.testing.assert_array_equal(from_table.metrics, simulate_many(configs).metrics)
    np.testing.assert_array_equal(from_table.metrics, from_tuple.metrics)
    assert from_table.column("vib_rms").shape == (3,)
    assert list(METRIC_NAMES).index("u_max") == 6  # column order is METRIC_NAMES


def test_run_table_rejects_bad_input(paper: Config) -> None:
    with pytest.raises(ConfigError):
        RunTable(paper, {"controller.gamma": [1.0]})
    with pytest.raises(ParameterError):
        RunTable(paper, {"controller.beta": [1.0], "controller.T": [0.1, 0.2]})
    with pytest.raises(ParameterError):
        RunTable(paper, {"controller.beta": [-1.0]}).configs()
