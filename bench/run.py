"""Benchmarks of issue 4, each quoted against a baseline measured in the same run.

1. Accuracy-matched single paper run (3 s): scanvib RK4 against SciPy
   ``solve_ivp`` RK45, both at the coarsest setting whose max error in x̃_s is
   ≤ 3e-5 of its peak, measured against DOP853 at rtol 1e-12.
2. The same loop as plain C RK4 (``bench/loop_rk4.c``, ``gcc -O2``), same step:
   scanvib single-threaded / C.
3. 10,000 paper runs on all cores (wall, JIT compile excluded) against the
   same runs on one thread; compile time and cold start of ``scanvib simulate``
   with an empty and with a warm numba cache.
4. A 1,000,000-run sweep streamed to CSV: peak resident memory against the
   same command with 1,000 runs. By default the runs are short (the memory
   behaviour does not depend on their length); ``--full`` uses 3 s paper runs.

Issue 13 (the sampled rig loop, :mod:`sampled`, sections 5-10): the sampled
loop as plain C (``bench/loop_sampled.c``) checked against scanvib and timed
against ``simulate_many(parallel=False)``; a 2,000-run ``scanvib sweep`` of the
mems preset on a random plate against ``bench/loop_rk4.c``; 1 vs 2 threads and
a local Dask cluster; peak RSS of larger sweeps (``--long`` for the 10,000 × 30 s
study and the 100,000-run Parquet sweep); the fixed cost of a sweep.

Usage: ``python bench/run.py [--quick] [--full] [--long] [--skip NAME ...]``;
results go to ``bench/results/results.json`` and ``results.md`` and to stdout.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from sampled import (
    C_SWEEP_RUNS,
    bench_memory_sampled,
    bench_sampled_check,
    bench_sampled_cost,
    bench_scaling,
    bench_startup_sweep,
    bench_sweep,
    best,
    compile_c,
    timed,
)
from sampled_report import sampled_markdown
from scanvib.config.params import PRESETS, Config
from scanvib.io.files import write_json, write_text
from scanvib.model.loop import COLUMNS, initial_state, pack, pack_table
from scanvib.model.loop import XS as XS_STATE
from scanvib.sim.batch import RunTable, simulate_many
from scanvib.sim.simulate import loop_rates, rk4_kernel, run_record, simulate
from scanvib.version import __version__

HERE = Path(__file__).resolve().parent
TARGET = 3e-5  # max |x̃_s error| / peak |x̃_s|
XS = COLUMNS.index("rel_pos")  # output column of x̃_s (state index XS_STATE)
SCANVIB = [sys.executable, "-m", "scanvib"]
#: The parameter vector of bench/loop_rk4.c (its enum P_BT ... P_VD): fields of the record.
C_PARAMS = ("bt_mt", "ct_mt", "ks_ms", "cs_ms", "d", "linear", "alpha", "beta", "T",
            "feedforward", "passive", "passive_input", "omega", "xi", "speed")  # fmt: skip


def machine() -> dict[str, Any]:
    lscpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines()
    keep = ("Model name", "CPU(s):", "Thread(s) per core", "Core(s) per socket", "L2", "L3")
    return {
        "nproc": os.cpu_count(),
        "loadavg_at_start": list(os.getloadavg()),
        "lscpu": [" ".join(line.split()) for line in lscpu if line.strip().startswith(keep)],
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": __import__("numba").__version__,
        "scipy": __import__("scipy").__version__,
        "scanvib": __version__,
    }


def reference_xs(config: Config, t: np.ndarray) -> np.ndarray:
    """x̃_s(t) from DOP853 at rtol 1e-12 (atol 1e-15)."""
    params = pack_table([config])
    sol = solve_ivp(
        lambda _t, y: loop_rates(y, params), (0.0, t[-1]), initial_state(params[0]),
        method="DOP853", t_eval=t, rtol=1e-12, atol=1e-15,
    )  # fmt: skip
    return sol.y[XS_STATE]


def rk45(config: Config, t: np.ndarray, rtol: float) -> tuple[np.ndarray, int]:
    params = pack_table([config])
    sol = solve_ivp(
        lambda _t, y: loop_rates(y, params), (0.0, t[-1]), initial_state(params[0]),
        method="RK45", t_eval=t, rtol=rtol, atol=1e-12,
    )  # fmt: skip
    return sol.y[XS_STATE], sol.nfev


def bench_accuracy(quick: bool) -> dict[str, Any]:
    paper = PRESETS["paper"]
    t = np.round(np.arange(0, 3001) * 1e-3, 12)  # 1 ms grid, on every candidate step
    ref = reference_xs(paper, t)
    peak = float(np.max(np.abs(ref)))

    def err(xs: np.ndarray) -> float:
        return float(np.max(np.abs(xs - ref)) / peak)

    steps = {}
    for dt in (1e-3, 5e-4, 2.5e-4, 2e-4, 1e-4):
        config = paper.with_values("simulation", dt=dt)
        data = simulate(config).data
        stride = round(1e-3 / dt)
        steps[dt] = err(data[::stride, XS])
    matched_dt = max(dt for dt, e in steps.items() if e <= TARGET)
    rtols = {}
    for rtol in (1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6):
        xs, nfev = rk45(paper, t, rtol)
        rtols[rtol] = {"error": err(xs), "nfev": nfev}
        if rtols[rtol]["error"] <= TARGET:
            break
    matched_rtol = min(rtols)
    repeats = 3 if quick else 10
    t_rk45 = best(lambda: rk45(paper, t, matched_rtol), 1 if quick else 3)
    runs = {}
    for label, dt in (("matched", matched_dt), ("default", paper.simulation.dt)):
        config = paper.with_values("simulation", dt=dt)
        simulate(config)
        runs[label] = {
            "dt": dt,
            "error": steps[dt],
            "seconds": best(lambda c=config: simulate(c), repeats),
        }
    return {
        "target": TARGET,
        "peak_rel_pos_m": peak,
        "scanvib_error_by_dt": {f"{k:g}": v for k, v in steps.items()},
        "rk45_atol": 1e-12,
        "rk45_by_rtol": {f"{k:g}": v for k, v in rtols.items()},
        "rk45_rtol": matched_rtol,
        "rk45_seconds": t_rk45,
        "scanvib": runs,
        "speedup_matched": t_rk45 / runs["matched"]["seconds"],
        "speedup_default_dt": t_rk45 / runs["default"]["seconds"],
    }


def bench_c(dt: float, quick: bool) -> dict[str, Any]:
    gcc = shutil.which("gcc")
    if gcc is None:
        return {"skipped": "gcc not found"}
    config = PRESETS["paper"].with_values("simulation", dt=dt)
    sim = config.simulation
    p = pack(config)
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "loop_rk4"
        subprocess.run([gcc, "-O2", "-o", str(exe), str(HERE / "loop_rk4.c"), "-lm"], check=True)
        reps = 5 if quick else 30
        c_vector = [float(p[name]) for name in C_PARAMS]
        args = [str(exe), repr(dt), str(sim.n_steps), str(reps), *map(repr, c_vector)]
        c_sec, c_xs, c_vel = map(
            float, subprocess.run(args, capture_output=True, text=True, check=True).stdout.split()
        )
    y0, every_step = initial_state(p), run_record(config.with_values("simulation", save_every=1))
    out, _ = rk4_kernel(y0, p, every_step)
    t_kernel = best(lambda: rk4_kernel(y0, p, every_step), reps)
    k = 20
    batch = [config] * k
    simulate_many(batch[:1], parallel=False)
    t_batch = best(lambda: simulate_many(batch, parallel=False), 3) / k
    return {
        "dt": dt,
        "n_steps": sim.n_steps,
        "c_seconds": c_sec,
        "scanvib_rk4_kernel_seconds": t_kernel,
        "scanvib_batch_serial_seconds_per_run": t_batch,
        "ratio_kernel_to_c": t_kernel / c_sec,
        "ratio_batch_serial_to_c": t_batch / c_sec,
        "final_rel_pos_c": c_xs,
        "final_rel_pos_scanvib": float(out[-1, XS]),
        "same_bits_as_c": c_xs == float(out[-1, XS]) and c_vel == float(out[-1, 2]),
    }


def bench_batch(n: int, dt: float, quick: bool) -> dict[str, Any]:
    base = PRESETS["paper"].with_values("simulation", dt=dt)
    table = RunTable(base, {"controller.beta": list(np.linspace(150.0, 170.0, n))})
    simulate_many(table.configs(0, 4))  # load or compile the kernels first
    simulate_many(table.configs(0, 2), parallel=False)
    t0 = time.perf_counter()
    result = simulate_many(table)
    wall = time.perf_counter() - t0
    n_serial = max(20, n // 20)
    serial_configs = table.configs(0, n_serial)
    t_serial = best(lambda: simulate_many(serial_configs, parallel=False), 1) / n_serial
    return {
        "runs": n,
        "dt": dt,
        "wall_seconds": wall,
        "runs_per_second": n / wall,
        "one_thread_seconds_per_run": t_serial,
        "one_thread_estimate_seconds": t_serial * n,
        "parallel_speedup": t_serial * n / wall,
        "diverged": int(np.sum(np.isfinite(result.diverged_at))),
    }


def bench_startup() -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        cmd = [*SCANVIB, "simulate"]
        compile_run, _ = timed(cmd, env)
        cached_run, _ = timed(cmd, env)
        batch = [sys.executable, "-c", "from scanvib.sim.batch import simulate_many as s; "
                 "from scanvib.config.params import PRESETS as P; s([P['paper']])"]  # fmt: skip
        batch_compile, _ = timed(batch, env)
        batch_cached, _ = timed(batch, env)
        import_only, _ = timed([sys.executable, "-c", "import scanvib.cli"], env)
    return {
        "simulate_empty_cache_seconds": compile_run,
        "simulate_warm_cache_seconds": cached_run,
        "simulate_compile_seconds": compile_run - cached_run,
        "batch_empty_cache_seconds": batch_compile,
        "batch_warm_cache_seconds": batch_cached,
        "batch_compile_seconds": batch_compile - batch_cached,
        "python_import_seconds": import_only,
        "ratio_empty_to_warm": compile_run / cached_run,
    }


def bench_memory(full: bool) -> dict[str, Any]:
    if full:
        short = ["--preset", "paper"]
    else:
        short = ["--duration", "0.02", "--dt", "5e-4", "--set", "simulation.window_start=0.01"]
    with tempfile.TemporaryDirectory(dir=HERE) as tmp:
        env = dict(os.environ)

        def sweep(name: str, alpha_count: int) -> tuple[float, float, Path]:
            out = Path(tmp) / f"{name}.csv"
            cmd = [*SCANVIB, "sweep", *short, "--grid", "controller.beta=100:200:1000"]
            cmd += ["--grid", f"controller.alpha=40:80:{alpha_count}", "--out", str(out)]
            wall, rss_mb = timed([*cmd, "--chunk-size", "10000"], env)
            return wall, rss_mb, out

        small_wall, small_rss, _ = sweep("small", 1)
        big_wall, big_rss, big = sweep("big", 1000)
        with big.open("rb") as handle:
            rows = sum(1 for _ in handle) - 1
        size = big.stat().st_size
    return {
        "runs": rows,
        "run_settings": " ".join(short),
        "wall_seconds": big_wall,
        "peak_rss_mb": big_rss,
        "output_mb": size / 2**20,
        "baseline_runs": 1000,
        "baseline_peak_rss_mb": small_rss,
        "baseline_wall_seconds": small_wall,
        "rss_ratio_to_baseline": big_rss / small_rss,
    }


def _accuracy_md(a: dict[str, Any]) -> list[str]:
    s = a["scanvib"]
    by_dt = ", ".join(f"{k} s: {v:.2g}" for k, v in a["scanvib_error_by_dt"].items())
    by_rtol = ", ".join(
        f"{k}: {v['error']:.2g} ({v['nfev']} rhs calls)" for k, v in a["rk45_by_rtol"].items()
    )
    m, d = s["matched"], s["default"]
    return [
        "## 1. One paper run (3 s) at matched accuracy",
        f"Target: max |x̃_s error| ≤ {a['target']:g} of its peak ({a['peak_rel_pos_m']:.3g} m),"
        " against DOP853 at rtol 1e-12.",
        f"- scanvib error by dt: {by_dt}",
        f"- RK45 (atol 1e-12) error by rtol: {by_rtol}",
        f"- RK45 at rtol {a['rk45_rtol']:g}: {a['rk45_seconds'] * 1e3:.1f} ms",
        f"- scanvib at dt {m['dt']:g} s (error {m['error']:.2g}): {m['seconds'] * 1e3:.2f} ms"
        f" → **{a['speedup_matched']:.0f}× faster** than RK45",
        f"- scanvib at its default dt {d['dt']:g} s (error {d['error']:.2g}):"
        f" {d['seconds'] * 1e3:.2f} ms → {a['speedup_default_dt']:.0f}× faster",
        "",
    ]


def _c_md(c: dict[str, Any]) -> list[str]:
    same = "identical to" if c["same_bits_as_c"] else "differs from"
    return [
        f"## 2. Plain C RK4 (gcc -O2), dt {c['dt']:g} s ({c['n_steps']} steps)",
        f"- C: {c['c_seconds'] * 1e3:.3f} ms per run; its final x̃_s is {same} scanvib's",
        f"- scanvib rk4_kernel, 1 thread: {c['scanvib_rk4_kernel_seconds'] * 1e3:.3f} ms"
        f" → **{c['ratio_kernel_to_c']:.2f}× C**",
        "- scanvib batch kernel with streamed metrics, 1 thread:"
        f" {c['scanvib_batch_serial_seconds_per_run'] * 1e3:.3f} ms per run"
        f" → {c['ratio_batch_serial_to_c']:.2f}× C",
        "",
    ]


def _batch_md(b: dict[str, Any]) -> list[str]:
    return [
        f"## 3. {b['runs']} paper runs of 3 s, dt {b['dt']:g} s, all cores",
        f"- wall {b['wall_seconds']:.2f} s ({b['runs_per_second']:.0f} runs/s), JIT excluded",
        f"- one thread: {b['one_thread_seconds_per_run'] * 1e3:.3f} ms per run"
        f" → {b['one_thread_estimate_seconds']:.1f} s;"
        f" parallel speedup **{b['parallel_speedup']:.2f}×**",
        "",
    ]


def _startup_md(s: dict[str, Any]) -> list[str]:
    return [
        "## 3b. Compile and cold start (`scanvib simulate`, fresh process)",
        f"- empty numba cache: {s['simulate_empty_cache_seconds']:.2f} s;"
        f" warm cache: {s['simulate_warm_cache_seconds']:.2f} s"
        f" → compile ≈ {s['simulate_compile_seconds']:.2f} s"
        f" ({s['ratio_empty_to_warm']:.1f}× the warm start)",
        f"- batch kernel: empty cache {s['batch_empty_cache_seconds']:.2f} s,"
        f" warm {s['batch_warm_cache_seconds']:.2f} s"
        f" (compile ≈ {s['batch_compile_seconds']:.2f} s)",
        f"- `import scanvib.cli` alone: {s['python_import_seconds']:.2f} s",
        "",
    ]


def _memory_md(m: dict[str, Any]) -> list[str]:
    return [
        f"## 4. {m['runs']}-run sweep streamed to CSV ({m['run_settings']})",
        f"- peak RSS {m['peak_rss_mb']:.0f} MB, wall {m['wall_seconds']:.0f} s,"
        f" output {m['output_mb']:.0f} MB",
        f"- same command with {m['baseline_runs']} runs:"
        f" peak RSS {m['baseline_peak_rss_mb']:.0f} MB"
        f" → ratio **{m['rss_ratio_to_baseline']:.2f}**",
        "",
    ]


def markdown(res: dict[str, Any]) -> str:
    """The results as a Markdown report."""
    m = res["machine"]
    lines = ["# scanvib benchmarks", "", f"Date: {res.get('date', '?')}"]
    lines += [f"Machine: {m['nproc']} cores; " + "; ".join(m["lscpu"])]
    lines += [f"Load average at start: {m.get('loadavg_at_start')}"]
    lines += [
        f"Python {m['python']}, numpy {m['numpy']}, numba {m['numba']}, scanvib {m['scanvib']}",
        "",
    ]
    sections = [
        ("accuracy", _accuracy_md),
        ("c_matched", _c_md),
        ("c_default", _c_md),
        ("batch_matched", _batch_md),
        ("batch_default", _batch_md),
        ("startup", _startup_md),
        ("memory", _memory_md),
    ]
    for key, render in sections:
        if key in res and "skipped" not in res[key]:
            lines += render(res[key])
    lines += sampled_markdown(res)
    return "\n".join(lines)


#: The sections of ``--skip``.
SECTIONS = ("accuracy", "c", "batch", "startup", "memory", "sampled", "sweep", "scaling",
            "memory_sampled")  # fmt: skip


def bench_sampled_all(skip: list[str], quick: bool, long: bool) -> dict[str, Any]:
    """The sampled-loop sections (issue 13) not in ``skip``, each with its own wall time."""
    res: dict[str, Any] = {}

    def section(name: str, fn: Callable[[], dict[str, Any]]) -> None:
        t0 = time.perf_counter()
        try:
            res[name] = fn()
        except (OSError, RuntimeError, ValueError, subprocess.CalledProcessError) as exc:
            # a failing section (e.g. scanvib mid-rewrite) must not lose the others
            res[name] = {"error": f"{type(exc).__name__}: {exc}".splitlines()[0]}
            print(f"bench section {name} failed: {res[name]['error']}", file=sys.stderr)
        res[name]["bench_seconds"] = time.perf_counter() - t0

    with tempfile.TemporaryDirectory() as tmp:
        exe = compile_c("loop_sampled.c", Path(tmp))
        rk4_exe = compile_c("loop_rk4.c", Path(tmp))
        if "sampled" not in skip and exe is not None:
            section("sampled_check", lambda: bench_sampled_check(exe, 20))
            n, repeats = (50, 3) if quick else (200, 5)
            section("sampled_cost", lambda: bench_sampled_cost(exe, n, repeats))
        if "sweep" not in skip:
            section("sweep", lambda: bench_sweep(rk4_exe, C_PARAMS, C_SWEEP_RUNS))
    if "scaling" not in skip:
        section("scaling", lambda: bench_scaling(200 if quick else 1000))
    if "memory_sampled" not in skip:
        section("memory_sampled", lambda: bench_memory_sampled(long))
    if "startup" not in skip:
        per_run = res.get("sampled_cost", {}).get("seconds_per_run_scanvib")
        section("startup_sweep", lambda: bench_startup_sweep(per_run))
    return res


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and runs")
    parser.add_argument("--full", action="store_true", help="1M runs of the full 3 s paper run")
    parser.add_argument("--long", action="store_true",
                        help="10,000 × 30 s study and 100,000-run Parquet sweep")  # fmt: skip
    parser.add_argument("--skip", nargs="*", default=[], help=" ".join(SECTIONS))
    parser.add_argument("--out", default=str(HERE / "results"), help="results folder")
    args = parser.parse_args()
    res: dict[str, Any] = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "machine": machine(),
    }
    dt_default = PRESETS["paper"].simulation.dt
    matched = dt_default
    if "accuracy" not in args.skip:
        res["accuracy"] = bench_accuracy(args.quick)
        matched = res["accuracy"]["scanvib"]["matched"]["dt"]
    if "c" not in args.skip:
        res["c_default"] = bench_c(dt_default, args.quick)
        if matched != dt_default:
            res["c_matched"] = bench_c(matched, args.quick)
    if "batch" not in args.skip:
        n = 1000 if args.quick else 10_000
        res["batch_default"] = bench_batch(n, dt_default, args.quick)
        if matched != dt_default:
            res["batch_matched"] = bench_batch(n, matched, args.quick)
    if "startup" not in args.skip:
        res["startup"] = bench_startup()
    if "memory" not in args.skip:
        res["memory"] = bench_memory(args.full)
    res.update(bench_sampled_all(args.skip, args.quick, args.long))
    out = Path(args.out)
    write_json(out / "results.json", res)
    text = markdown(res)
    write_text(out / "results.md", text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
