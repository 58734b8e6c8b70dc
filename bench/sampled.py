"""Benchmarks of the sampled rig loop (issue 13, points 5 and 6), used by ``bench/run.py``.

Every figure is a ratio against a baseline measured in the same run:

* ``bench/loop_sampled.c``: the sampled loop as plain C (one thread), fed the
  design matrices, plant, sensors, plate and command that scanvib computes for
  the same configuration (:func:`c_input`), checked against scanvib first
  (:func:`bench_sampled_check`);
* ``bench/loop_rk4.c``: the continuous loop as plain C, for the 2,000-run sweep;
* the 1,000-run 3 s sweep, for the memory and wall time of the larger sweeps.

Only scanvib's public API is used, so that the benchmarks keep working while
the sampled batch kernel is replaced.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from scanvib.config.params import PRESETS, Config
from scanvib.config.sensor_limits import noise_std, sensor_rates
from scanvib.discrete.sampled import design_discrete, substeps
from scanvib.model.loop import COLUMNS, pack
from scanvib.rig.scan import speed_command
from scanvib.rig.surface import disturbance_table
from scanvib.sim.batch import simulate_many
from scanvib.sim.metrics import compute_metrics
from scanvib.sim.simulate import simulate

__all__ = [
    "C_SWEEP_RUNS",
    "bench_memory_sampled",
    "bench_sampled_check",
    "bench_sampled_cost",
    "bench_scaling",
    "bench_startup_sweep",
    "bench_sweep",
    "c_input",
    "compile_c",
    "mems_runs",
    "run_c",
    "timed",
]

HERE = Path(__file__).resolve().parent
SCANVIB = [sys.executable, "-m", "scanvib"]
XS = COLUMNS.index("rel_pos")
#: The sweep of point 3: the mems preset on a random plate with |u| ≤ 0.3, 3 s runs.
SWEEP_SETS = ("surface.profile=random", "actuator.u_max=0.3")
C_SWEEP_RUNS = 2000


def compile_c(source: str, folder: Path) -> Path | None:
    """``gcc -O2`` one of the C baselines of this folder; None without gcc."""
    gcc = shutil.which("gcc")
    if gcc is None:
        return None
    exe = folder / Path(source).stem
    cmd = [gcc, "-O2", "-o", str(exe), str(HERE / source), "-lm"]
    subprocess.run(cmd, check=True)
    return exe


def mems_runs(n: int, *, surface: str = "none", u_max: float = math.inf) -> list[Config]:
    """``n`` sampled mems runs of 3 s at 1 kHz, dt 0.1 ms, sensor seeds 0 … n-1."""
    base = PRESETS["mems"].with_values("surface", profile=surface)
    base = base.with_values("actuator", u_max=u_max)
    return [base.with_values("sensors", seed=i) for i in range(n)]


def _block(name: str, values: Any) -> str:
    flat = np.atleast_1d(np.asarray(values, dtype=float)).ravel()
    return f"{name} {flat.size} " + " ".join(repr(float(v)) for v in flat)


def c_input(config: Config, seeds: Sequence[int]) -> str:
    """The input file of ``bench/loop_sampled.c`` for ``config`` and these noise seeds.

    Parameters
    ----------
    config : Config
        A sampled configuration (``controller.sample_rate`` > 0); all runs
        share it but for the sensor seed.
    seeds : sequence of int
        The ``sensors.seed`` of each run.

    Returns
    -------
    str
        Blocks ``name count values...`` in the order the C program reads them:
        the plant (:func:`scanvib.model.loop.pack`), the design record
        (:func:`scanvib.discrete.sampled.design_discrete`), the sensors, the
        plate's disturbance table, the sub-steps and the speed command.
    """
    p = pack(config)
    d = design_discrete(config)
    rec = d.record()
    sens = config.sensors
    rate = 1.0 / d.period
    n = max(1, round(config.simulation.duration / d.period))
    rates = sensor_rates(sens, rate)
    own = (sens.drive_acc_rate, sens.head_acc_rate)
    n_cal = [round(sens.calibration_time * r) if sens.calibrate_bias else 0 for r in rates]
    table = disturbance_table(config.surface)
    plant = [
        p[k]
        for k in (
            "bt_mt",
            "ct_mt",
            "ks_ms",
            "cs_ms",
            "d",
            "friction_static",
            "friction_coulomb",
            "friction_viscous",
        )
    ]
    lines = [
        _block("plant", plant),
        _block("stick_velocity", p["stick_velocity"]),
        _block("friction", p["friction"]),
        _block("linear", p["linear"]),
        _block("Ad", rec.Ad),
        _block("Bd", rec.Bd),
        _block("Cu", rec.Cu),
        _block("Du", rec.Du),
        _block("Fu", rec.Fu),
        _block("clip", rec.clip),
        *(_block(k, getattr(rec, k)) for k in ("h", "u_max", "rate_max", "spike", "initial_u")),
        *(_block(k, getattr(rec, k)) for k in ("stuck", "recover", "anti_windup", "monitor")),
        _block("delay", config.controller.delay),
        _block("sensors", sens.enabled),
        _block("bias", [sens.drive_acc_bias, sens.head_acc_bias]),
        _block("scale", [sens.drive_acc_scale, sens.head_acc_scale]),
        _block("lsb", [sens.drive_acc_lsb, sens.head_acc_lsb]),
        _block("range", [sens.drive_acc_range, sens.head_acc_range]),
        _block("period", [1.0 / r if o else 0.0 for r, o in zip(rates, own, strict=True)]),
        _block(
            "sigma",
            [noise_std(sens.drive_acc_noise, rates[0]), noise_std(sens.head_acc_noise, rates[1])],
        ),
        _block("n_cal", n_cal),
        _block("encoder_resolution", sens.encoder_resolution),
        _block("x0", table.x0),
        _block("dx", table.dx),
        _block("surface", table.accel),
        _block("n_sub", substeps(d.period, config.simulation.dt)),
        _block("window_start", config.simulation.window_start),
        _block("bound", config.simulation.divergence_bound),
        _block("command", speed_command(config, rate, n)),
        f"seeds {len(seeds)} " + " ".join(str(int(s)) for s in seeds),
    ]
    return "\n".join(lines) + "\n"


def run_c(
    exe: Path, config: Config, seeds: Sequence[int], repeats: int, trajectory: bool = False
) -> dict[str, Any]:
    """Run ``bench/loop_sampled.c`` on these seeds: best wall time and per-run results."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "input.txt"
        path.write_text(c_input(config, seeds))
        args = [str(exe), str(path), str(repeats)]
        traj = Path(tmp) / "traj.txt"
        if trajectory:
            args.append(str(traj))
        lines = subprocess.run(args, capture_output=True, text=True, check=True).stdout.split("\n")
        xs = np.loadtxt(traj) if trajectory else None
    seconds = float(lines[0].split()[0])
    rows = np.array([[float(v) for v in line.split()] for line in lines[1:] if line.strip()])
    return {
        "seconds": seconds,
        "vib_rms": rows[:, 1],
        "vib_peak": rows[:, 2],
        "final_rel_pos": rows[:, 3],
        "final_drive_vel": rows[:, 4],
        "fail": rows[:, 5],
        "rel_pos": xs,
    }


def best(fn: Any, repeats: int) -> float:
    """Best wall time of ``repeats`` calls, in s."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_sampled_check(exe: Path, n_seeds: int = 20) -> dict[str, Any]:
    """C against scanvib: ideal sensors on a flat plate (x̃_s), then the MEMS sensors (vib_rms).

    With ideal measurements and no plate there is no noise and no libm call,
    so the two must agree to rounding (relative 1e-9 is the brief's bound);
    the final x̃_s on a random plate (ideal sensors) checks the table lookup.
    With the sensors on, the noise generators of the two may differ while
    scanvib's is being replaced: the mean vib_rms over ``n_seeds`` seeds is
    compared (OK within 3 %), with the z-score of the difference of the means
    against its standard error for independent streams; once both use the
    generator of :mod:`scanvib.rig.noise` the runs agree bit for bit.
    """
    ideal = PRESETS["mems"].with_values("sensors", enabled=False)
    data = simulate(ideal).data
    n_sub = substeps(design_discrete(ideal).period, ideal.simulation.dt)
    py_xs = data[::n_sub, XS]
    c = run_c(exe, ideal, [0], 1, trajectory=True)
    c_xs = c["rel_pos"]
    peak = float(np.max(np.abs(py_xs)))
    traj_err = float(np.max(np.abs(c_xs - py_xs)) / peak) if c_xs.shape == py_xs.shape else math.inf
    final_err = abs(float(c_xs[-1]) - float(py_xs[-1])) / abs(float(py_xs[-1]))
    py_vib_ideal = float(compute_metrics(simulate(ideal))["vib_rms"])
    plate = ideal.with_values("surface", profile="random")  # the table lookup, no libm either
    plate_py = simulate(plate).data[-1, XS]
    plate_c = run_c(exe, plate, [0], 1)["final_rel_pos"][0]
    configs = mems_runs(n_seeds)
    py_vib = np.array([compute_metrics(simulate(cf))["vib_rms"] for cf in configs])
    cs = run_c(exe, configs[0], list(range(n_seeds)), 1)
    diff = cs["vib_rms"] - py_vib
    rel = float(cs["vib_rms"].mean() / py_vib.mean() - 1.0)
    # standard error of the mean difference, as if the two noise streams were independent
    se = float(np.sqrt(cs["vib_rms"].var(ddof=1) + py_vib.var(ddof=1)) / np.sqrt(n_seeds))
    return {
        "ideal_rel_pos_max_rel_error": traj_err,
        "ideal_final_rel_pos_rel_error": final_err,
        "ideal_identical_bits": bool(np.array_equal(c_xs, py_xs)),
        "ideal_vib_rms_scanvib": py_vib_ideal,
        "ideal_vib_rms_c": float(c["vib_rms"][0]),
        "ideal_random_plate_final_rel_pos_rel_error": abs(plate_c / plate_py - 1.0),
        "ideal_ok": traj_err <= 1e-9 and abs(plate_c / plate_py - 1.0) <= 1e-9,
        "sensors_seeds": n_seeds,
        "sensors_vib_rms_scanvib_mean": float(py_vib.mean()),
        "sensors_vib_rms_c_mean": float(cs["vib_rms"].mean()),
        "sensors_vib_rms_rel_diff": rel,
        "sensors_vib_rms_diff_z": float(diff.mean() / se) if se > 0.0 else 0.0,
        "sensors_vib_rms_max_rel_diff_per_seed": float(np.max(np.abs(diff) / py_vib)),
        "sensors_identical_bits": bool(np.array_equal(cs["vib_rms"], py_vib)),
        "sensors_ok": abs(rel) <= 0.03,
    }


def bench_sampled_cost(exe: Path, n: int, repeats: int) -> dict[str, Any]:
    """Per-run cost, one thread: ``simulate_many(parallel=False)`` on n mems runs vs the C loop.

    ``seconds_per_run_scanvib`` is the wall time of the call over n; the
    marginal cost (the time of 2n runs minus that of n, over n) leaves out
    what a call costs once, whatever its size (the C program's set-up, done
    by Python, is not timed either).
    """
    configs = mems_runs(2 * n)
    simulate_many(configs[:2], parallel=False)  # load or compile the kernels
    t_n = best(lambda: simulate_many(configs[:n], parallel=False), repeats)
    t_2n = best(lambda: simulate_many(configs, parallel=False), repeats)
    c = run_c(exe, configs[0], list(range(n)), max(3, repeats))
    t_c = c["seconds"] / n
    return {
        "runs": n,
        "seconds_per_run_scanvib": t_n / n,
        "seconds_per_run_scanvib_marginal": (t_2n - t_n) / n,
        "seconds_per_run_c": t_c,
        "ratio": t_n / n / t_c,
        "ratio_marginal": (t_2n - t_n) / n / t_c,
        "target": 1.3,
    }


def timed(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MB) of a command, run as a child of a fresh wrapper."""
    wrapper = (
        "import json, resource, subprocess, sys, time; t = time.perf_counter(); "
        "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL); "
        "print(json.dumps([time.perf_counter() - t, "
        "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss]))"
    )
    done = subprocess.run(
        [sys.executable, "-c", wrapper, *cmd],
        capture_output=True,
        text=True,
        env=env or dict(os.environ),
    )
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["?"])[-1]
        raise RuntimeError(f"{' '.join(cmd[2:5])} ... failed: {last}")
    wall, rss = json.loads(done.stdout)
    return wall, rss / 1024.0


def _sweep_cmd(
    out: Path,
    runs: int,
    extra: Sequence[str] = (),
    duration: float = 3.0,
    sets: Sequence[str] = SWEEP_SETS,
) -> list[str]:
    cmd = [*SCANVIB, "sweep", "--preset", "mems", "--duration", repr(duration)]
    for s in sets:
        cmd += ["--set", s]
    return [*cmd, "--grid", f"sensors.seed=0:{runs - 1}:{runs}", "--out", str(out), *extra]


def bench_sweep(rk4_exe: Path | None, c_params: Sequence[str], runs: int) -> dict[str, Any]:
    """The CLI sweep (mems, random plate, |u| ≤ 0.3, 3 s) on all cores vs loop_rk4.c, one core.

    ``c_params`` names the fields of :func:`scanvib.model.loop.pack` that make
    the parameter vector of ``bench/loop_rk4.c`` (``run.C_PARAMS``); the C
    loop runs the paper's continuous loop ``runs`` times at the same dt.
    """
    with tempfile.TemporaryDirectory(dir=HERE) as tmp:
        timed(_sweep_cmd(Path(tmp) / "warm.parquet", 2))  # compile or load the kernels
        wall, rss = timed(_sweep_cmd(Path(tmp) / "sweep.parquet", runs))
    res: dict[str, Any] = {
        "runs": runs,
        "cores": os.cpu_count(),
        "wall_seconds": wall,
        "peak_rss_mb": rss,
        "settings": " ".join(SWEEP_SETS),
    }
    if rk4_exe is not None:
        config = PRESETS["paper"]
        p = pack(config)
        vector = [repr(float(p[name])) for name in c_params]
        args = [
            str(rk4_exe),
            repr(config.simulation.dt),
            str(config.simulation.n_steps),
            str(runs),
            *vector,
        ]
        t0 = time.perf_counter()
        out = subprocess.run(args, capture_output=True, text=True, check=True).stdout.split()
        c_wall = time.perf_counter() - t0
        res.update(
            {
                "c_continuous_wall_seconds": c_wall,
                "c_best_run_seconds": float(out[0]),
                "ratio": wall / c_wall,
                "target": 1.0,
            }
        )
    return res


def bench_scaling(runs: int, client_workers: int = 2) -> dict[str, Any]:
    """The same batch with 1 and 2 numba threads, and through a local Dask cluster of 2 workers."""
    configs = mems_runs(runs, surface="random", u_max=0.3)
    simulate_many(configs[:2])
    res: dict[str, Any] = {"runs": runs}
    for threads in (1, 2):
        t0 = time.perf_counter()
        simulate_many(configs, threads=threads)
        res[f"threads_{threads}_seconds"] = time.perf_counter() - t0
    res["speedup_2_threads"] = res["threads_1_seconds"] / res["threads_2_seconds"]
    try:
        import distributed  # noqa: F401 - optional extra
    except ImportError:
        res["dask"] = "skipped: dask.distributed not installed"
        return res
    with tempfile.TemporaryDirectory(dir=HERE) as tmp:
        chunk = ["--chunk-size", str(max(1, runs // (4 * client_workers)))]
        out = Path(tmp) / "prange.parquet"
        timed(_sweep_cmd(out, 2))
        prange_wall, _ = timed(_sweep_cmd(out.with_name("p2.parquet"), runs, chunk))
        dask = [*chunk, "--workers", str(client_workers)]
        dask_wall, _ = timed(_sweep_cmd(out.with_name("d.parquet"), runs, dask))
    res.update(
        {
            "sweep_prange_seconds": prange_wall,
            "sweep_dask_seconds": dask_wall,
            "dask_workers": client_workers,
            "dask_to_prange": dask_wall / prange_wall,
        }
    )
    return res


def _robustness_cmd(out: Path, runs: int, duration: float) -> list[str]:
    """``scanvib robustness`` on the mems preset (its worker processes: all cores)."""
    return [*SCANVIB, "robustness", "--preset", "mems", "--duration", repr(duration),
            "--runs", str(runs), "--out", str(out)]  # fmt: skip


def bench_memory_sampled(long: bool) -> dict[str, Any]:
    """Peak RSS and wall time of larger sampled jobs against the 1,000-run 3 s sweep.

    The jobs: sweeps of the mems preset on a random plate with |u| ≤ 0.3
    streamed to Parquet in chunks of 1,000 runs (1,000 × 3 s, 2 × 600 s,
    100,000 × 3 s) and the ``scanvib robustness`` study (10,000 × 30 s).
    Without ``long`` the last two are quick variants: 200 runs of 30 s, and
    10,000 runs of 0.3 s (a streamed sweep's memory does not depend on the
    run length). Peak RSS is that of the largest process (``ru_maxrss`` of the
    children): for the robustness study, one of its worker processes or its
    parent, not their sum.
    """
    robust = (10_000, 30.0) if long else (200, 30.0)
    stream = (100_000, 3.0, 1.0) if long else (10_000, 0.3, 0.2)
    # name: (runs, duration s, scan window start s; None: the robustness study)
    cases: dict[str, tuple[int, float, float | None]] = {
        "base_1000x3s": (1000, 3.0, 1.0),
        "two_600s_scans": (2, 600.0, 1.0),
        f"robustness_{robust[0]}x{robust[1]:g}s": (*robust, None),
        f"stream_{stream[0]}x{stream[1]:g}s": stream,
    }
    res: dict[str, Any] = {"long": long}
    with tempfile.TemporaryDirectory(dir=HERE) as tmp:
        timed(_sweep_cmd(Path(tmp) / "warm.parquet", 2))
        for name, (runs, duration, window) in cases.items():
            out = Path(tmp) / f"{name}.parquet"
            if window is None:
                cmd = _robustness_cmd(out.with_suffix(""), runs, duration)
            else:
                sets = (*SWEEP_SETS, f"simulation.window_start={window!r}")
                cmd = _sweep_cmd(out, runs, ["--chunk-size", "1000"], duration, sets)
            wall, rss = timed(cmd)
            res[name] = {"runs": runs, "duration_s": duration, "wall_seconds": wall,
                         "peak_rss_mb": rss, "study": window is None}  # fmt: skip
    base = res["base_1000x3s"]
    for name, case in res.items():
        if isinstance(case, dict) and name != "base_1000x3s":
            case["rss_ratio"] = case["peak_rss_mb"] / base["peak_rss_mb"]
            case["wall_ratio"] = case["wall_seconds"] / base["wall_seconds"]
    return res


def bench_startup_sweep(per_run: float | None) -> dict[str, Any]:
    """Fixed cost of a sweep with a warm cache: a 1-run sweep minus the per-run cost."""
    with tempfile.TemporaryDirectory(dir=HERE) as tmp:
        timed(_sweep_cmd(Path(tmp) / "warm.parquet", 1))
        walls = [timed(_sweep_cmd(Path(tmp) / f"one{i}.parquet", 1))[0] for i in range(3)]
        import_wall = min(timed([sys.executable, "-c", "import scanvib.cli"])[0] for _ in range(3))
    one = min(walls)
    run = per_run if per_run is not None else 0.0
    return {
        "one_run_sweep_seconds": one,
        "per_run_seconds": run,
        "fixed_seconds": one - run,
        "import_cli_seconds": import_wall,
        "target": 1.0,
    }
