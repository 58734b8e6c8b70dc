"""`scanvib sweep`: grids, sample tables, output, resumption and bad input."""

from __future__ import annotations

import csv
import io
import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scanvib.cli import main
from scanvib.cli.parsing import parse_grid
from scanvib.config.params import Config
from scanvib.sim.metrics import METRIC_NAMES, compute_metrics
from scanvib.sim.simulate import simulate
from scanvib.tuning.sweep import run_sweep, sweep_bar

#: A cheap run: 0.3 s at a 0.5 ms step, window from 0.1 s.
FAST = ["--duration", "0.3", "--dt", "5e-4", "--set", "simulation.window_start=0.1"]


def cli(argv: list[str]) -> int:
    """``scanvib`` in-process; argparse errors exit through SystemExit."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def fast(config: Config) -> Config:
    return config.with_values("simulation", duration=0.3, dt=5e-4, window_start=0.1)


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def expected_row(config: Config) -> dict[str, float]:
    m = compute_metrics(simulate(config))
    return {k: math.nan if v is None else v for k, v in m.items()}


def assert_same(value: str, expected: float) -> None:
    got = float(value)
    assert (math.isnan(got) and math.isnan(expected)) or got == expected, (value, expected)


def files_in(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_grid_rows_are_the_cartesian_product_with_exact_metrics(
    paper: Config, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.csv"
    argv = ["sweep", *FAST, "--grid", "controller.beta=5:65:3", "--grid", "controller.T=0.05,0.1"]
    assert main([*argv, "--out", str(out), "--chunk-size", "4"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""  # not a terminal: no progress bar
    assert "wrote 6 runs" in captured.out
    rows = read_rows(out)
    header = out.read_text().splitlines()[0].split(",")
    assert header == ["controller.beta", "controller.T", *METRIC_NAMES, "diverged_at", "failure"]
    combos = list(itertools.product([5.0, 35.0, 65.0], [0.05, 0.1]))  # last key fastest
    assert [(float(r["controller.beta"]), float(r["controller.T"])) for r in rows] == combos
    for row, (beta, T) in zip(rows, combos, strict=True):
        want = expected_row(fast(paper).with_values("controller", beta=beta, T=T))
        for name in METRIC_NAMES:
            assert_same(row[name], want[name])
        assert row["diverged_at"] == "nan" and row["failure"] == ""
    assert files_in(tmp_path) == ["s.csv", "s.json"]  # the parts folder and the lock are gone


def test_samples_table_and_non_numeric_keys(paper: Config, tmp_path: Path) -> None:
    samples = tmp_path / "runs.csv"
    samples.write_text(
        "controller.kind,controller.beta,plant.linear\npaper,20,false\npassive,20,true\n"
        "paper,160,true\n"
    )
    out = tmp_path / "s.csv"
    assert main(["sweep", *FAST, "--samples", str(samples), "--out", str(out)]) == 0
    rows = read_rows(out)
    assert [(r["controller.kind"], r["controller.beta"], r["plant.linear"]) for r in rows] == [
        ("paper", "20.0", "false"),
        ("passive", "20.0", "true"),
        ("paper", "160.0", "true"),
    ]
    base = fast(paper)
    configs = [
        base.with_values("controller", beta=20.0),
        base.with_values("controller", kind="passive", beta=20.0).with_values("plant", linear=True),
        base.with_values("plant", linear=True),
    ]
    for row, config in zip(rows, configs, strict=True):
        want = expected_row(config)
        for name in METRIC_NAMES:
            assert_same(row[name], want[name])


def test_divergent_run_is_a_row_not_a_failure(paper: Config, tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    argv = ["sweep", "--controller", "passive", "--set", "simulation.divergence_bound=40"]
    argv += ["--dt", "1e-3", "--grid", "controller.passive_input=0.05,29.2", "--out", str(out)]
    assert main(argv) == 0
    rows = read_rows(out)
    assert rows[0]["diverged_at"] == "nan" and math.isfinite(float(rows[0]["vib_rms"]))
    # The free drive reaches 29.2 m/s after its 1/c_t = 1.8 s lag: past 40 m within 3 s.
    assert 1.8 < float(rows[1]["diverged_at"]) < 3.0
    assert all(math.isnan(float(rows[1][name])) for name in METRIC_NAMES)
    assert rows[0]["failure"] == "" and "diverged" in rows[1]["failure"]


class InterruptedSweepError(Exception):
    pass


def interrupt_after(k: int):  # type: ignore[no-untyped-def]
    seen = []

    def hook(chunk: int) -> None:
        seen.append(chunk)
        if len(seen) == k:
            raise InterruptedSweepError

    return hook


@pytest.mark.parametrize("suffix", ["csv", "parquet"])
def test_resume_after_interruption_gives_the_uninterrupted_rows(
    paper: Config, tmp_path: Path, suffix: str
) -> None:
    grid = ["controller.beta=10:160:7", "controller.alpha=30,60"]  # 14 runs, 5 chunks of 3
    whole, parted = tmp_path / f"whole.{suffix}", tmp_path / f"parted.{suffix}"
    run_sweep(fast(paper), whole, grid=parse_grid(grid), chunk_size=3)
    with pytest.raises(InterruptedSweepError):
        run_sweep(
            fast(paper), parted, grid=parse_grid(grid), chunk_size=3, on_chunk=interrupt_after(2)
        )
    assert not parted.exists()
    parts = tmp_path / f"parted.{suffix}.parts"
    assert files_in(parts) == [f"chunk-0000000.{suffix}", f"chunk-0000001.{suffix}"]
    # A crash in the middle of writing a chunk leaves only a hidden temporary file.
    (parts / f".chunk-0000002.{suffix}.x1y2.tmp").write_bytes(b"half a row")
    report = run_sweep(fast(paper), parted, grid=parse_grid(grid), chunk_size=3)
    assert (report.resumed, report.computed, report.n_chunks) == (2, 3, 5)
    assert parted.read_bytes() == whole.read_bytes()
    assert not parts.exists()
    if suffix == "parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(parted)
        assert table.num_rows == 14
        rows = read_rows_csv_twin(paper, tmp_path, grid)
        assert table.column("vib_rms").to_pylist() == [float(r["vib_rms"]) for r in rows]


def read_rows_csv_twin(paper: Config, tmp_path: Path, grid: list[str]) -> list[dict[str, str]]:
    twin = tmp_path / "twin.csv"
    run_sweep(fast(paper), twin, grid=parse_grid(grid), chunk_size=3)
    return read_rows(twin)


def test_rerun_of_a_complete_sweep_changes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.csv"
    argv = ["sweep", *FAST, "--grid", "controller.beta=5,10", "--out", str(out)]
    assert main(argv) == 0
    before = out.read_bytes(), out.stat().st_mtime_ns
    capsys.readouterr()
    assert main(argv) == 0
    assert "already complete" in capsys.readouterr().out
    assert (out.read_bytes(), out.stat().st_mtime_ns) == before


@pytest.mark.parametrize(
    "change",
    [
        ["--grid", "controller.beta=5,11"],  # other grid values
        ["--grid", "controller.beta=5,10", "--T", "0.2"],  # other base (a swept --beta is refused)
        ["--grid", "controller.beta=5,10", "--chunk-size", "2"],  # other chunking
    ],
)
def test_rerun_with_other_parameters_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: list[str]
) -> None:
    out = tmp_path / "s.csv"
    argv = ["sweep", *FAST, "--out", str(out)]
    run_sweep_cli_interrupted([*argv, "--grid", "controller.beta=5,10", "--chunk-size", "1"])
    manifest = (tmp_path / "s.json").read_bytes()
    capsys.readouterr()
    assert main([*argv, *change]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "different sweep" in err and "Traceback" not in err
    assert (tmp_path / "s.json").read_bytes() == manifest
    assert files_in(tmp_path / "s.csv.parts") == ["chunk-0000000.csv"]


def run_sweep_cli_interrupted(argv: list[str], after: int = 1) -> None:
    """Run the CLI's sweep but stop it (Ctrl-C) after ``after`` chunk files are written."""
    import scanvib.tuning.sweep as sweep_module

    original = sweep_module.SweepRunner.run

    def ctrl_c_after(k: int):  # type: ignore[no-untyped-def]
        seen = []

        def hook(chunk: int) -> None:
            seen.append(chunk)
            if len(seen) == k:
                raise KeyboardInterrupt

        return hook

    def run(self, executor=None, *, progress=None, on_chunk=None):  # type: ignore[no-untyped-def]
        return original(self, executor, progress=progress, on_chunk=ctrl_c_after(after))

    sweep_module.SweepRunner.run = run  # type: ignore[method-assign]
    try:
        assert main(argv) == 130  # interrupted
    finally:
        sweep_module.SweepRunner.run = original  # type: ignore[method-assign]


def test_existing_file_without_manifest_is_not_overwritten(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.csv"
    out.write_text("precious\n")
    assert main(["sweep", *FAST, "--grid", "controller.beta=5,10", "--out", str(out)]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert out.read_text() == "precious\n"
    assert files_in(tmp_path) == ["s.csv"]


@pytest.mark.parametrize(
    "grid",
    [
        ["--grid", "controller.beta=1:10:0"],  # count < 1
        ["--grid", "controller.beta=1:10:-2"],
        ["--grid", "controller.beta=1:10:2.5"],  # count not an integer
        ["--grid", "controller.gamma=1:10:3"],  # unknown key
        ["--grid", "control.beta=1,2"],  # unknown section
        ["--grid", "beta=1,2"],  # not section.key
        ["--grid", "controller.beta=10:1:3"],  # stop < start
        ["--grid", "controller.beta=1:abc:3"],  # non-numeric
        ["--grid", "controller.beta=1,abc"],
        ["--grid", "controller.beta=1:2"],  # malformed range
        ["--grid", "controller.beta"],  # no values
        ["--grid", "controller.beta=-5,5"],  # out of range for the field
        ["--grid", "simulation.save_every=1:2:3"],  # 1.5 is not an integer
        # Each value is valid alone; dt = 0.25 s with duration = 0.2 s is not.
        ["--grid", "simulation.dt=0.001,0.25", "--grid", "simulation.duration=0.3,0.2"],
        ["--grid", "controller.beta=1,2", "--grid", "controller.beta=3"],  # repeated key
        [],  # neither --grid nor --samples
        ["--samples", "missing.csv"],
        ["--grid", "controller.beta=1,2", "--chunk-size", "0"],
        ["--grid", "controller.beta=1,2", "--chunk-size", "x"],  # argparse type error
    ],
)
def test_bad_grid_is_one_line_exit_2_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], grid: list[str]
) -> None:
    out = tmp_path / "out" / "s.csv"
    status = cli(["sweep", *FAST, *grid, "--out", str(out)])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and err.startswith("scanvib"), err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists() or files_in(tmp_path / "out") == []


def test_bad_samples_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cases = {
        "ragged.csv": "controller.beta,controller.T\n5,0.1\n6\n",
        "unknown.csv": "controller.gamma\n5\n",
        "text.csv": "controller.beta\nfast\n",
        "empty.csv": "controller.beta\n",
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        out = tmp_path / f"{name}.out.csv"
        assert main(["sweep", *FAST, "--samples", str(tmp_path / name), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, (name, err)
        assert not out.exists()


def test_progress_bar_only_on_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.delenv("CI", raising=False)  # the terminal rule; CI turns bars off (below)
    tty, pipe = Terminal(), io.StringIO()
    for stream in (tty, pipe):
        bar = sweep_bar(10, 0, file=stream)
        bar.update(4)
        bar.close()
    assert "4/10 runs" in tty.getvalue() and tty.getvalue().endswith("\n")
    assert pipe.getvalue() == ""
    monkeypatch.setenv("CI", "true")
    ci = Terminal()
    with sweep_bar(10, 0, file=ci) as bar:
        bar.update(4)
    assert ci.getvalue() == ""


def test_resumed_sweep_bar_starts_at_the_finished_runs() -> None:
    forced = io.StringIO()
    with sweep_bar(10, 6, enabled=True, file=forced) as bar:
        bar.update(4)
    assert "6/10 runs" in forced.getvalue() and "10/10 runs" in forced.getvalue()


def test_auto_progress_writes_nothing_to_a_captured_stderr(
    paper: Config, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_sweep(
        fast(paper), tmp_path / "s.csv", grid=parse_grid(["controller.beta=5,10"]), chunk_size=1
    )
    assert capsys.readouterr().err == ""
    run_sweep(fast(paper), tmp_path / "t.csv", grid=parse_grid(["controller.beta=5,10"]),
              chunk_size=1, progress=True)  # fmt: skip
    assert "2/2 runs" in capsys.readouterr().err


def test_default_path_imports_neither_dask_nor_pyarrow(tmp_path: Path) -> None:
    code = (
        "import sys; from scanvib.cli import main; "
        f"s = main(['sweep', *{FAST!r}, '--grid', 'controller.beta=5,10', "
        f"'--out', {str(tmp_path / 's.csv')!r}]); "
        "print(s, sorted(m for m in sys.modules if m.split('.')[0] in ('dask', "
        "'distributed', 'pyarrow')))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.splitlines()[-1] == "0 []"


def test_float_values_round_trip_exactly(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    assert main(["sweep", *FAST, "--grid", "controller.beta=1:2:7", "--out", str(out)]) == 0
    betas = [float(r["controller.beta"]) for r in read_rows(out)]
    assert betas == list(np.linspace(1.0, 2.0, 7))


# --- issue 11: sizes before work ---------------------------------------------------------


def one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("scanvib: error: "), err
    assert "Traceback" not in err
    return err


@pytest.fixture
def no_axis_built(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if any grid axis is materialised (the size check must come first)."""
    import scanvib.tuning.grid as grid_module

    def refuse(self):  # type: ignore[no-untyped-def]
        raise AssertionError(f"axis {self.key} of {self.count} values was built")

    monkeypatch.setattr(grid_module.Axis, "values", refuse)


@pytest.mark.parametrize(
    ("grid", "runs"),
    [
        (["plant.d=0:1:1000000000"], 10**9),  # one axis of 1e9 points
        (["plant.d=0:1:100000", "controller.beta=1:100:100000"], 10**10),  # a product
        (["plant.d=0:1:2000", "controller.beta=1:100:2000", "controller.T=0.05:0.2:2000"], 8e9),
        (["plant.d=0:1:1000000", "controller.alpha=1,2,3,4,5,6,7,8,9,10"], 10**7),
    ],
)
def test_huge_grid_is_refused_before_it_is_built(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_axis_built: None, grid: list, runs: float
) -> None:
    out = tmp_path / "out" / "s.csv"
    argv = ["sweep", "--grid", grid[0]]
    for item in grid[1:]:
        argv += ["--grid", item]
    import time as _time

    start = _time.perf_counter()
    assert cli([*argv, "--out", str(out)]) == 2
    assert _time.perf_counter() - start < 5.0  # in-process: no grid, no run
    err = one_line_error(capsys)
    assert "too large" in err and "limit" in err
    # The message names the count (a product of the axis lengths) or the axis.
    assert f"{int(runs)} runs" in err or f"{int(runs)} values" in err, err
    assert not (tmp_path / "out").exists() or files_in(tmp_path / "out") == []


def test_grid_time_estimate_is_runs_times_the_cost_of_one(
    paper: Config, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Runs × (steps × the budget's per-step time + the per-config cost) against the limit."""
    from scanvib.errors import ParameterError
    from scanvib.sim.budget import SECONDS_PER_RK4_STEP
    from scanvib.tuning.grid import SECONDS_PER_CONFIG, Axis, Sweep

    per_run = (0.3 / 5e-4) * SECONDS_PER_RK4_STEP + SECONDS_PER_CONFIG
    monkeypatch.setenv("SCANVIB_TIME_LIMIT", "1.0")
    fits = int(0.9 / per_run)  # 90 % of the limit
    over = int(1.1 / per_run) + 1
    assert len(Sweep.from_grid(fast(paper), [Axis.linspace("plant.d", 0, 1, fits)])) == fits
    with pytest.raises(ParameterError, match=f"the sweep grid of {over} runs .* compute"):
        Sweep.from_grid(fast(paper), [Axis.linspace("plant.d", 0, 1, over)])
    # The estimate follows the runs' own durations, not only the base's.
    with pytest.raises(ParameterError, match="compute"):
        Sweep.from_grid(
            fast(paper),
            [Axis.linspace("plant.d", 0, 1, fits), Axis.listing("simulation.duration", [0.3, 3.0])],
        )


def test_one_run_too_large_in_a_grid_names_its_field(
    paper: Config, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "s.csv"
    argv = ["sweep", *FAST, "--grid", "simulation.duration=0.3,1e9", "--out", str(out)]
    assert cli(argv) == 2
    err = one_line_error(capsys)
    assert "simulation.duration = 1e+09 s" in err
    assert files_in(tmp_path) == []


def test_chunk_too_large_for_memory_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from scanvib.tuning.grid import BYTES_PER_CONFIG
    from scanvib.tuning.sweep import CELL_BYTES

    columns = 1 + len(METRIC_NAMES) + 2
    monkeypatch.setenv("SCANVIB_MEMORY_LIMIT", str(500 * (BYTES_PER_CONFIG + CELL_BYTES * columns)))
    out = tmp_path / "s.csv"
    argv = ["sweep", *FAST, "--grid", "plant.d=0:1:1000", "--out", str(out)]
    assert cli([*argv, "--chunk-size", "1000"]) == 2
    assert "chunk_size = 1000 (1000 runs in memory at once)" in one_line_error(capsys)
    assert files_in(tmp_path) == []
    from scanvib.tuning.grid import Axis, Sweep
    from scanvib.tuning.sweep import SweepRunner

    sweep = Sweep.from_grid(fast(PRESETS_PAPER()), [Axis.linspace("plant.d", 0, 1, 1000)])
    assert SweepRunner(sweep, out, chunk_size=400).chunk_size == 400  # 400 runs fit


def PRESETS_PAPER() -> Config:  # noqa: N802 - a fixture-free twin of `paper`
    from scanvib.config.params import PRESETS

    return PRESETS["paper"]


def test_table_larger_than_the_free_disk_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import shutil

    import scanvib.tuning.sweep as sweep_module

    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(sweep_module.shutil, "disk_usage", lambda _: usage._replace(free=10_000))
    out = tmp_path / "s.csv"
    assert cli(["sweep", *FAST, "--grid", "plant.d=0:1:100", "--out", str(out)]) == 2
    err = one_line_error(capsys)
    assert "100 runs" in err and "of disk" in err and "10 kB free" in err
    assert files_in(tmp_path) == []


def test_samples_file_size_is_checked_before_reading(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import scanvib.tuning.grid as grid_module

    samples = tmp_path / "runs.csv"
    samples.write_text("controller.beta\n" + "".join(f"{5 + i}\n" for i in range(200)))
    size = samples.stat().st_size
    monkeypatch.setenv("SCANVIB_MEMORY_LIMIT", str(size * grid_module.SAMPLES_MEMORY_FACTOR / 2))
    opened = []
    real_open = Path.open

    def spy(self, *a, **k):  # type: ignore[no-untyped-def]
        opened.append(self)
        return real_open(self, *a, **k)

    monkeypatch.setattr(Path, "open", spy)
    out = tmp_path / "s.csv"
    assert cli(["sweep", *FAST, "--samples", str(samples), "--out", str(out)]) == 2
    assert samples not in opened  # refused from its size alone
    err = one_line_error(capsys)
    assert f"samples file {str(samples)!r}" in err and "memory" in err
    assert files_in(tmp_path) == ["runs.csv"]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"controller.beta\n\xff\xfe5\n", "not UTF-8"),
        (None, "not a regular file"),  # a folder
        (b"controller.beta\n5\n\xe9\n", "not UTF-8"),  # Latin-1 text
    ],
)
def test_unreadable_samples_files_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes | None, message: str
) -> None:
    samples = tmp_path / "runs.csv"
    if content is None:
        samples.mkdir()
    else:
        samples.write_bytes(content)
    out = tmp_path / "s.csv"
    assert cli(["sweep", *FAST, "--samples", str(samples), "--out", str(out)]) == 2
    assert message in one_line_error(capsys)
    assert not out.exists()


def test_special_file_as_samples_is_refused_at_once(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "s.csv"
    assert cli(["sweep", *FAST, "--samples", "/dev/zero", "--out", str(out)]) == 2
    assert "not a regular file" in one_line_error(capsys)


def test_samples_file_with_a_bom_is_read(paper: Config, tmp_path: Path) -> None:
    samples = tmp_path / "runs.csv"
    samples.write_bytes("\ufeffcontroller.beta\n5\n10\n".encode())
    out = tmp_path / "s.csv"
    assert main(["sweep", *FAST, "--samples", str(samples), "--out", str(out)]) == 0
    assert [float(r["controller.beta"]) for r in read_rows(out)] == [5.0, 10.0]


# --- issue 11: locks, honest counts, leftovers --------------------------------------------


def test_second_sweep_on_the_same_out_is_refused_while_the_first_holds_the_lock(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from scanvib.tuning.lock import sweep_lock

    out = tmp_path / "s.csv"
    argv = ["sweep", *FAST, "--grid", "controller.beta=5,10", "--out", str(out)]
    with sweep_lock(out) as lock:
        assert lock.name == "s.csv.lock" and lock.exists()
        assert cli(argv) == 2
        err = one_line_error(capsys)
        assert f"another sweep is writing {str(out)!r}" in err
        assert files_in(tmp_path) == ["s.csv.lock"]  # no manifest, no parts folder
    assert files_in(tmp_path) == []  # the lock is removed when released
    assert cli(argv) == 0
    assert files_in(tmp_path) == ["s.csv", "s.json"]


HOLD_LOCK = """
import fcntl, os, sys, time
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT, 0o666)
os.write(fd, b"scanvib sweep lock\\npid %d\\n" % os.getpid())
fcntl.flock(fd, fcntl.LOCK_EX)
print("locked", flush=True)
time.sleep(120)
"""


def test_lock_of_a_killed_sweep_does_not_block_the_next(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.csv"
    lock = tmp_path / "s.csv.lock"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_LOCK, str(lock)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        argv = ["sweep", *FAST, "--grid", "controller.beta=5,10", "--out", str(out)]
        assert cli(argv) == 2  # another process holds it
        assert "another sweep is writing" in one_line_error(capsys)
        holder.kill()  # like kill -9: no cleanup, the lock file stays
        holder.wait(timeout=30)
        assert lock.exists()
        assert cli(argv) == 0  # the lock died with its process
        assert files_in(tmp_path) == ["s.csv", "s.json"]
    finally:
        holder.kill()
        holder.wait(timeout=30)


def test_foreign_file_in_the_place_of_the_lock_is_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.csv"
    (tmp_path / "s.csv.lock").write_text("my notes\n")
    assert cli(["sweep", *FAST, "--grid", "controller.beta=5,10", "--out", str(out)]) == 2
    assert "not written by scanvib" in one_line_error(capsys)
    assert (tmp_path / "s.csv.lock").read_text() == "my notes\n"


def test_two_sweeps_at_once_never_crash_or_mix(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    argv = ["-m", "scanvib", "sweep", *FAST, "--grid", "controller.beta=5:160:120"]
    argv += ["--chunk-size", "4", "--out", str(out)]
    procs = [
        subprocess.Popen(
            [sys.executable, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for _ in range(2)
    ]
    done = [p.communicate(timeout=600) for p in procs]
    codes = [p.returncode for p in procs]
    assert sorted(codes) in ([0, 0], [0, 2]), (codes, done)
    for (_, stderr), code in zip(done, codes, strict=True):
        assert "Traceback" not in stderr
        if code == 2:
            assert "another sweep is writing" in stderr and stderr.count("\n") == 1
    assert len(read_rows(out)) == 120
    assert files_in(tmp_path) == ["s.csv", "s.json"]  # no parts folder, no lock left


def test_interrupted_sweep_resumes_and_reports_the_rows_in_the_file(
    paper: Config,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import scanvib.tuning.sweep as sweep_module

    grid = ["--grid", "controller.beta=10:160:7", "--grid", "controller.alpha=30,60"]  # 14 runs
    whole, parted = tmp_path / "whole.csv", tmp_path / "parted.csv"
    assert main(["sweep", *FAST, *grid, "--chunk-size", "3", "--out", str(whole)]) == 0
    original, calls = sweep_module.compute_chunk, []

    def ctrl_c_on_third(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(sweep_module, "compute_chunk", ctrl_c_on_third)
    argv = ["sweep", *FAST, *grid, "--chunk-size", "3", "--out", str(parted)]
    assert main(argv) == 130
    parts = tmp_path / "parted.csv.parts"
    assert files_in(parts) == ["chunk-0000000.csv", "chunk-0000001.csv"]
    assert not parted.exists() and not (tmp_path / "parted.csv.lock").exists()
    monkeypatch.setattr(sweep_module, "compute_chunk", original)
    # A chunk that lost a row (a damaged file) is refused, named, and left as it is ...
    lines = (parts / "chunk-0000001.csv").read_text().splitlines(keepends=True)
    (parts / "chunk-0000001.csv").write_text("".join(lines[:-1]))
    damaged = (parts / "chunk-0000001.csv").read_bytes()
    capsys.readouterr()
    assert main(argv) == 2
    err = one_line_error(capsys)
    assert "chunk-0000001.csv" in err and "damaged" in err, err
    assert files_in(parts) == ["chunk-0000000.csv", "chunk-0000001.csv"]
    assert (parts / "chunk-0000001.csv").read_bytes() == damaged and not parted.exists()
    # ... and once the user removes it, as the message says, it is computed again.
    (parts / "chunk-0000001.csv").unlink()
    assert main(argv) == 0
    printed = capsys.readouterr().out
    rows = read_rows(parted)
    assert len(rows) == 14 and f"wrote {len(rows)} runs" in printed, printed
    assert "1 chunks resumed" in printed  # chunk 0 only; chunk 1 was redone
    assert parted.read_bytes() == whole.read_bytes()  # no lost or repeated rows
    pairs = [(r["controller.beta"], r["controller.alpha"]) for r in rows]
    assert len(set(pairs)) == 14
    capsys.readouterr()
    assert main(argv) == 0
    assert "already complete (14 runs)" in capsys.readouterr().out


def test_files_of_the_user_in_the_parts_folder_are_refused_and_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.csv"
    argv = ["sweep", *FAST, "--grid", "controller.beta=5,10,20", "--chunk-size", "1"]
    run_sweep_cli_interrupted([*argv, "--out", str(out)])
    parts = tmp_path / "s.csv.parts"
    (parts / "notes.txt").write_text("mine\n")
    (parts / "chunk-0000000.csv.bak").write_text("also mine\n")
    capsys.readouterr()
    for name in ("chunk-0000000.csv.bak", "notes.txt"):  # each named in turn, none removed
        assert main([*argv, "--out", str(out)]) == 2
        err = one_line_error(capsys)
        assert f"s.csv.parts/{name}'" in err and "not a file the sweep writes" in err, err
        assert (parts / name).exists() and not out.exists()
        (parts / name).rename(tmp_path / name)
    assert files_in(parts) == ["chunk-0000000.csv"]
    assert main([*argv, "--out", str(out)]) == 0
    assert not parts.exists()
    assert (tmp_path / "notes.txt").read_text() == "mine\n"
    assert len(read_rows(out)) == 3


def test_unstable_run_is_flagged_with_its_reason_and_counted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from scanvib.analysis.stability import max_real_part
    from scanvib.config.params import PRESETS

    assert max_real_part(PRESETS["paper"].with_values("controller", alpha=5000.0)) > 0
    out = tmp_path / "s.csv"
    argv = ["sweep", *FAST, "--grid", "controller.alpha=60,5000", "--out", str(out)]
    assert main(argv) == 0
    rows = read_rows(out)
    assert rows[0]["failure"] == "" and rows[0]["diverged_at"] == "nan"
    assert rows[1]["failure"] != "" and math.isfinite(float(rows[1]["diverged_at"]))
    assert all(math.isnan(float(rows[1][name])) for name in METRIC_NAMES)
    assert "1 diverged" in capsys.readouterr().out
    import json

    assert json.loads((tmp_path / "s.json").read_text())["diverged"] == 1


def test_one_costly_value_among_many_is_found_at_a_corner(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """1 run in 3001 is 1e9 s long: the 256 random draws miss it 92 % of the time, the
    corners of the grid never."""
    out = tmp_path / "s.csv"
    durations = ",".join(f"{0.3 + 1e-4 * i:.4f}" for i in range(3000)) + ",1e9"
    argv = ["sweep", *FAST, "--grid", f"simulation.duration={durations}", "--out", str(out)]
    assert cli(argv) == 2
    assert "simulation.duration = 1e+09 s" in one_line_error(capsys)
    assert files_in(tmp_path) == []


def test_the_library_takes_axes_and_names_fields(paper: Config) -> None:
    from scanvib.errors import ConfigError
    from scanvib.tuning.grid import Axis, Sweep

    # linspace's ends are exact and its inner values those of start + i·(stop - start)/(n - 1)
    assert Axis.linspace("controller.beta", 10, 20, 5).values() == (10.0, 12.5, 15.0, 17.5, 20.0)
    for bad, words in [
        (lambda: Axis.linspace("controller.beta", 3, 2, 2), "sweep.grid controller.beta stop"),
        (lambda: Axis.linspace("controller.beta", 1, 2, 0), "sweep.grid controller.beta count"),
        (lambda: Axis.linspace("controller.beta", 1, math.inf, 2), "span"),
        (lambda: Axis.listing("controller.beta", []), "lists 0 values"),
        (lambda: Axis.listing("controller.nope", [1]), "unknown key controller.nope"),
    ]:
        with pytest.raises(ConfigError, match=words):
            bad()
    twice = [Axis.listing("controller.beta", [1, 2]), Axis.listing("controller.beta", [3])]
    with pytest.raises(
        ConfigError, match=r"^sweep\.grid key controller\.beta is given more than once"
    ):
        Sweep.from_grid(fast(paper), twice)
    with pytest.raises(ConfigError, match=r"^sweep\.grid and sweep\.samples are both given"):
        run_sweep(fast(paper), "x.csv")


@pytest.mark.parametrize("suffix", ["csv", "parquet"])
def test_a_sampled_rig_sweep_resumes_with_no_lost_or_repeated_rows(
    tmp_path: Path, suffix: str
) -> None:
    """The rig loop (mems sensors, random plate, |u| <= 0.3) through the batch kernel, resumed."""
    from scanvib.config.params import PRESETS

    base = PRESETS["mems"].with_values("simulation", duration=1.2, window_start=1.0)
    base = base.with_values("surface", profile="random").with_values("actuator", u_max=0.3)
    grid = parse_grid(["sensors.seed=0:6:7", "controller.beta=80,160"])  # 14 runs
    whole, parted = tmp_path / f"whole.{suffix}", tmp_path / f"parted.{suffix}"
    run_sweep(base, whole, grid=grid, chunk_size=4)
    with pytest.raises(InterruptedSweepError):
        run_sweep(base, parted, grid=grid, chunk_size=4, on_chunk=interrupt_after(2))
    report = run_sweep(base, parted, grid=grid, chunk_size=4)
    assert (report.resumed, report.computed, report.n_chunks) == (2, 2, 4)
    assert parted.read_bytes() == whole.read_bytes()
    if suffix == "csv":  # every row once, each equal to its single run
        rows = list(csv.DictReader(whole.open()))
        pairs = [(float(r["sensors.seed"]), float(r["controller.beta"])) for r in rows]
        assert len(pairs) == 14 == len(set(pairs))
        r = rows[5]
        one = base.with_values("sensors", seed=int(float(r["sensors.seed"]))).with_values(
            "controller", beta=float(r["controller.beta"])
        )
        assert float(r["vib_rms"]) == compute_metrics(simulate(one))["vib_rms"]
