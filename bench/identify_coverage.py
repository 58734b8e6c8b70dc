"""Coverage of the 95 % intervals of ``scanvib identify`` over seeded synthetic rigs.

Each draw is a plant from a seeded Latin hypercube over the ranges of
``tests/identify/test_pipeline.py`` (k_s/m_s 500-10000 and c_s/m_s 0.5-20 on a log
scale, d 0-2, b_t/m_t and c_t/m_t 0.2-2 on a log scale), the ``mems``
sensors (sensor seed 1000 + draw), a test plan from
:func:`scanvib.identify.testplan.make_plan` built from a rough (±20 %) guess of the
drive, played open loop with :func:`scanvib.sim.openloop.play` (the simulator)
and identified with :func:`scanvib.identify.pipeline.identify`. For every parameter
(and the head accelerometer's gain γ = 1 + s_head, whose truth is the preset's
scale error)
it counts the draws whose 95 % interval holds the truth, and prints the
coverage with its 95 % Clopper-Pearson interval and the median relative
half-width of the intervals (relative to max(d, 0.1 m/s²) for d, whose
truth may be near 0). A draw that fails to identify is counted and shown,
not hidden.

Usage: ``python bench/identify_coverage.py [--draws 50] [--seed 2024]
[--duration 20] [--jobs 2] [--out results.jsonl]``; a plan shorter than
:func:`scanvib.identify.testplan.shortest_duration` allows for a draw is lengthened to it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from scipy import stats

PLANT = ("bt_mt", "ct_mt", "ks_ms", "cs_ms", "d")
#: The plant ratios and the head accelerometer's fitted gain γ = 1 + s_head.
NAMES = (*PLANT, "gain")
RANGES = {"ks_ms": (500.0, 10000.0, True), "cs_ms": (0.5, 20.0, True), "d": (0.0, 2.0, False),
          "bt_mt": (0.2, 2.0, True), "ct_mt": (0.2, 2.0, True)}  # fmt: skip


def draws(n: int, seed: int) -> list[tuple[dict[str, float], tuple[float, float]]]:
    """A seeded Latin hypercube of ``n`` plants and a ±20 % guess factor of the drive."""
    rng = np.random.default_rng(seed)
    cols = {}
    for name, (lo, hi, log) in RANGES.items():
        u = (rng.permutation(n) + rng.uniform(size=n)) / n
        cols[name] = np.exp(np.log(lo) + u * np.log(hi / lo)) if log else lo + u * (hi - lo)
    guess = rng.uniform(0.8, 1.2, size=(n, 2))
    return [({k: float(v[i]) for k, v in cols.items()}, (float(guess[i, 0]), float(guess[i, 1])))
            for i in range(n)]  # fmt: skip


def one_draw(args: tuple[int, dict[str, float], tuple[float, float], float, int]) -> dict[str, Any]:
    """Simulate and identify one draw; returns truth, estimates and half-widths."""
    from scanvib.config.params import PRESETS
    from scanvib.identify.logs import log_from_samples
    from scanvib.identify.pipeline import identify
    from scanvib.identify.testplan import make_plan, shortest_duration
    from scanvib.sim.openloop import play

    index, plant, guess, duration, sensor_seed = args
    base = PRESETS["mems"]
    rough = base.with_values("plant", bt_mt=plant["bt_mt"] * guess[0],
                             ct_mt=plant["ct_mt"] * guess[1])  # fmt: skip
    limits = {"u_max": 3.0 / rough.plant.bt_mt, "speed_max": 0.1}
    duration = max(duration, shortest_duration(rough, **limits))
    plan = make_plan(rough, duration=duration, **limits)
    rig = base.with_values("plant", **plant).with_values("sensors", seed=sensor_seed)
    t0 = time.perf_counter()
    log = log_from_samples(play(rig, plan.t, plan.u).samples)
    t1 = time.perf_counter()
    try:
        result = identify([log], base)
    except Exception as exc:  # a failed draw is reported, not fatal
        return {"index": index, "truth": plant, "error": str(exc)}
    t2 = time.perf_counter()
    est = {**result.estimates, "gain": result.fit.gain}
    truth = {**plant, "gain": 1.0 + rig.sensors.head_acc_scale}
    out = {
        "index": index, "truth": truth, "sensor_seed": sensor_seed, "duration_s": duration,
        "value": {n: est[n].value for n in NAMES},
        "half_width": {n: est[n].half_width for n in NAMES},
        "seconds_simulate": t1 - t0, "seconds_identify": t2 - t1,
        "stages": {row["parameter"]: row["stages"] for row in result.table()},
        "rms_over_sigma": result.fit.rms / result.fit.sigma_rel,
        # what γ's interval is built from: the fit's own part, the stage-1 drive scale and
        # how γ̂ moves with it, and the offsets (their truths are the preset's)
        "gain_fit_half_width": result.fit.gain_fit_half_width,
        "gain_dof": result.fit.gain_dof,
        "gain_drive_scale_sensitivity": list(result.fit.drive_scale_sensitivity),
        "calibration": [vars(c) for c in result.drive.calibrations],
        "sensors": {"drive_acc_scale": rig.sensors.drive_acc_scale,
                    "drive_acc_bias": rig.sensors.drive_acc_bias,
                    "head_acc_bias": rig.sensors.head_acc_bias},
        "residual_offsets": result.fit.offsets,
    }  # fmt: skip
    extra = getattr(result.fit, "variants", None)
    if extra:
        out["variants"] = extra
    return out


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact two-sided binomial interval of a proportion k/n."""
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Coverage and median relative half-width per parameter."""
    ok = [r for r in records if "error" not in r]
    table = {}
    for n in NAMES:
        inside = [abs(r["value"][n] - r["truth"][n]) <= r["half_width"][n] for r in ok]
        scale = [max(abs(r["truth"][n]), 0.1 if n == "d" else 1e-12) for r in ok]
        rel = [r["half_width"][n] / s for r, s in zip(ok, scale, strict=True)]
        k = int(sum(inside))
        table[n] = {
            "covered": k,
            "draws": len(ok),
            "coverage": k / max(1, len(ok)),
            "ci95": clopper_pearson(k, len(ok)),
            "median_rel_half_width": float(np.median(rel)) if rel else math.nan,
        }
    return {"parameters": table, "failed_draws": len(records) - len(ok)}


def _flags(rec: dict[str, Any]) -> str:
    if "error" in rec:
        return "failed: " + rec["error"]
    inside = {n: abs(rec["value"][n] - rec["truth"][n]) <= rec["half_width"][n] for n in NAMES}
    return " ".join(f"{n} {'in' if inside[n] else 'OUT'}" for n in NAMES)


def main(argv: list[str] | None = None) -> int:
    """Run the draws and print the coverage table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", default=None, help="write one JSON record per draw here")
    args = ap.parse_args(argv)
    jobs = [(i, plant, guess, args.duration, 1000 + i)
            for i, (plant, guess) in enumerate(draws(args.draws, args.seed))]  # fmt: skip
    start = time.perf_counter()
    records = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for rec in pool.map(one_draw, jobs):
            records.append(rec)
            if args.out:
                with open(args.out, "a", encoding="utf-8") as handle:
                    handle.write(json.dumps(rec) + "\n")
            print(f"draw {rec['index']}: {_flags(rec)}", file=sys.stderr, flush=True)
    wall = time.perf_counter() - start
    summary = summarize(records)
    print(f"{args.draws} draws, seed {args.seed}, {args.duration:g} s plans, mems sensors, "
          f"{wall:.0f} s wall on {args.jobs} jobs")  # fmt: skip
    print(
        f"{'parameter':10s} {'covered':>9s} {'coverage':>9s} {'95% CI':>15s} {'median ±/|θ|':>13s}"
    )
    for n, row in summary["parameters"].items():
        lo, hi = row["ci95"]
        print(f"{n:10s} {row['covered']:>4d}/{row['draws']:<4d} {row['coverage']:>9.0%} "
              f"{lo:>7.0%}-{hi:<7.0%} {row['median_rel_half_width']:>13.3g}")  # fmt: skip
    if summary["failed_draws"]:
        print(f"{summary['failed_draws']} draws failed to identify")
    return 0


if __name__ == "__main__":
    sys.exit(main())
