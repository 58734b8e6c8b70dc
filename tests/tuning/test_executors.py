"""Sweeps on a dask.distributed cluster equal in-process sweeps."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from scanvib.cli import main
from scanvib.cli.parsing import parse_grid
from scanvib.config.params import Config
from scanvib.errors import ConfigError
from scanvib.tuning.sweep import run_sweep

distributed = pytest.importorskip("distributed")

FAST = ["--duration", "0.3", "--dt", "5e-4", "--set", "simulation.window_start=0.1"]
GRID = ["controller.beta=10:160:5", "controller.alpha=30,60", "controller.kind=paper,passive"]


def fast(config: Config) -> Config:
    return config.with_values("simulation", duration=0.3, dt=5e-4, window_start=0.1)


@pytest.fixture(scope="module")
def cluster() -> Iterator[object]:
    """A threaded cluster on loopback TCP: one worker, two threads, no dashboard."""
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=False,
        protocol="tcp://",
        host="127.0.0.1",
        dashboard_address=None,
        # no dashboard; its bare HTTP server on a free loopback port, not 8787
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    ) as c:
        yield c


def grid_args() -> list[str]:
    return [arg for item in GRID for arg in ("--grid", item)]


def test_dask_sweep_equals_local_sweep(paper: Config, tmp_path: Path, cluster: object) -> None:
    local, remote = tmp_path / "local.csv", tmp_path / "remote.csv"
    run_sweep(fast(paper), local, grid=parse_grid(GRID), chunk_size=3)
    report = run_sweep(
        fast(paper),
        remote,
        grid=parse_grid(GRID),
        chunk_size=3,
        scheduler=cluster.scheduler_address,  # type: ignore[attr-defined]
    )
    assert report.n_runs == 20 and report.computed == 7
    assert remote.read_bytes() == local.read_bytes()


def test_cli_scheduler_flag_and_resume_across_backends(
    paper: Config, tmp_path: Path, cluster: object, capsys: pytest.CaptureFixture[str]
) -> None:
    local, remote = tmp_path / "local.parquet", tmp_path / "remote.parquet"
    argv = ["sweep", *FAST, *grid_args(), "--chunk-size", "4"]
    assert main([*argv, "--out", str(local)]) == 0
    # Start in-process, interrupted after one chunk; finish on the cluster.
    with pytest.raises(KeyError):
        run_sweep(
            fast(paper), remote, grid=parse_grid(GRID), chunk_size=4, on_chunk=lambda k: {}[k]
        )
    address = cluster.scheduler_address  # type: ignore[attr-defined]
    assert main([*argv, "--out", str(remote), "--scheduler", address]) == 0
    assert "1 chunks resumed" in capsys.readouterr().out
    assert remote.read_bytes() == local.read_bytes()


def test_local_worker_processes_equal_in_process(paper: Config, tmp_path: Path) -> None:
    local, remote = tmp_path / "local.csv", tmp_path / "remote.csv"
    grid = ["controller.beta=20,160", "simulation.dt=5e-4,2.5e-4"]
    run_sweep(fast(paper), local, grid=parse_grid(grid), chunk_size=2)
    run_sweep(fast(paper), remote, grid=parse_grid(grid), chunk_size=2, workers=1)
    assert remote.read_bytes() == local.read_bytes()


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out" / "s.csv"
    address = f"tcp://127.0.0.1:{closed_port()}"
    argv = ["sweep", *FAST, "--grid", "controller.beta=5,10", "--out", str(out)]
    status = main([*argv, "--scheduler", address, "--connect-timeout", "1"])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and "cannot reach the Dask scheduler" in err, err
    assert "Traceback" not in err
    assert not out.exists() and not out.with_suffix(".json").exists()
    assert not (tmp_path / "out" / "s.csv.parts").exists()


@pytest.mark.parametrize(
    ("scheduler", "workers"), [(None, None), ("tcp://127.0.0.1:1", 2), (None, 0)]
)
def test_client_arguments_are_checked(scheduler: str | None, workers: int | None) -> None:
    from scanvib.tuning.executors import dask_client

    with pytest.raises(ConfigError), dask_client(scheduler, workers):
        pass
